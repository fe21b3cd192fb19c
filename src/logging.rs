//! Logging through the `log` facade: to journald (with structured fields) when the process
//! runs under it, human-readable to stderr otherwise.

use serde::{Deserialize, Serialize};

/// Where the log goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LogOutput {
    /// journald when the process runs under it (systemd), stderr otherwise.
    Auto,
    Journal,
    Stderr,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    pub output: LogOutput,
    /// error, warn, info, debug or trace; `RUST_LOG` overrides it.
    pub level: String,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self {
            output: LogOutput::Auto,
            level: "info".into(),
        }
    }
}

/// The level: `RUST_LOG` (a plain level) wins over the configuration.
fn level(config: &LogConfig) -> log::LevelFilter {
    std::env::var("RUST_LOG")
        .ok()
        .and_then(|v| v.parse().ok())
        .or_else(|| config.level.parse().ok())
        .unwrap_or(log::LevelFilter::Info)
}

/// Installs the logger; returns where the log goes.
pub fn init(config: &LogConfig) -> &'static str {
    let level = level(config);
    let journal = match config.output {
        LogOutput::Journal => true,
        LogOutput::Stderr => false,
        LogOutput::Auto => systemd_journal_logger::connected_to_journal(),
    };
    if journal {
        let installed = systemd_journal_logger::JournalLog::new()
            .map(|j| j.with_syslog_identifier("sarpilot".to_string()))
            .map_err(|e| e.to_string())
            .and_then(|j| j.install().map_err(|e| e.to_string()));
        match installed {
            Ok(()) => {
                log::set_max_level(level);
                return "journal";
            }
            Err(e) => eprintln!("journald unavailable ({e}); logging to stderr"),
        }
    }
    init_stderr(level);
    "stderr"
}

/// Human-readable lines on stderr, with the structured fields after the message.
pub fn init_stderr(level: log::LevelFilter) {
    // The logger's own filter lets through whatever a level could ask for; the level itself is
    // `log::max_level`, which a reload (SIGHUP) changes. RUST_LOG, when set, filters as it says.
    let from_environment = std::env::var_os("RUST_LOG").is_some();
    let _ = env_logger::Builder::new()
        .filter_level(log::LevelFilter::Trace)
        .parse_env("RUST_LOG")
        .try_init();
    if !from_environment {
        log::set_max_level(level);
    }
}

/// Applies a new level (SIGHUP).
pub fn set_level(config: &LogConfig) {
    log::set_max_level(level(config));
}
