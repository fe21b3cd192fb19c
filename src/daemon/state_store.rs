//! The mission record on disk: written atomically (temp file, fsync, rename, fsync of the
//! folder), read back with its version checked. A corrupt or foreign record is moved aside
//! and reported, never trusted.

use crate::mission::{MissionRecord, RECORD_VERSION};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

const FILE_NAME: &str = "mission.json";

#[derive(Debug)]
pub struct StateStore {
    dir: PathBuf,
}

/// What loading found.
#[derive(Debug)]
pub enum Loaded {
    Nothing,
    Record(Box<MissionRecord>),
    /// The file was unusable and now lives at `moved_to`.
    Rejected {
        reason: String,
        moved_to: PathBuf,
    },
}

impl StateStore {
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self { dir: dir.into() }
    }

    pub fn path(&self) -> PathBuf {
        self.dir.join(FILE_NAME)
    }

    pub fn save(&self, record: &MissionRecord) -> std::io::Result<()> {
        fs::create_dir_all(&self.dir)?;
        let path = self.path();
        let temp = self.dir.join(format!(".{FILE_NAME}.tmp"));
        let bytes = serde_json::to_vec_pretty(record).map_err(std::io::Error::other)?;
        {
            let mut file = fs::File::create(&temp)?;
            file.write_all(&bytes)?;
            file.sync_all()?;
        }
        fs::rename(&temp, &path)?;
        // The rename itself is durable only once the folder is synced.
        fs::File::open(&self.dir)?.sync_all()
    }

    pub fn load(&self) -> Loaded {
        let path = self.path();
        let bytes = match fs::read(&path) {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Loaded::Nothing,
            Err(e) => return self.reject(&path, format!("unreadable: {e}")),
        };
        let value: serde_json::Value = match serde_json::from_slice(&bytes) {
            Ok(v) => v,
            Err(e) => return self.reject(&path, format!("corrupt: {e}")),
        };
        let version = value.get("version").and_then(|v| v.as_u64());
        if version != Some(u64::from(RECORD_VERSION)) {
            return self.reject(
                &path,
                format!("record version {version:?}, this sarpilot reads {RECORD_VERSION}"),
            );
        }
        match serde_json::from_value::<MissionRecord>(value) {
            Ok(record) => Loaded::Record(Box::new(record)),
            Err(e) => self.reject(&path, format!("invalid: {e}")),
        }
    }

    /// Removes the record (a finished mission).
    pub fn clear(&self) -> std::io::Result<()> {
        match fs::remove_file(self.path()) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
            _ => Ok(()),
        }
    }

    /// Moves a record that loaded but cannot be used (it does not fit the configuration) out
    /// of the way, as a corrupt one is.
    pub fn set_aside(&self, reason: String) -> Loaded {
        self.reject(&self.path(), reason)
    }

    fn reject(&self, path: &Path, reason: String) -> Loaded {
        let stamp = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let moved_to = self.dir.join(format!("{FILE_NAME}.rejected-{stamp}"));
        match fs::rename(path, &moved_to) {
            Ok(()) => Loaded::Rejected { reason, moved_to },
            Err(e) => Loaded::Rejected {
                reason: format!("{reason}; could not move it aside: {e}"),
                moved_to: path.to_path_buf(),
            },
        }
    }
}

/// Writes the mission record on its own thread, so the mission loop never waits on an fsync
/// (a flood of accepted reports asks for one write each). Records that arrive while one is
/// being written are coalesced: the latest is written next, and none is older on disk than
/// the one before it.
pub struct RecordWriter {
    orders: std::sync::mpsc::Sender<Order>,
}

enum Order {
    Save(Box<MissionRecord>),
    /// Write what is pending, remove the record, then answer.
    Clear(std::sync::mpsc::Sender<std::io::Result<()>>),
    /// Write what is pending, then answer.
    Flush(std::sync::mpsc::Sender<()>),
}

impl RecordWriter {
    pub fn start(store: StateStore) -> Self {
        let (orders, inbox) = std::sync::mpsc::channel();
        let spawned = std::thread::Builder::new()
            .name("record-writer".into())
            .spawn(move || write_orders(&store, &inbox));
        if let Err(e) = spawned {
            log::error!("no record writer thread ({e}): the mission record will not be kept");
        }
        Self { orders }
    }

    /// Queues `record`; returns at once.
    pub fn save(&self, record: MissionRecord) {
        let _ = self.orders.send(Order::Save(Box::new(record)));
    }

    /// Waits until everything queued is on disk.
    pub fn flush(&self) {
        let (done, wait) = std::sync::mpsc::channel();
        if self.orders.send(Order::Flush(done)).is_ok() {
            let _ = wait.recv();
        }
    }

    /// Removes the record once what is queued before has been written.
    pub fn clear(&self) -> std::io::Result<()> {
        let (done, wait) = std::sync::mpsc::channel();
        self.orders
            .send(Order::Clear(done))
            .map_err(|_| std::io::Error::other("record writer stopped"))?;
        wait.recv()
            .unwrap_or_else(|_| Err(std::io::Error::other("record writer stopped")))
    }
}

