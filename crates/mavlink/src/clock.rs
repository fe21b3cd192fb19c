//! The companion computer's wall clock, the one place it is read for what is stamped in UTC:
//! reports' times, signatures' timestamps, fleet messages. The core takes the time as an
//! argument and never reads a clock.

use std::time::{SystemTime, UNIX_EPOCH};

/// The companion computer's UTC clock, microseconds since the Unix epoch.
pub fn utc_now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_micros()).unwrap_or(u64::MAX))
}
