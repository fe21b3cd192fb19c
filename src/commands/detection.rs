//! `sarpilot detection confirm|reject ID`: the operator's answer to a detection the drone
//! asks about, over the radio as MAV_CMD_USER_2 (param1 5 confirm or 6 reject, param2 the
//! id), printed as the drone answered it, with the reason of a refusal.

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use mavlink::AsyncMavConnection;
use sarpilot::dialect::{COMMAND_INT_DATA, MavCmd, MavFrame, MavResult};
use sarpilot::vehicle::{Frame, Message, ONBOARD_COMPONENT_ID, Signing, load_key};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args)]
pub struct DetectionArgs {
    #[command(subcommand)]
    answer: Answer,
}

#[derive(Subcommand)]
enum Answer {
    /// The detection is a survivor.
    Confirm(AnswerArgs),
    /// The detection is a false alarm.
    Reject(AnswerArgs),
}

#[derive(Args)]
struct AnswerArgs {
    /// The detection's id, as the drone told it (SAR_DETECTION, its STATUSTEXT).
    id: u32,
    /// The drone's MAVLink address: `udpout:HOST:PORT`, `serial:/dev/ttyUSB0:57600`,
    /// `tcpout:HOST:PORT`.
    #[arg(long)]
    via: String,
    /// MAVLink 2 signing key file (32 bytes, raw or hex, mode 0600).
    #[arg(long)]
    sign_key: Option<PathBuf>,
    /// The drone's MAVLink system id.
    #[arg(long, default_value_t = 1)]
    target_system: u8,
}

/// A ground station's MAVLink identity (MAV_COMP_ID_MISSIONPLANNER).
const GROUND_SYSTEM_ID: u32 = 255;
const GROUND_COMPONENT_ID: u8 = 190;
/// Ids a float parameter carries exactly.
const MAX_ID: u32 = 1 << 24;

pub fn run(args: &DetectionArgs) -> Result<()> {
    let (code, a, verb) = match &args.answer {
        Answer::Confirm(a) => (5.0, a, "confirm"),
        Answer::Reject(a) => (6.0, a, "reject"),
    };
    if !(1..MAX_ID).contains(&a.id) {
        bail!(
            "detection id {} is not one the drone gives (1 to {})",
            a.id,
            MAX_ID - 1
        );
    }
    mavlink::ConnectionAddress::parse_address(&a.via)
        .map_err(|e| anyhow::anyhow!("--via {:?}: {e}", a.via))?;
    let signing = match &a.sign_key {
        Some(path) => Signing::new(load_key(path)?, 0, true),
        None => Signing::none(),
    };
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?
        .block_on(send(&a.via, a.target_system, a.id, code, signing))?;
    println!("{verb} {}: accepted by the drone", a.id);
    Ok(())
}

/// The operator's answer to detection `id` over the radio at `via`, as a ground station
/// sends it: confirmed (`true`) or rejected. Ok once the drone ACCEPTED it; the refusal and
/// its reason otherwise. The demo's operator answers through it too.
pub async fn answer(via: &str, target_system: u8, id: u32, confirm: bool) -> Result<()> {
    let code = if confirm { 5.0 } else { 6.0 };
    send(via, target_system, id, code, Signing::none()).await
}

async fn send(via: &str, target_system: u8, id: u32, code: f32, signing: Signing) -> Result<()> {
    let verb = if code == 5.0 { "confirm" } else { "reject" };
    let mut connection = mavlink::connect_async::<Message>(via)
        .await
        .with_context(|| format!("opening {via}"))?;
    connection.set_protocol_version(mavlink::MavlinkVersion::V2);
    let header = mavlink::MavHeader {
        system_id: GROUND_SYSTEM_ID,
        component_id: GROUND_COMPONENT_ID,
        sequence: 0,
    };
    let command = Message::COMMAND_INT(COMMAND_INT_DATA {
        param1: code,
        param2: id as f32,
        command: MavCmd::MAV_CMD_USER_2,
        target_system,
        target_component: ONBOARD_COMPONENT_ID,
        frame: MavFrame::MAV_FRAME_GLOBAL,
        ..Default::default()
    });
    // A resend after a lost ACK is answered as the first, never acted on twice.
    for _attempt in 0..3 {
        connection
            .send_raw(&signing.frame(header, &command))
            .await?;
        let answer = tokio::time::timeout(Duration::from_secs(2), async {
            let mut reason = None;
            loop {
                let raw = connection.recv_raw().await?;
                let Ok(Frame {
                    message, header, ..
                }) = Frame::decode(raw)
                else {
                    continue;
                };
                if header.component_id != ONBOARD_COMPONENT_ID {
                    continue;
                }
                match message {
                    // The drone gives a refusal's reason just before its ACK.
                    Message::STATUSTEXT(text) => {
                        let text = String::from_utf8_lossy(&text.text.to_vec())
                            .trim_end_matches('\0')
                            .to_string();
                        if let Some(why) = text.strip_prefix("refused: ") {
                            reason = Some(why.to_string());
                        }
                    }
                    Message::COMMAND_ACK(ack) if ack.command == MavCmd::MAV_CMD_USER_2 => {
                        return Ok::<_, anyhow::Error>((ack.result, reason));
                    }
                    _ => {}
                }
            }
        })
        .await;
        match answer {
            Ok(Ok((MavResult::MAV_RESULT_ACCEPTED, _))) => return Ok(()),
            Ok(Ok((result, reason))) => bail!(
                "{verb} {id}: refused by the drone: {result:?}{}",
                reason.map(|r| format!(" ({r})")).unwrap_or_default()
            ),
            Ok(Err(e)) => return Err(e),
            Err(_elapsed) => continue,
        }
    }
    bail!("no COMMAND_ACK from {via} after 3 attempts")
}
