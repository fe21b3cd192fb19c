//! The ground station's end of the fleet bus: a Zenoh session that reads the drones' news
//! and puts observer reports and the operator's answers to detections on the bus
//! (`sarpilot fleet status`, `sarpilot report --via zenoh`, `sarpilot detection confirm|reject
//! --via zenoh`).

use super::wire::{self, Body, Checks, Envelope, Sender, WIRE_VERSION, WireCommand, WireReport};
use super::{SessionRole, zenoh_config};
use anyhow::{Context as _, Result, bail};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Where and how the ground station joins the bus.
#[derive(Debug, Clone, clap::Args)]
pub struct BusArgs {
    /// The fleet's name (`[fleet] name` on the drones).
    #[arg(long, default_value = "sarpilot")]
    pub fleet: String,
    /// Zenoh endpoints to connect to: a drone's `listen` or the router, e.g.
    /// `tcp/10.0.0.2:7447`.
    #[arg(long = "zenoh-connect")]
    pub connect: Vec<String>,
    /// Zenoh endpoints to listen on (the drones connect here).
    #[arg(long = "zenoh-listen")]
    pub listen: Vec<String>,
    /// `client` of a router (`sarpilot fleet router`, zenohd), or a `peer` of the drones.
    #[arg(long = "zenoh-mode", value_enum, default_value = "peer")]
    pub mode: BusMode,
    /// The fleet's key file (32 bytes, raw or hex, mode 0600): messages are signed and
    /// only signed ones are read.
    #[arg(long = "fleet-key")]
    pub key: Option<std::path::PathBuf>,
}

/// How long the ground's tools try to reach a router or a peer before saying so.
pub const REACH_TIMEOUT: Duration = Duration::from_secs(3);

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum BusMode {
    Peer,
    Client,
}

/// An open ground session.
pub struct GroundBus {
    pub session: zenoh::Session,
    pub fleet: String,
    key: Option<[u8; 32]>,
}

impl GroundBus {
    pub async fn open(args: &BusArgs) -> Result<Self> {
        if !wire::valid_name(&args.fleet) {
            bail!("--fleet: 1-64 letters, digits, - or _");
        }
        if args.connect.is_empty() && args.listen.is_empty() {
            bail!("give --zenoh-connect (a drone or the router) or --zenoh-listen");
        }
        let key = args
            .key
            .as_deref()
            .map(crate::vehicle::load_key)
            .transpose()
            .context("--fleet-key")?;
        for endpoint in args.connect.iter().chain(&args.listen) {
            super::check_endpoint(endpoint).map_err(anyhow::Error::msg)?;
        }
        let role = match args.mode {
            BusMode::Peer => SessionRole::Peer,
            BusMode::Client => SessionRole::Client,
        };
        let mut config = zenoh_config(role, &args.listen, &args.connect, false, None)?;
        // A tool says what is wrong instead of waiting for ever.
        let timeout_ms = REACH_TIMEOUT.as_millis().to_string();
        config
            .insert_json5("connect/timeout_ms", &timeout_ms)
            .map_err(|e| anyhow::anyhow!("zenoh connect/timeout_ms: {e}"))?;
        let unreachable = || match args.mode {
            BusMode::Client => format!("router unreachable at {}", args.connect.join(", ")),
            BusMode::Peer => format!(
                "no drone or router reachable at {}",
                args.connect.join(", ")
            ),
        };
        let opened =
            tokio::time::timeout(REACH_TIMEOUT + Duration::from_secs(1), zenoh::open(config)).await;
        let session = match opened {
            Ok(Ok(session)) => session,
            Ok(Err(e)) if !args.connect.is_empty() => bail!("{}: {e}", unreachable()),
            Ok(Err(e)) => bail!("zenoh: {e}"),
            Err(_) => bail!("{}", unreachable()),
        };
        let bus = Self {
            session,
            fleet: args.fleet.clone(),
            key,
        };
        // A peer's connect is retried in the background: look for a link.
        if !args.connect.is_empty() && !bus.connected(Duration::from_secs(1)).await {
            let _ = bus.session.close().await;
            bail!("{}", unreachable());
        }
        Ok(bus)
    }

