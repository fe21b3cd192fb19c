//! vehicle-sim's flight track (`--track FILE`): what the simulated autopilot flew, as its CSV
//! `time_s,north_m,east_m,up_m,armed,unix_s`.

use sarpilot::geo::Vec2;

/// One line of a simulated autopilot's flight track.
pub struct TrackPoint {
    /// The simulator's clock.
    pub time_s: f64,
    /// The wall clock, on which the tracks of several simulators line up.
    pub unix_s: f64,
    pub north_m: f64,
    pub east_m: f64,
    pub up_m: f64,
    pub armed: bool,
}

impl TrackPoint {
    /// Where it was, east and north of home.
    pub fn at(&self) -> Vec2 {
        Vec2::new(self.east_m, self.north_m)
    }

    pub fn airborne(&self) -> bool {
        self.armed && self.up_m > 0.5
    }
}

pub fn read_track(path: &std::path::Path) -> Vec<TrackPoint> {
    let text = std::fs::read_to_string(path).expect("vehicle-sim wrote its flight track");
    text.lines()
        .skip(1)
        .filter_map(|line| {
            let v: Vec<f64> = line.split(',').filter_map(|f| f.parse().ok()).collect();
            (v.len() == 6).then(|| TrackPoint {
                time_s: v[0],
                north_m: v[1],
                east_m: v[2],
                up_m: v[3],
                armed: v[4] > 0.5,
                unix_s: v[5],
            })
        })
        .collect()
}
