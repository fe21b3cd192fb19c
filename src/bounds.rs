//! A configured number's plausible range: past it a value is a typo or an attack on the
//! configuration, and would overflow a timer or fly off the map.

/// `Ok` if `value` is a finite number in `low..=high`, else the reason, as every
/// configuration check words it.
pub fn within(value: f64, low: f64, high: f64) -> Result<(), String> {
    if value.is_finite() && (low..=high).contains(&value) {
        Ok(())
    } else {
        Err(format!("must be between {low} and {high}"))
    }
}