    /// Subscribes, runs `first` (a put whose answer must not be missed), then reads the
    /// fleet's messages for `window`, each checked as a drone checks them, until `each`
    /// returns false.
    pub async fn listen(
        &self,
        window: Duration,
        first: impl std::future::Future<Output = Result<()>>,
        mut each: impl FnMut(Envelope, Instant) -> bool,
    ) -> Result<()> {
        let subscriber = self
            .session
            .declare_subscriber(wire::fleet_key_expr(&self.fleet))
            .await
            .map_err(|e| anyhow::anyhow!("zenoh subscribe: {e}"))?;
        first.await?;
        let deadline = tokio::time::Instant::now() + window;
        while let Ok(Ok(sample)) = tokio::time::timeout_at(deadline, subscriber.recv_async()).await
        {
            let checks = Checks {
                fleet: &self.fleet,
                key: self.key.as_ref(),
                require_signing: self.key.is_some(),
                now_unix_s: crate::clock::utc_now_us() as f64 / 1e6,
                // The ground only reads; a drone's wrong clock shows in its own checks.
                max_offset_s: 3600.0,
            };
            let payload = sample.payload().to_bytes();
            let attachment = sample.attachment().map(|a| a.to_bytes());
            let key = sample.key_expr().as_str().to_string();
            match wire::decode(&key, &payload, attachment.as_deref(), &checks) {
                Ok(envelope) => {
                    if !each(envelope, Instant::now()) {
                        break;
                    }
                }
                Err(e) => log::warn!("{key}: {e}"),
            }
        }
        Ok(())
    }

    /// Waits until the session has a peer or a router, for `timeout`.
    pub async fn connected(&self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            let info = self.session.info();
            if info.peers_zid().await.next().is_some() || info.routers_zid().await.next().is_some()
            {
                return true;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        false
    }

    /// Puts an observer report on the bus as ground station `name`: `epoch` names this run
    /// of the tool (UTC microseconds at its start), `seq` the message in it.
    pub async fn report(&self, name: &str, epoch: u64, seq: u64, report: WireReport) -> Result<()> {
        self.put_as(name, epoch, seq, Body::Report(report)).await
    }

    /// Puts a confirm or reject of a drone's detection on the bus, as [`GroundBus::report`]
    /// does a report; the drone answers `(epoch, seq)` under its `answer`.
    pub async fn command(
        &self,
        name: &str,
        epoch: u64,
        seq: u64,
        command: WireCommand,
    ) -> Result<()> {
        self.put_as(name, epoch, seq, Body::Command(command)).await
    }

    async fn put_as(&self, name: &str, epoch: u64, seq: u64, body: Body) -> Result<()> {
        if !wire::valid_name(name) {
            bail!("the ground station's name: 1-64 letters, digits, - or _");
        }
        let envelope = Envelope {
            version: WIRE_VERSION,
            fleet: self.fleet.clone(),
            from: Sender::Ground(name.to_string()),
            epoch,
            seq,
            sent_unix_s: crate::clock::utc_now_us() as f64 / 1e6,
            body,
        };
        super::put(&self.session, &envelope, self.key.as_ref()).await
    }
}

/// This ground station's name on the bus unless told: the host's name (its first label), so
/// two laptops are two stations, or `ground` where the host's name is not a valid one.
pub fn default_ground_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .and_then(|host| host.trim().split('.').next().map(str::to_string))
        .filter(|name| wire::valid_name(name))
        .unwrap_or_else(|| "ground".to_string())
}

/// One drone's line in `fleet status`.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneRow {
    pub status: wire::WireStatus,
    pub heard: Instant,
}

fn point(p: Option<crate::geo::LatLon>) -> String {
    p.map_or("-".into(), |p| format!("{:.6},{:.6}", p.lat_deg, p.lon_deg))
}