fn write_orders(store: &StateStore, inbox: &std::sync::mpsc::Receiver<Order>) {
    let write = |record: &MissionRecord| {
        if let Err(e) = store.save(record) {
            log::error!("could not write the mission record: {e}");
        }
    };
    while let Ok(first) = inbox.recv() {
        let mut pending: Option<Box<MissionRecord>> = None;
        for order in std::iter::once(first).chain(inbox.try_iter()) {
            match order {
                Order::Save(record) => pending = Some(record),
                Order::Clear(done) => {
                    // Written and then removed: nothing to write.
                    pending = None;
                    let _ = done.send(store.clear());
                }
                Order::Flush(done) => {
                    if let Some(record) = pending.take() {
                        write(&record);
                    }
                    let _ = done.send(());
                }
            }
        }
        if let Some(record) = pending {
            write(&record);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Phase;
    use crate::planner::StrategyKind;

    fn record() -> MissionRecord {
        MissionRecord {
            version: RECORD_VERSION,
            phase: Phase::Search,
            strategy: StrategyKind::WeightBased,
            sightings: vec![],
            searched: vec![crate::planner::Cell { col: 3, row: 4 }],
            target: None,
            flight_time_s: 12.5,
            return_reason: None,
            area_fingerprint: None,
            next_detection_id: 0,
            detections: vec![],
            survivors: vec![],
            false_alarms: vec![],
            written_at_s: Some(1_800_000_000.0),
            mission_time_s: Some(312.5),
            kept_reports: vec![],
        }
    }

    #[test]
    fn a_survivor_is_kept_and_a_record_from_before_detections_still_reads() {
        let dir = temp_dir("survivor");
        let store = StateStore::new(&dir);
        let survivor = crate::mission::SurvivorRecord {
            id: 3,
            position: crate::geo::Vec2::new(12.0, -4.0),
            time_s: 81.5,
            confirmed_by: "ground-link system 255 component 190".into(),
            radius_m: 12.0,
            drone: None,
        };
        let writer = RecordWriter::start(StateStore::new(&dir));
        writer.save(MissionRecord {
            next_detection_id: 4,
            survivors: vec![survivor.clone()],
            ..record()
        });
        writer.flush();
        match store.load() {
            Loaded::Record(r) => {
                assert_eq!(r.survivors, vec![survivor]);
                assert_eq!(r.next_detection_id, 4);
            }
            other => panic!("{other:?}"),
        }
        // Written by a daemon before detections were asked about: no such keys.
        let mut old = serde_json::to_value(record()).unwrap();
        for key in [
            "next_detection_id",
            "detections",
            "survivors",
            "false_alarms",
            "written_at_s",
            "mission_time_s",
            "kept_reports",
        ] {
            old.as_object_mut().unwrap().remove(key);
        }
        let old: MissionRecord = serde_json::from_value(old).unwrap();
        assert!(old.survivors.is_empty() && old.detections.is_empty());
        assert_eq!(old.written_at_s, None);
        assert_eq!(old.mission_time_s, None);
    }

    fn temp_dir(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("sarpilot-state-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn the_writer_keeps_the_latest_record_and_clears_in_order() {
        let dir = temp_dir("writer");
        let writer = RecordWriter::start(StateStore::new(&dir));
        for flight_time_s in 0..100 {
            writer.save(MissionRecord {
                flight_time_s: f64::from(flight_time_s),
                ..record()
            });
        }
        writer.flush();
        match StateStore::new(&dir).load() {
            Loaded::Record(r) => assert_eq!(r.flight_time_s, 99.0),
            other => panic!("{other:?}"),
        }
        // A save queued before the clear does not come back after it.
        writer.save(record());
        writer.clear().unwrap();
        writer.flush();
        assert!(matches!(StateStore::new(&dir).load(), Loaded::Nothing));
        fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn round_trips_and_leaves_no_temp_file() {
        let dir = temp_dir("roundtrip");
        let store = StateStore::new(&dir);
        assert!(matches!(store.load(), Loaded::Nothing));
        store.save(&record()).unwrap();
        match store.load() {
            Loaded::Record(r) => assert_eq!(*r, record()),
            other => panic!("{other:?}"),
        }
        let names: Vec<_> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn corrupt_and_foreign_records_are_moved_aside() {
        for (name, content) in [
            ("corrupt", "{\"version\": 1, \"phase\""),
            ("foreign", "{\"version\": 99}"),
        ] {
            let dir = temp_dir(name);
            fs::create_dir_all(&dir).unwrap();
            let store = StateStore::new(&dir);
            fs::write(store.path(), content).unwrap();
            match store.load() {
                Loaded::Rejected { moved_to, .. } => {
                    assert!(moved_to.exists());
                    assert!(!store.path().exists());
                }
                other => panic!("{name}: {other:?}"),
            }
            fs::remove_dir_all(&dir).ok();
        }
    }
}
