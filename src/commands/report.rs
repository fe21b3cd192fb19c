//! `sarpilot report`: send an observer report to the daemon, from an on-board script over
//! iceoryx2 or from a ground station over MAVLink (signed with `--sign-key`).

use super::{GROUND_COMPONENT_ID, GROUND_SYSTEM_ID};
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use mavlink::AsyncMavConnection;
use sarpilot::clock::utc_now_us;
use sarpilot::dialect::{COMMAND_INT_DATA, MavCmd, MavFrame, MavResult};
use sarpilot::ground::to_dialect;
use sarpilot::ipc;
use sarpilot::report::{ObserverReport, to_e7};
use sarpilot::vehicle::{Frame, Message, ONBOARD_COMPONENT_ID, Signing, load_key};
use std::path::PathBuf;
use std::time::Duration;

#[derive(Args)]
pub struct ReportArgs {
    /// `ipc` (iceoryx2, on board), `zenoh` (the fleet bus: every drone hears it) or a
    /// MAVLink address: `udpout:HOST:PORT`, `serial:/dev/ttyUSB0:57600`, `tcpout:HOST:PORT`.
    #[arg(long)]
    via: String,
    /// Survivor latitude, degrees (WGS84).
    #[arg(long, allow_negative_numbers = true)]
    lat: f64,
    /// Survivor longitude, degrees (WGS84).
    #[arg(long, allow_negative_numbers = true)]
    lon: f64,
    /// Direction the survivor moves in, degrees from north, clockwise.
    #[arg(long)]
    heading: f32,
    /// Survivor speed, m/s.
    #[arg(long)]
    speed: Option<f32>,
    #[arg(long, default_value_t = 1)]
    observer: u32,
    /// Must increase per observer; default: the UTC time in seconds.
    #[arg(long)]
    sequence: Option<u32>,
    /// Position uncertainty (standard deviation), metres.
    #[arg(long)]
    position_sigma: Option<f32>,
    /// Heading uncertainty (standard deviation), degrees.
    #[arg(long)]
    heading_sigma: Option<f32>,
    /// How long ago the survivor was seen, seconds.
    #[arg(long, default_value_t = 0.0)]
    age: f64,
    /// MAVLink 2 signing key file (32 bytes, raw or hex, mode 0600).
    #[arg(long)]
    sign_key: Option<PathBuf>,
    /// Over MAVLink: the dialect's OBSERVER_REPORT, or COMMAND_INT MAV_CMD_USER_1 (waits
    /// for the COMMAND_ACK).
    #[arg(long, value_enum, default_value_t = Form::Message)]
    form: Form,
    /// The drone's MAVLink system id.
    #[arg(long, default_value_t = 1)]
    target_system: u8,
    /// iceoryx2 service root of the daemon (`[ipc] service_root`).
    #[arg(long, default_value = "sarpilot")]
    ipc_root: String,
    /// iceoryx2's directory (`[ipc] directory`; the package's is `/run/sarpilot/iceoryx2`).
    #[arg(long, default_value = "")]
    ipc_directory: String,
    /// With `--via zenoh`: the bus to join.
    #[command(flatten)]
    bus: sarpilot::fleet::ground::BusArgs,
    /// With `--via zenoh`: this ground station's name on the bus (each station needs its own:
    /// a drone takes a station's messages only from its latest run).
    #[arg(long, default_value_t = sarpilot::fleet::ground::default_ground_name())]
    ground_name: String,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Form {
    Message,
    Command,
}

pub fn run(args: &ReportArgs) -> Result<()> {
    let report = build(args)?;
    if args.via == "ipc" {
        return send_ipc(&args.ipc_directory, &args.ipc_root, report);
    }
    if args.via == "zenoh" {
        return tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()?
            .block_on(send_zenoh(args, report));
    }
    mavlink::ConnectionAddress::parse_address(&args.via)
        .map_err(|e| anyhow::anyhow!("--via {:?}: {e}", args.via))?;
    let signing = match &args.sign_key {
        Some(path) => Signing::new(load_key(path)?, 0, true),
        None => Signing::none(),
    };
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?
        .block_on(send_mavlink(args, report, signing))
}

fn build(args: &ReportArgs) -> Result<ObserverReport> {
    let e7 = |degrees: f64, flag: &str| {
        to_e7(degrees).with_context(|| format!("--{flag} {degrees} is not a coordinate"))
    };
    if !(args.age.is_finite() && args.age >= 0.0) {
        bail!("--age must be a number of seconds >= 0");
    }
    let now = utc_now_us();
    Ok(ObserverReport {
        time_usec: now.saturating_sub((args.age * 1e6) as u64),
        observer_id: args.observer,
        sequence: args
            .sequence
            .unwrap_or(u32::try_from(now / 1_000_000).unwrap_or(u32::MAX)),
        lat_e7: e7(args.lat, "lat")?,
        lon_e7: e7(args.lon, "lon")?,
        heading_deg: args.heading,
        speed_mps: args.speed.unwrap_or(f32::NAN),
        position_sigma_m: args.position_sigma.unwrap_or(f32::NAN),
        heading_sigma_deg: args.heading_sigma.unwrap_or(f32::NAN),
    })
}

/// Sends over iceoryx2 as a one-shot publisher must (see `sarpilot::ipc`): once the daemon's
/// status shows it has connected, and then until the status counts the report.
fn send_ipc(directory: &str, root: &str, report: ObserverReport) -> Result<()> {
    let node = ipc::node(directory)?;
    // The publisher first: any status after it means the daemon has connected to it.
    let sender = ipc::Sender::<ObserverReport>::open(&node, root, ipc::REPORTS)?;
    let status = ipc::status_subscriber(&node, root)?;
    let handled = |s: &sarpilot::report::SearchStatus| s.reports_accepted + s.reports_rejected;
    let before = latest_status(&node, &status, Duration::from_secs(3), |_| true)
        .with_context(|| format!("no daemon publishes {root}/{}", ipc::STATUS))?;
    if sender.send(report)? == 0 {
        bail!("no daemon is subscribed to {root}/{}", ipc::REPORTS);
    }
    let after = latest_status(&node, &status, Duration::from_secs(3), |s| {
        handled(s) > handled(&before)
    })
    .context("the daemon did not take the report")?;
    if after.reports_accepted > before.reports_accepted {
        println!(
            "report {} of observer {} accepted ({root}/{})",
            report.sequence,
            report.observer_id,
            ipc::REPORTS
        );
        Ok(())
    } else {
        bail!("report rejected by the daemon (its log gives the reason)")
    }
}

/// Puts the report on the fleet bus, then waits for a drone to pass it on to the others (its
/// sign of acceptance: a rejected report, or a repeat of a known sighting, is not).
async fn send_zenoh(args: &ReportArgs, report: ObserverReport) -> Result<()> {
    use sarpilot::fleet::wire::{Body, Sender, WireReport};
    let bus = sarpilot::fleet::ground::GroundBus::open(&args.bus).await?;
    let unknown = |v: f32| v.is_finite().then_some(f64::from(v));
    let wire = WireReport {
        time_unix_s: report.time_usec as f64 / 1e6,
        observer_id: report.observer_id,
        sequence: report.sequence,
        lat_deg: f64::from(report.lat_e7) / 1e7,
        lon_deg: f64::from(report.lon_e7) / 1e7,
        heading_deg: f64::from(report.heading_deg),
        speed_mps: unknown(report.speed_mps),
        position_sigma_m: unknown(report.position_sigma_m),
        heading_sigma_deg: unknown(report.heading_sigma_deg),
    };
    let mut accepted_by = None;
    let mut drone_heard = false;
    let send = bus.report(&args.ground_name, utc_now_us(), 0, wire.clone());
    bus.listen(Duration::from_secs(5), send, |envelope, _| {
        drone_heard |= matches!(envelope.from, Sender::Drone(_));
        if let (Sender::Drone(id), Body::Report(r)) = (&envelope.from, &envelope.body)
            && r.heading_deg == wire.heading_deg
        {
            accepted_by = Some(*id);
            return false;
        }
        true
    })
    .await?;
    let _ = bus.session.close().await;
    match accepted_by {
        Some(id) => {
            println!(
                "report {} of observer {} accepted by drone {id} of fleet {}",
                report.sequence, report.observer_id, args.bus.fleet
            );
            Ok(())
        }
        None if !drone_heard => bail!(
            "report sent to fleet {}, but no drone heard in 5 s: are the drones on, in this fleet, with this key?",
            args.bus.fleet
        ),
        None => bail!(
            "report sent to fleet {}, but no drone passed it on within 5 s: rejected (the drones' logs say why) or a repeat of a sighting they know",
            args.bus.fleet
        ),
    }
}

/// The first status within `timeout` that satisfies `wanted`.
fn latest_status(
    node: &iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
    status: &ipc::StatusSubscriber,
    timeout: Duration,
    wanted: impl Fn(&sarpilot::report::SearchStatus) -> bool,
) -> Option<sarpilot::report::SearchStatus> {
    let deadline = std::time::Instant::now() + timeout;
    while std::time::Instant::now() < deadline {
        while let Ok(Some(sample)) = status.receive() {
            let ipc::Shared(latest) = *sample.payload();
            if wanted(&latest) {
                return Some(latest);
            }
        }
        if node.wait(Duration::from_millis(20)).is_err() {
            return None;
        }
    }
    None
}

async fn send_mavlink(args: &ReportArgs, report: ObserverReport, signing: Signing) -> Result<()> {
    let mut connection = mavlink::connect_async::<Message>(&args.via)
        .await
        .with_context(|| format!("opening {}", args.via))?;
    connection.set_protocol_version(mavlink::MavlinkVersion::V2);
    let header = mavlink::MavHeader {
        system_id: GROUND_SYSTEM_ID,
        component_id: GROUND_COMPONENT_ID,
        sequence: 0,
    };
    match args.form {
        Form::Message => {
            let message = Message::OBSERVER_REPORT(to_dialect(&report, args.target_system));
            connection
                .send_raw(&signing.frame(header, &message))
                .await
                .context("sending")?;
            println!(
                "OBSERVER_REPORT {} of observer {} sent to {}",
                report.sequence, report.observer_id, args.via
            );
            Ok(())
        }
        Form::Command => {
            let command = Message::COMMAND_INT(COMMAND_INT_DATA {
                param1: report.heading_deg,
                param2: report.speed_mps,
                param3: report.observer_id as f32,
                // A float holds integers exactly only to 2^24: without --sequence the drone
                // numbers the reports itself.
                param4: args.sequence.map_or(f32::NAN, |s| s as f32),
                x: report.lat_e7,
                y: report.lon_e7,
                z: 0.0,
                command: MavCmd::MAV_CMD_USER_1,
                target_system: args.target_system,
                target_component: ONBOARD_COMPONENT_ID,
                frame: MavFrame::MAV_FRAME_GLOBAL,
                current: 0,
                autocontinue: 0,
            });
            // Resends are answered with the first result, never acted on twice.
            for _attempt in 0..3 {
                connection
                    .send_raw(&signing.frame(header, &command))
                    .await?;
                let ack = tokio::time::timeout(Duration::from_secs(1), async {
                    loop {
                        let raw = connection.recv_raw().await?;
                        if let Ok(Frame {
                            message: Message::COMMAND_ACK(ack),
                            header,
                            ..
                        }) = Frame::decode(raw)
                            && header.component_id == ONBOARD_COMPONENT_ID
                            && ack.command == MavCmd::MAV_CMD_USER_1
                        {
                            return Ok::<_, anyhow::Error>(ack.result);
                        }
                    }
                })
                .await;
                match ack {
                    Ok(Ok(MavResult::MAV_RESULT_ACCEPTED)) => {
                        println!("report accepted by the drone");
                        return Ok(());
                    }
                    Ok(Ok(result)) => bail!("report refused by the drone: {result:?}"),
                    Ok(Err(e)) => return Err(e),
                    Err(_elapsed) => continue,
                }
            }
            bail!("no COMMAND_ACK from {} after 3 attempts", args.via)
        }
    }
}
