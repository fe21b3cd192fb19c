//! The fleet over Zenoh, what the daemon and the ground tools share: the `[fleet]`
//! configuration and its checks, the Zenoh session's configuration, the key, the wire format
//! (`wire`) and publishing on it. The daemon's side of the bus is `daemon::fleet_link`; the
//! ground station's is `ground`.

pub mod ground;
pub mod wire;

pub use sarpilot_core::fleet::*;

use anyhow::{Context as _, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use wire::Envelope;

/// Observer ids a drone passes its accepted reports on under: `FLEET_OBSERVER_BASE + id`,
/// so the input gate's per-observer sequence and rate checks apply to each drone.
pub const FLEET_OBSERVER_BASE: u32 = 0xF000_0000;

/// How the drone joins a fleet. Off by default; on, signed unless `require_signing = false`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FleetConfig {
    pub enabled: bool,
    /// The fleet's name: every key expression is under `sarpilot/<name>/`.
    pub name: String,
    /// This drone's id in the fleet, 1-65535, unique.
    pub drone_id: u16,
    /// `peer`: a peer of the mesh (the radio's IP network, or loopback); `client`: of a
    /// router at the ground station (`sarpilot fleet router`, or zenohd).
    pub mode: ZenohMode,
    /// Zenoh endpoints to listen on (a peer only), e.g. `tcp/10.0.0.1:7447`.
    pub listen: Vec<String>,
    /// Zenoh endpoints to connect to (the other peers, or the router), e.g.
    /// `tcp/10.0.0.2:7447`; retried while they are away.
    pub connect: Vec<String>,
    /// Find peers by UDP multicast (on a mesh radio's network); off: only `connect`.
    pub multicast_scouting: bool,
    /// A member not heard for this long is gone: the others take over its cells.
    pub silence_timeout_s: f64,
    /// A look this old may be flown again (a moving survivor makes old looks stale).
    pub look_staleness_s: f64,
    /// This drone's status goes out this often.
    pub status_interval_s: f64,
    /// A 32-byte key (raw or hex, mode 0600; `sarpilot fleet keygen` writes one) the fleet
    /// signs its messages with (HMAC-SHA256 in the Zenoh attachment).
    pub signing_key_file: PathBuf,
    /// Refuse unsigned messages. `false` is an unsigned fleet, which anyone on its network
    /// can speak for: warned about at every start.
    pub require_signing: bool,
    /// The drone ids of the fleet; empty: any id that signs with the fleet's key. A
    /// drone's rank among them is its altitude layer, and the take-offs are sequenced by it.
    pub members: Vec<u16>,
    /// Between two drones' altitude layers: the lowest flies at `[search] altitude_m`.
    pub layer_spacing_m: f64,
    /// Between two drones' take-offs, the top layer first.
    pub take_off_stagger_s: f64,
    /// The horizontal keep-out around a drone less than a layer apart vertically: no leg is
    /// flown into it, and landings at a shared home go one at a time, the lowest first.
    pub keep_out_m: f64,
    /// A member that falls silent in the air (its daemon dead, its autopilot's failsafe
    /// flying it home) is kept out of over its home for at most this long; 0: for as long as
    /// this drone's own return would take from where it was, half as long again and 15 s.
    pub silent_return_s: f64,
    /// A message sent further than this from this drone's clock, either way, is refused: a
    /// replay from an earlier flight, or a sender whose clock is wrong.
    pub max_clock_offset_s: f64,
    /// A Zenoh configuration file (JSON5) for what sarpilot does not expose (user and
    /// password, ...); the keys above are set on top of it.
    pub zenoh_config: PathBuf,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ZenohMode {
    Peer,
    Client,
}

/// What a Zenoh session is: the drones' two modes, or the ground's router.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionRole {
    Peer,
    Client,
    Router,
}

impl From<ZenohMode> for SessionRole {
    fn from(mode: ZenohMode) -> Self {
        match mode {
            ZenohMode::Peer => SessionRole::Peer,
            ZenohMode::Client => SessionRole::Client,
        }
    }
}

