//! The sarpilot MAVLink dialect: common.xml plus OBSERVER_REPORT and SEARCH_STATUS
//! (`mavlink/sarpilot.xml`), generated at build time.

include!(concat!(env!("OUT_DIR"), "/dialect.rs"));

pub use generated::*;
