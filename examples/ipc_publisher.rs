//! An on-board process publishing to the daemon over iceoryx2, as a radio bridge or a vision
//! pipeline would: plain iceoryx2 calls, no sarpilot code but the payload types (`#[repr(C)]`,
//! carried in the transparent `ipc::Shared`, so C and C++ processes can declare the same
//! structs with the same iceoryx2 type names, "sarpilot::ObserverReport" and
//! "sarpilot::Detection").
//!
//! `cargo run --example ipc_publisher -- LAT LON HEADING` sends one observer report to the
//! daemon's `sarpilot/observer-reports`; `... -- LAT LON detect` sends a detection instead.
//! On a drone with the package, iceoryx2 keeps its files in the daemon's `[ipc] directory`:
//! run it as user sarpilot with `SARPILOT_IPC_DIRECTORY=/run/sarpilot/iceoryx2`.

use iceoryx2::prelude::*;
use sarpilot::clock::utc_now_us;
use sarpilot::ipc::Shared;
use sarpilot::report::{Detection, ObserverReport, SearchStatus, to_e7};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [lat, lon, what] = args.as_slice() else {
        return Err("usage: ipc_publisher LAT LON HEADING|detect".into());
    };
    let degrees_e7 = |text: &str| -> Result<i32, Box<dyn std::error::Error>> {
        to_e7(text.parse()?).ok_or_else(|| format!("{text} is not a coordinate").into())
    };
    let (lat_e7, lon_e7) = (degrees_e7(lat)?, degrees_e7(lon)?);
    set_log_level(LogLevel::Error);
    // The same root path as the daemon's, or iceoryx2's default.
    let mut config = Config::global_config().clone();
    if let Ok(directory) = std::env::var("SARPILOT_IPC_DIRECTORY") {
        let root = format!("{}/", directory.trim_end_matches('/'));
        config.global.set_root_path(&Path::new(root.as_bytes())?);
    }
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()?;
    let now = utc_now_us();
    // The daemon connects to new publishers once a second, just before it publishes its
    // status: a one-shot publisher waits for a status sample before sending.
    let status_name: ServiceName = "sarpilot/status".try_into()?;
    let status = node
        .service_builder(&status_name)
        .publish_subscribe::<Shared<SearchStatus>>()
        .open()?
        .subscriber_builder()
        .create()?;
    let wait_for_status = || -> Result<(), Box<dyn std::error::Error>> {
        for _ in 0..150 {
            if status.receive()?.is_some() {
                return Ok(());
            }
            node.wait(std::time::Duration::from_millis(20))?;
        }
        Err("no status from the daemon on sarpilot/status".into())
    };
    let sequence = u32::try_from(now / 1_000_000)?;
    let delivered = if what == "detect" {
        let detection = Detection {
            time_usec: now,
            detector_id: 1,
            sequence,
            lat_e7,
            lon_e7,
            confidence: 0.9,
            reserved: 0,
        };
        publish(
            &node,
            "sarpilot/detections",
            Shared(detection),
            wait_for_status,
        )?
    } else {
        let report = ObserverReport {
            time_usec: now,
            observer_id: 100,
            sequence,
            lat_e7,
            lon_e7,
            heading_deg: what.parse()?,
            speed_mps: f32::NAN,
            position_sigma_m: f32::NAN,
            heading_sigma_deg: f32::NAN,
        };
        publish(
            &node,
            "sarpilot/observer-reports",
            Shared(report),
            wait_for_status,
        )?
    };
    println!("delivered to {delivered} subscriber(s)");
    // A publisher's samples leave with it: stay until the next status, by which the daemon
    // has taken them.
    wait_for_status()?;
    Ok(())
}

/// Publishes one sample, then notifies the event service of the same name: the daemon sleeps
/// on it and wakes at once. Returns how many subscribers got it.
fn publish<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    service: &str,
    value: T,
    wait_for_status: impl Fn() -> Result<(), Box<dyn std::error::Error>>,
) -> Result<usize, Box<dyn std::error::Error>> {
    let name: ServiceName = service.try_into()?;
    let publisher = node
        .service_builder(&name)
        .publish_subscribe::<T>()
        .open()?
        .publisher_builder()
        .create()?;
    let notifier = node
        .service_builder(&name)
        .event()
        .open()?
        .notifier_builder()
        .create()?;
    wait_for_status()?;
    let delivered = publisher.loan_uninit()?.write_payload(value).send()?;
    notifier.notify()?;
    Ok(delivered)
}