impl Default for FleetConfig {
    fn default() -> Self {
        let core = FleetSettings::new(1);
        Self {
            enabled: false,
            name: "sarpilot".into(),
            drone_id: 1,
            mode: ZenohMode::Peer,
            // Nothing by default: a listen on 7447 would collide with a router on the same
            // host (a ground station that is also a test bench).
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            silence_timeout_s: core.silence_timeout_s,
            look_staleness_s: core.look_staleness_s,
            status_interval_s: core.status_interval_s,
            signing_key_file: PathBuf::new(),
            require_signing: true,
            members: Vec::new(),
            layer_spacing_m: core.layer_spacing_m,
            take_off_stagger_s: core.take_off_stagger_s,
            keep_out_m: core.keep_out_m,
            silent_return_s: core.silent_return_s,
            max_clock_offset_s: 30.0,
            zenoh_config: PathBuf::new(),
        }
    }
}

/// The largest message Zenoh reassembles: a fleet message is a few hundred bytes, and a
/// larger one is dropped by Zenoh before it takes memory.
pub const ZENOH_MAX_MESSAGE: usize = 64 * 1024;

/// A Zenoh endpoint sarpilot can use: `tcp/HOST:PORT` (the only transport built in), a
/// host name, an IPv4 address or a bracketed IPv6 one, a port 1-65535.
pub fn check_endpoint(endpoint: &str) -> Result<(), String> {
    let address = endpoint.split('#').next().unwrap_or("");
    let Some(rest) = address.strip_prefix("tcp/") else {
        return Err(format!(
            "{endpoint:?}: only tcp/HOST:PORT endpoints are built in"
        ));
    };
    let Some((host, port)) = rest.rsplit_once(':') else {
        return Err(format!("{endpoint:?}: no port (tcp/HOST:PORT)"));
    };
    match port.parse::<u16>() {
        Ok(p) if p > 0 => {}
        _ => return Err(format!("{endpoint:?}: port {port:?} is not 1-65535")),
    }
    let host_ok = if let Some(v6) = host.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
        v6.parse::<std::net::Ipv6Addr>().is_ok()
    } else {
        !host.is_empty()
            && host.len() <= 253
            && host
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'.' || b == b'-')
    };
    if !host_ok {
        return Err(format!("{endpoint:?}: {host:?} is not a host"));
    }
    Ok(())
}

/// The most drones a fleet lists: each has its own altitude layer, and 32 layers at the
/// least spacing already span 248 m.
pub const MAX_MEMBERS: usize = 32;

/// The most endpoints to listen on or connect to (a drone's radios, or its routers).
pub const MAX_ENDPOINTS: usize = 16;