/// The area most drones fly (ties: the lowest id's), which the others differ from.
fn fleet_area(rows: &BTreeMap<u16, DroneRow>) -> Option<&str> {
    let mut counts: BTreeMap<&str, (usize, u16)> = BTreeMap::new();
    for (&id, row) in rows {
        if let Some(area) = row.status.area.as_deref() {
            let entry = counts.entry(area).or_insert((0, id));
            entry.0 += 1;
            entry.1 = entry.1.min(id);
        }
    }
    counts
        .into_iter()
        .max_by(|a, b| a.1.0.cmp(&b.1.0).then(b.1.1.cmp(&a.1.1)))
        .map(|(area, _)| area)
}

/// A drone's area column: its fingerprint's first digits, or "area differs" from the
/// fleet's (a drone that does not count the others in its split, nor they it).
fn area_cell(area: Option<&str>, fleet: Option<&str>) -> String {
    match area {
        None => "-".into(),
        Some(a) if fleet.is_some_and(|f| f != a) => "area differs".into(),
        Some(a) => a.chars().take(8).collect(),
    }
}

/// The latest status of each drone heard.
pub fn status_table(rows: &BTreeMap<u16, DroneRow>, now: Instant) -> String {
    let fleet = fleet_area(rows);
    let mut out = format!(
        "{:>5}  {:<22} {:>21} {:>7} {:>8} {:>21} {:>21} {:>6} {:>7} {:>10} {:>8} {:>5} {:<12} {:>10}\n",
        "drone",
        "phase",
        "position",
        "alt",
        "battery",
        "target",
        "survivor",
        "cells",
        "reports",
        "detections",
        "rejected",
        "links",
        "area",
        "last heard"
    );
    for (id, row) in rows {
        let s = &row.status;
        out.push_str(&format!(
            "{id:>5}  {:<22} {:>21} {:>7} {:>8} {:>21} {:>21} {:>6} {:>7} {:>10} {:>8} {:>5} {:<12} {:>8.1} s\n",
            s.phase.name(),
            point(s.position),
            s.altitude_m.map_or("-".into(), |a| format!("{a:.1} m")),
            s.battery_percent.map_or("-".into(), |b| format!("{b:.0}%")),
            point(s.target),
            point(s.survivor),
            s.cells_searched,
            s.reports_accepted,
            s.detections,
            s.rejected,
            s.links,
            area_cell(s.area.as_deref(), fleet),
            now.saturating_duration_since(row.heard).as_secs_f64(),
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(area: Option<&str>, heard: Instant) -> DroneRow {
        DroneRow {
            status: wire::WireStatus {
                phase: crate::mission::Phase::Patrol,
                position: None,
                battery_percent: None,
                target: None,
                cells_searched: 0,
                rejected: 0,
                altitude_m: None,
                survivor: None,
                reports_accepted: 0,
                detections: 0,
                links: 1,
                area: area.map(str::to_string),
            },
            heard,
        }
    }

    #[test]
    fn the_table_names_a_drone_flying_another_area() {
        let now = Instant::now();
        let a = "00000000000000aa";
        let b = "00000000000000bb";
        let rows: BTreeMap<u16, DroneRow> = [
            (1, row(Some(a), now)),
            (2, row(Some(b), now)),
            (3, row(Some(a), now)),
            (4, row(None, now)),
        ]
        .into_iter()
        .collect();
        let table = status_table(&rows, now);
        let line = |id: &str| {
            table
                .lines()
                .find(|l| l.split_whitespace().next() == Some(id))
                .unwrap_or_default()
                .to_string()
        };
        assert!(line("2").contains("area differs"), "{table}");
        for id in ["1", "3", "4"] {
            assert!(!line(id).contains("area differs"), "{table}");
        }
        assert!(line("1").contains("00000000"), "{table}");
        // Two drones, two areas: the lower id's is the fleet's.
        let two: BTreeMap<u16, DroneRow> = [(1, row(Some(a), now)), (2, row(Some(b), now))]
            .into_iter()
            .collect();
        let table = status_table(&two, now);
        assert!(
            table
                .lines()
                .nth(2)
                .is_some_and(|l| l.contains("area differs")),
            "{table}"
        );
    }
}
