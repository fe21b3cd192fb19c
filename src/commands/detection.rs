//! `sarpilot detection confirm|reject ID`: the operator's answer to a detection the drone
//! asks about, over the radio as MAV_CMD_USER_2 (param1 5 confirm or 6 reject, param2 the
//! id), or over the fleet bus as a ground station's `command`, printed as the drone
//! answered it, with the reason of a refusal.

use super::{GROUND_COMPONENT_ID, GROUND_SYSTEM_ID};
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use mavlink::AsyncMavConnection;
use sarpilot::dialect::{COMMAND_INT_DATA, MavCmd, MavFrame, MavResult};
use sarpilot::fleet::wire::WireVerb;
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
    /// `zenoh` (the fleet bus, to drone `--drone`) or the drone's MAVLink address:
    /// `udpout:HOST:PORT`, `serial:/dev/ttyUSB0:57600`, `tcpout:HOST:PORT`.
    #[arg(long)]
    via: String,
    /// MAVLink 2 signing key file (32 bytes, raw or hex, mode 0600).
    #[arg(long)]
    sign_key: Option<PathBuf>,
    /// The drone's MAVLink system id.
    #[arg(long, default_value_t = 1)]
    target_system: u8,
    /// With `--via zenoh`: the drone's id in the fleet (`[fleet] drone_id`).
    #[arg(long, default_value_t = 1)]
    drone: u16,
    /// With `--via zenoh`: the bus to join.
    #[command(flatten)]
    bus: sarpilot::fleet::ground::BusArgs,
    /// With `--via zenoh`: this ground station's name on the bus (each station needs its own:
    /// a drone takes a station's messages only from its latest run).
    #[arg(long, default_value_t = sarpilot::fleet::ground::default_ground_name())]
    ground_name: String,
}

/// Ids a float parameter carries exactly.
const MAX_ID: u32 = 1 << 24;

pub fn run(args: &DetectionArgs) -> Result<()> {
    let (code, a, verb, verb_wire) = match &args.answer {
        Answer::Confirm(a) => (5.0, a, "confirm", WireVerb::Confirm),
        Answer::Reject(a) => (6.0, a, "reject", WireVerb::Reject),
    };
    if !(1..MAX_ID).contains(&a.id) {
        bail!(
            "detection id {} is not one the drone gives (1 to {})",
            a.id,
            MAX_ID - 1
        );
    }
    if a.via == "zenoh" {
        return tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?
            .block_on(send_zenoh(a, verb_wire, verb));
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

/// How long the tool waits to hear the drone, and then for its answer.
const ZENOH_WAIT: Duration = Duration::from_secs(5);

/// Over the fleet bus: waits to hear the drone (so that the command is not put before the
/// drone's subscription has reached this session), puts the command once (the drone takes
/// each message once), and waits for the drone's answer to it.
async fn send_zenoh(a: &AnswerArgs, verb_wire: WireVerb, verb: &str) -> Result<()> {
    use sarpilot::fleet::wire::{Body, Sender, WireCommand, WireResult};
    let bus = sarpilot::fleet::ground::GroundBus::open(&a.bus).await?;
    let fleet = &a.bus.fleet;
    let mut heard = std::collections::BTreeSet::new();
    bus.listen(ZENOH_WAIT, async { Ok(()) }, |envelope, _| {
        if let Sender::Drone(id) = envelope.from {
            heard.insert(id);
        }
        !heard.contains(&a.drone)
    })
    .await?;
    if !heard.contains(&a.drone) {
        let _ = bus.session.close().await;
        if heard.is_empty() {
            bail!(
                "no drone heard on fleet {fleet} in {} s: are the drones on, in this fleet, with this key?",
                ZENOH_WAIT.as_secs()
            );
        }
        let heard: Vec<String> = heard.iter().map(u16::to_string).collect();
        bail!(
            "drone {} not heard on fleet {fleet} in {} s (heard: {})",
            a.drone,
            ZENOH_WAIT.as_secs(),
            heard.join(", ")
        );
    }
    let epoch = sarpilot::clock::utc_now_us();
    let command = WireCommand {
        drone: a.drone,
        verb: verb_wire,
        detection: a.id,
    };
    let mut answer = None;
    let put = bus.command(&a.ground_name, epoch, 0, command);
    bus.listen(ZENOH_WAIT, put, |envelope, _| {
        if let (Sender::Drone(id), Body::Answer(reply)) = (&envelope.from, &envelope.body)
            && *id == a.drone
            && reply.ground == a.ground_name
            && (reply.epoch, reply.seq) == (epoch, 0)
        {
            answer = Some(reply.clone());
            return false;
        }
        true
    })
    .await?;
    let _ = bus.session.close().await;
    let Some(answer) = answer else {
        bail!(
            "{verb} {}: sent to drone {} of fleet {fleet}, no answer within {} s",
            a.id,
            a.drone,
            ZENOH_WAIT.as_secs()
        );
    };
    match answer.result {
        WireResult::Accepted => {
            println!("{verb} {}: accepted by drone {}", a.id, a.drone);
            Ok(())
        }
        result => bail!(
            "{verb} {}: refused by drone {}: {}{}",
            a.id,
            a.drone,
            match result {
                WireResult::Denied => "denied",
                _ => "temporarily rejected",
            },
            answer.reason.map(|r| format!(" ({r})")).unwrap_or_default()
        ),
    }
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