impl FleetConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !wire::valid_name(&self.name) {
            return Err("fleet.name: 1-64 letters, digits, - or _".into());
        }
        if self.drone_id == 0 {
            return Err("fleet.drone_id: 1-65535".into());
        }
        for (key, v, lo, hi) in [
            (
                "fleet.silence_timeout_s",
                self.silence_timeout_s,
                0.5,
                600.0,
            ),
            ("fleet.look_staleness_s", self.look_staleness_s, 1.0, 3600.0),
            ("fleet.status_interval_s", self.status_interval_s, 0.1, 60.0),
            (
                "fleet.max_clock_offset_s",
                self.max_clock_offset_s,
                1.0,
                600.0,
            ),
            ("fleet.layer_spacing_m", self.layer_spacing_m, 8.0, 50.0),
            (
                "fleet.take_off_stagger_s",
                self.take_off_stagger_s,
                0.0,
                120.0,
            ),
            ("fleet.keep_out_m", self.keep_out_m, 5.0, 200.0),
            ("fleet.silent_return_s", self.silent_return_s, 0.0, 3600.0),
        ] {
            crate::bounds::within(v, lo, hi).map_err(|reason| format!("{key}: {reason}"))?;
        }
        if self.status_interval_s * 2.0 > self.silence_timeout_s {
            return Err(
                "fleet.silence_timeout_s: must be at least twice fleet.status_interval_s".into(),
            );
        }
        if self.require_signing && self.signing_key_file.as_os_str().is_empty() {
            return Err("fleet.signing_key_file: a fleet is signed; write a key with `sarpilot fleet keygen PATH` and name it here, or set fleet.require_signing = false for an unsigned fleet"
                .into());
        }
        for (key, endpoints) in [
            ("fleet.listen", &self.listen),
            ("fleet.connect", &self.connect),
        ] {
            if endpoints.len() > MAX_ENDPOINTS {
                return Err(format!("{key}: at most {MAX_ENDPOINTS} endpoints"));
            }
            for endpoint in endpoints {
                check_endpoint(endpoint).map_err(|e| format!("{key}: {e}"))?;
            }
        }
        match self.mode {
            ZenohMode::Client if self.connect.is_empty() => {
                return Err("fleet.connect: a client needs the router's endpoint".into());
            }
            ZenohMode::Client if !self.listen.is_empty() => {
                return Err(
                    "fleet.listen: a client does not listen (its router does): leave it empty"
                        .into(),
                );
            }
            ZenohMode::Peer
                if self.listen.is_empty()
                    && self.connect.is_empty()
                    && !self.multicast_scouting =>
            {
                return Err(
                    "fleet: a peer needs fleet.listen, fleet.connect or fleet.multicast_scouting"
                        .into(),
                );
            }
            _ => {}
        }
        if self.members.len() > MAX_MEMBERS {
            return Err(format!("fleet.members: at most {MAX_MEMBERS} drones"));
        }
        if self.members.contains(&0) {
            return Err("fleet.members: drone ids are 1-65535".into());
        }
        if !self.members.is_empty() && !self.members.contains(&self.drone_id) {
            return Err("fleet.members: must include fleet.drone_id".into());
        }
        Ok(())
    }

    /// What `validate` cannot see: the key file (readable, not readable by others, 32
    /// bytes) and the Zenoh configuration file.
    pub fn check_files(&self) -> Result<(), (&'static str, String)> {
        self.key()
            .map_err(|e| ("fleet.signing_key_file", format!("{e:#}")))?;
        self.session_config()
            .map_err(|e| ("fleet.zenoh_config", format!("{e:#}")))?;
        Ok(())
    }

    /// The mission's side of it. The layer is the rank among the members (by id), or
    /// the id less one without a member list; take-offs are sequenced only with one.
    pub fn settings(&self) -> FleetSettings {
        let mut members = self.members.clone();
        members.sort_unstable();
        members.dedup();
        let (layer, layers) = match members.iter().position(|&m| m == self.drone_id) {
            Some(rank) => (rank, members.len()),
            None => {
                let rank = usize::from(self.drone_id.saturating_sub(1));
                (rank, rank + 1)
            }
        };
        FleetSettings {
            drone_id: self.drone_id,
            silence_timeout_s: self.silence_timeout_s,
            look_staleness_s: self.look_staleness_s,
            status_interval_s: self.status_interval_s,
            layer: u16::try_from(layer).unwrap_or(u16::MAX),
            layers: u16::try_from(layers).unwrap_or(u16::MAX),
            layer_spacing_m: self.layer_spacing_m,
            take_off_stagger_s: self.take_off_stagger_s,
            keep_out_m: self.keep_out_m,
            silent_return_s: self.silent_return_s,
        }
    }

    pub fn key(&self) -> Result<Option<[u8; 32]>> {
        if self.signing_key_file.as_os_str().is_empty() {
            return Ok(None);
        }
        crate::vehicle::load_key(&self.signing_key_file)
            .map(Some)
            .map_err(anyhow::Error::from)
    }

    /// The Zenoh session's configuration.
    pub fn session_config(&self) -> Result<zenoh::Config> {
        let file =
            (!self.zenoh_config.as_os_str().is_empty()).then_some(self.zenoh_config.as_path());
        let mut config = zenoh_config(
            self.mode.into(),
            &self.listen,
            &self.connect,
            self.multicast_scouting,
            file,
        )?;
        // Keep connecting to an endpoint that is not up yet (a drone still booting, a
        // router down): the session opens in the background, so this holds nothing.
        set(&mut config, "connect/timeout_ms", "-1".into())?;
        set(&mut config, "connect/exit_on_failure", "false".into())?;
        Ok(config)
    }
}

fn set(config: &mut zenoh::Config, key: &str, value: String) -> Result<()> {
    config
        .insert_json5(key, &value)
        .map_err(|e| anyhow::anyhow!("zenoh {key} = {value}: {e}"))
}

