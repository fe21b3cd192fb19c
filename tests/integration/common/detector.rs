//! A detector on board: placed detections published to a daemon over iceoryx2, as a
//! detector process would publish them.

use super::daemon::Daemon;
use std::time::{Duration, Instant};

/// A detector's placed detections, once the daemon listens (its status arrives).
pub struct Detector {
    /// The iceoryx2 node the publisher lives on, kept for as long as it.
    _node: Box<dyn std::any::Any>,
    sender: sarpilot::ipc::Sender<sarpilot::report::Detection>,
}

impl Detector {
    pub fn open(daemon: &Daemon) -> Self {
        let node = sarpilot::ipc::node(&daemon.ipc_directory).expect("node");
        let status =
            sarpilot::ipc::status_subscriber(&node, &daemon.ipc_root).expect("status subscriber");
        let sender = sarpilot::ipc::Sender::<sarpilot::report::Detection>::open(
            &node,
            &daemon.ipc_root,
            "detections",
        )
        .expect("detections publisher");
        let deadline = Instant::now() + Duration::from_secs(20);
        while !matches!(status.receive(), Ok(Some(_))) {
            assert!(Instant::now() < deadline, "no status from the daemon");
            std::thread::sleep(Duration::from_millis(50));
        }
        Self {
            _node: Box::new(node),
            sender,
        }
    }

    /// A detection of `detector` at (east, north) metres from home.
    pub fn send(&self, detector: u32, east: f64, north: f64) {
        let at = super::near_home(east, north);
        let detection = sarpilot::report::Detection {
            time_usec: sarpilot::clock::utc_now_us(),
            detector_id: detector,
            sequence: 1,
            lat_e7: sarpilot::report::to_e7(at.lat_deg).expect("lat"),
            lon_e7: sarpilot::report::to_e7(at.lon_deg).expect("lon"),
            confidence: 0.9,
            reserved: 0,
        };
        assert_eq!(self.sender.send(detection).expect("sent"), 1);
    }
}
