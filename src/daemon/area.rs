//! Keeps the mission's search area: reads it from the autopilot's geofence or from a GeoJSON
//! file, puts it in the mission's frame once home is known, and reads it again when it may
//! have changed (the fence's plan id or count, the file's modification time, home moved, the
//! operator's "reload area"). The mission checks it and keeps the last good one.

use crate::area::GeoArea;
use crate::geo::MissionFrame;
use crate::mission::{AreaSource, AreaUpdate, Event};
use crate::vehicle::{FenceConfig, FenceWatcher, VehicleLink};
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, SystemTime};
use tokio::sync::{Notify, mpsc};

/// How often a file is looked at for a change.
const FILE_POLL: Duration = Duration::from_secs(2);
/// Home moved by more than this: the area is put in the new frame.
const HOME_MOVED_M: f64 = 0.5;

pub(crate) struct AreaKeeper {
    pub source: AreaSource,
    pub file: PathBuf,
    pub link: VehicleLink,
    pub events: mpsc::UnboundedSender<Event>,
    /// Poked by the operator's "reload area".
    pub reload: Arc<Notify>,
}

/// What the keeper last read, to tell a change.
#[derive(Default)]
struct Seen {
    area: Option<GeoArea>,
    frame: Option<MissionFrame>,
    modified: Option<SystemTime>,
}

impl AreaKeeper {
    pub async fn run(self) {
        let mut seen = Seen::default();
        // The fence is followed from link-up on, whether or not home is known yet.
        let mut fence = (self.source == AreaSource::Fence)
            .then(|| FenceWatcher::start(self.link.clone(), FenceConfig::default()));
        loop {
            let Some(frame) = self.frame().await else {
                return;
            };
            let read = match self.source {
                AreaSource::Rectangle => return,
                AreaSource::File => {
                    seen.modified = modified(&self.file);
                    // A file of up to 4 MiB, parsed off the runtime's two workers, which the
                    // setpoint stream shares.
                    let file = self.file.clone();
                    tokio::task::spawn_blocking(move || {
                        crate::area_file::read(&file).map_err(|e| e.to_string())
                    })
                    .await
                    .unwrap_or_else(|e| Err(format!("the area reader failed: {e}")))
                }
                AreaSource::Fence => {
                    let Some(watcher) = fence.as_mut() else {
                        return;
                    };
                    let latest = match watcher.latest() {
                        Some(latest) => latest,
                        None => match watcher.changed().await {
                            Some(latest) => latest,
                            None => return,
                        },
                    };
                    GeoArea::from_fence(&latest.items).map_err(|e| e.to_string())
                }
            };
            let unchanged = matches!((&read, &seen.area), (Ok(new), Some(old)) if new == old)
                && seen.frame.is_some_and(|f| same_frame(&f, &frame));
            if !unchanged {
                let event = read
                    .clone()
                    .and_then(|geo| self.update(&geo, &frame))
                    .unwrap_or_else(|reason| Event::AreaRefused {
                        source: self.source.name(),
                        reason,
                    });
                if self.events.send(event).is_err() {
                    return;
                }
                if let Ok(geo) = read {
                    seen.area = Some(geo);
                }
                seen.frame = Some(frame);
            }
            self.wait_for_change(&seen, &mut fence).await;
        }
    }

    fn update(&self, geo: &GeoArea, frame: &MissionFrame) -> Result<Event, String> {
        let area = geo.to_mission(frame).map_err(|e| e.to_string())?;
        Ok(Event::Area(AreaUpdate {
            area,
            fingerprint: geo.fingerprint(),
            source: self.source.name(),
        }))
    }

    /// The mission's frame, once the autopilot has given home.
    async fn frame(&self) -> Option<MissionFrame> {
        let mut state = self.link.state();
        loop {
            if let Some(frame) = state.borrow_and_update().mission_frame() {
                return Some(frame);
            }
            state.changed().await.ok()?;
        }
    }

    async fn wait_for_change(&self, seen: &Seen, fence: &mut Option<FenceWatcher>) {
        let mut state = self.link.state();
        let mut poll = tokio::time::interval(FILE_POLL);
        poll.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        poll.tick().await;
        loop {
            tokio::select! {
                () = self.reload.notified() => {
                    // The fence is read again; its watcher publishes it only if it changed,
                    // so the refusal or the area is told again from what is kept.
                    if let Some(watcher) = fence.as_ref() {
                        watcher.reload();
                    }
                    return;
                }
                changed = next_fence(fence) => {
                    if changed {
                        return;
                    }
                }
                _ = poll.tick(), if self.source == AreaSource::File => {
                    if modified(&self.file) != seen.modified {
                        return;
                    }
                }
                changed = state.changed() => {
                    if changed.is_err() {
                        return;
                    }
                    let frame = state.borrow_and_update().mission_frame();
                    if let (Some(new), Some(old)) = (frame, seen.frame)
                        && !same_frame(&new, &old)
                    {
                        return;
                    }
                }
            }
        }
    }
}

/// Waits for the fence to change; never returns without a fence watcher.
async fn next_fence(fence: &mut Option<FenceWatcher>) -> bool {
    match fence.as_mut() {
        Some(watcher) => watcher.changed().await.is_some(),
        None => std::future::pending().await,
    }
}

fn modified(path: &std::path::Path) -> Option<SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

fn same_frame(a: &MissionFrame, b: &MissionFrame) -> bool {
    let probe = crate::geo::Vec2::ZERO;
    a.to_global(probe) == b.to_global(probe)
        || b.to_mission(a.to_global(probe)).length() < HOME_MOVED_M
}