/// A Zenoh configuration from the few settings sarpilot exposes, on top of `file` (a Zenoh
/// configuration file) when given, with the limits that bound its memory.
pub fn zenoh_config(
    role: SessionRole,
    listen: &[String],
    connect: &[String],
    multicast_scouting: bool,
    file: Option<&Path>,
) -> Result<zenoh::Config> {
    let mut config = match file {
        // JSON5 only, read here: Zenoh's own file reader would also take YAML, and link a
        // YAML parser into the daemon for a format the docs do not offer.
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            zenoh::Config::from_json5(&text)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        }
        None => zenoh::Config::default(),
    };
    let mode = match role {
        SessionRole::Peer => "peer",
        SessionRole::Client => "client",
        SessionRole::Router => "router",
    };
    set(&mut config, "mode", format!("{mode:?}"))?;
    // A file's own endpoints stand unless sarpilot's settings name some.
    if !listen.is_empty() || file.is_none() {
        set(
            &mut config,
            "listen/endpoints",
            serde_json::to_string(listen)?,
        )?;
    }
    if !connect.is_empty() || file.is_none() {
        set(
            &mut config,
            "connect/endpoints",
            serde_json::to_string(connect)?,
        )?;
    }
    set(
        &mut config,
        "scouting/multicast/enabled",
        multicast_scouting.to_string(),
    )?;
    // A listen that fails (the address in use) fails the open, which is retried.
    set(&mut config, "listen/exit_on_failure", "true".into())?;
    // Back within a second of a router's or a peer's return.
    set(
        &mut config,
        "connect/retry",
        r#"{"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2.0}"#.into(),
    )?;
    // Zenoh drops a message larger than this while reassembling it, before it takes memory.
    set(
        &mut config,
        "transport/link/rx/max_message_size",
        ZENOH_MAX_MESSAGE.to_string(),
    )?;
    Ok(config)
}

/// Writes a new fleet key: 32 random bytes in hex, mode 0600, never over an existing file.
pub fn write_key(path: &Path) -> Result<()> {
    use rand::RngCore as _;
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let mut key = [0u8; 32];
    rand::rng().fill_bytes(&mut key);
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("{}", path.display()))?;
    writeln!(file, "{}", hex::encode(key)).with_context(|| format!("{}", path.display()))?;
    Ok(())
}

/// Publishes one message under its sender's key expression.
pub async fn put(
    session: &zenoh::Session,
    envelope: &Envelope,
    key: Option<&[u8; 32]>,
) -> Result<()> {
    let (payload, signature) = wire::encode(envelope, key);
    let key_expr = wire::key_expr(&envelope.fleet, &envelope.from, envelope.body.kind());
    let put = session.put(key_expr, payload);
    let put = match signature {
        Some(signature) => put.attachment(signature.into_bytes()),
        None => put,
    };
    put.await.map_err(|e| anyhow::anyhow!("zenoh put: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_zenoh_configuration_file_is_read_as_json5_and_a_yaml_one_is_refused_with_its_path() {
        let dir =
            std::env::temp_dir().join(format!("sarpilot-zenoh-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let json5 = dir.join("zenoh.json5");
        // JSON5: comments and unquoted keys; the timeout is ours to keep or override.
        std::fs::write(&json5, "{ // the site's settings\n  mode: 'router', }\n").expect("write");
        let config = zenoh_config(SessionRole::Client, &[], &[], false, Some(&json5))
            .expect("a JSON5 file is read");
        assert_eq!(config.get_json("mode").expect("mode"), "\"client\"");
        let yaml = dir.join("zenoh.yaml");
        std::fs::write(&yaml, "mode: router\nlisten:\n  endpoints: []\n").expect("write");
        let error = zenoh_config(SessionRole::Client, &[], &[], false, Some(&yaml))
            .expect_err("YAML is not a format sarpilot reads")
            .to_string();
        assert!(error.contains("zenoh.yaml"), "{error}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn endpoints_are_checked() {
        for good in [
            "tcp/127.0.0.1:7447",
            "tcp/router.local:7447",
            "tcp/[::1]:7447",
            "tcp/10.0.0.2:7447#iface=wlan0",
        ] {
            assert_eq!(check_endpoint(good), Ok(()), "{good}");
        }
        for (bad, why) in [
            ("tcp/127.0.0.1:99999", "1-65535"),
            ("tcp/127.0.0.1:0", "1-65535"),
            ("quic/127.0.0.1:7447", "only tcp"),
            ("udp/127.0.0.1:7447", "only tcp"),
            ("garbage", "only tcp"),
            ("tcp/127.0.0.1", "no port"),
            ("tcp/:7447", "not a host"),
            ("tcp/[zz]:7447", "not a host"),
            ("tcp/a b:7447", "not a host"),
        ] {
            let got = check_endpoint(bad);
            assert!(
                got.as_ref().is_err_and(|e| e.contains(why)),
                "{bad}: {got:?}"
            );
        }
    }

    fn enabled() -> FleetConfig {
        FleetConfig {
            enabled: true,
            signing_key_file: "/etc/sarpilot/fleet.key".into(),
            connect: vec!["tcp/10.0.0.1:7447".into()],
            ..FleetConfig::default()
        }
    }

    #[test]
    fn a_fleet_is_signed_unless_told_otherwise_and_bad_values_are_named() {
        // The default, turned on without a key: refused, saying how to make one.
        let unkeyed = FleetConfig {
            enabled: true,
            connect: vec!["tcp/10.0.0.1:7447".into()],
            ..FleetConfig::default()
        };
        assert!(
            unkeyed
                .validate()
                .is_err_and(|e| e.contains("sarpilot fleet keygen"))
        );
        let unsigned = FleetConfig {
            require_signing: false,
            ..unkeyed
        };
        assert_eq!(unsigned.validate(), Ok(()));
        assert_eq!(enabled().validate(), Ok(()));
        // The shipped default listens nowhere: no collision with a router on 7447.
        assert!(FleetConfig::default().listen.is_empty());
        let cases = [
            (
                FleetConfig {
                    name: "a/b".into(),
                    ..enabled()
                },
                "fleet.name",
            ),
            (
                FleetConfig {
                    silence_timeout_s: 1.0,
                    ..enabled()
                },
                "twice",
            ),
            (
                FleetConfig {
                    mode: ZenohMode::Client,
                    connect: vec![],
                    ..enabled()
                },
                "fleet.connect",
            ),
            (
                FleetConfig {
                    mode: ZenohMode::Client,
                    listen: vec!["tcp/127.0.0.1:7447".into()],
                    ..enabled()
                },
                "a client does not listen",
            ),
            (
                FleetConfig {
                    connect: vec![],
                    ..enabled()
                },
                "a peer needs",
            ),
            (
                FleetConfig {
                    connect: vec!["tcp/10.0.0.1:99999".into()],
                    ..enabled()
                },
                "fleet.connect",
            ),
            (
                FleetConfig {
                    listen: vec!["quic/0.0.0.0:7447".into()],
                    ..enabled()
                },
                "fleet.listen",
            ),
            (
                FleetConfig {
                    members: vec![2, 3],
                    ..enabled()
                },
                "fleet.members",
            ),
            (
                FleetConfig {
                    members: (1..=33).collect(),
                    ..enabled()
                },
                "fleet.members: at most 32",
            ),
            (
                FleetConfig {
                    connect: (0..17).map(|i| format!("tcp/10.0.0.{i}:7447")).collect(),
                    ..enabled()
                },
                "fleet.connect: at most 16",
            ),
        ];
        for (config, key) in cases {
            let got = config.validate();
            assert!(
                got.as_ref().is_err_and(|e| e.contains(key)),
                "{key}: {got:?}"
            );
        }
        assert!(enabled().session_config().is_ok());
    }

    #[test]
    fn a_written_key_is_private_and_loads_and_is_never_overwritten() {
        use std::os::unix::fs::PermissionsExt as _;
        let dir = std::env::temp_dir().join(format!("sarpilot-keygen-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("fleet.key");
        write_key(&path).expect("written");
        let mode = std::fs::metadata(&path)
            .expect("exists")
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
        assert!(crate::vehicle::load_key(&path).is_ok());
        assert!(write_key(&path).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
