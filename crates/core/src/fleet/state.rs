//! What one mission knows of the fleet: who is alive and where, who looked where and when,
//! who flies where next; and from that, whether this drone should fly a cell.

use super::allocation::{self, DroneId, PatrolSplit};
use super::{FleetMessage, FleetNews, FleetSettings, MemberStatus};
use crate::geo::Vec2;
use crate::phase::Phase;
use crate::planner::{Cell, Grid};
use crate::return_profile::ReturnProfile;
use std::collections::{BTreeMap, HashMap};

/// Whether this drone flies a cell its strategy offers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Fly,
    /// Another drone looked at it recently, or flies to it now.
    Skip,
    /// Another drone's share of the search: kept, in case that drone goes.
    Defer,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Member {
    status: Option<MemberStatus>,
    heard_at: f64,
    claim: Option<Cell>,
    /// Where it stood on the ground before its take-off: where its autopilot's return
    /// brings it down.
    home: Option<Vec2>,
}

/// A drone whose daemon dies is brought home by its autopilot's failsafe after a delay of
/// its own (PX4: COM_OF_LOSS_T, then COM_FAIL_ACT_T in Hold; ArduPilot: the companion-loss
/// script's SARC_TIMEOUT and brake): this much is allowed for it ...
const FAILSAFE_DELAY_S: f64 = 15.0;
/// ... and its return this many times what this drone's own autopilot would take from
/// there (another airframe, wind).
const RETURN_TIME_FACTOR: f64 = 1.5;
/// A drone silent while landing goes on down by itself: this much is allowed on top of its
/// descent (a daemon that exits once landed may not have said so).
const LANDING_DELAY_S: f64 = 5.0;
/// A member that has missed this many statuses in a row may be on its autopilot's return.
const MISSED_STATUSES: f64 = 3.0;
/// A column coming down is kept out of this many keep-outs wide (a step out of it goes to
/// 1.5).
const COLUMN_MARGIN: f64 = 1.25;

/// The search being split: its survivor cell, when the report was made, and each drone's
/// distance from the report when it came (the order stays put while the drones move).
#[derive(Debug, Clone, PartialEq)]
struct SearchSplit {
    /// The grid the search is split on (its searchable cells share out the wedges).
    grid: Grid,
    survivor: Cell,
    report: Vec2,
    since_s: f64,
    distance: BTreeMap<DroneId, f64>,
    /// Distances are compared in whole cells: drones as near as each other within a cell
    /// (all at the launch point, say) go by id, whatever age of status each drone saw.
    bucket_m: f64,
}

/// A member flying another area is said so again at most this often (a log line).
const AREA_NOTICE_EVERY_S: f64 = 60.0;

/// What the host should log about a member's area, at most once a minute per member.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AreaNotice {
    /// The member flies another area: left out of the split, its looks and claims ignored.
    Differs {
        from: DroneId,
        theirs: u64,
        ours: u64,
    },
    /// The member that flew another area flies this drone's again.
    Agrees { from: DroneId },
}

/// The latest report is repeated with every this many statuses (10 s at 1 Hz).
const REANNOUNCE_EVERY: u64 = 10;
/// Deferred cells kept at most: a grid's worth would do, this bounds a huge one.
const MAX_DEFERRED: usize = 65_536;

#[derive(Debug, Clone)]
pub struct FleetState {
    settings: FleetSettings,
    members: BTreeMap<DroneId, Member>,
    /// The latest look at each cell by another drone, and when.
    looks: HashMap<Cell, f64>,
    split: Option<SearchSplit>,
    /// The patrol's blocks, made once per grid and fleet size.
    patrol_split: Option<(Grid, PatrolSplit)>,
    /// Cells of this search another drone owned when offered, in the order offered.
    deferred: Vec<Cell>,
    status_sent_at: f64,
    statuses_sent: u64,
    /// The fingerprint of the area this drone flies, from its latest status.
    own_area: Option<u64>,
    /// Members known to fly another area, and when that was last said.
    area_noted: BTreeMap<DroneId, f64>,
    /// Messages bearing this drone's own id from elsewhere: a misconfigured fleet.
    pub id_clashes: u64,
    /// How this drone's autopilot flies its return: what a silent member's return is
    /// reckoned by.
    return_profile: ReturnProfile,
}

impl FleetState {
    pub fn new(settings: FleetSettings) -> Self {
        Self {
            settings,
            members: BTreeMap::new(),
            looks: HashMap::new(),
            split: None,
            patrol_split: None,
            deferred: Vec::new(),
            status_sent_at: f64::NEG_INFINITY,
            statuses_sent: 0,
            own_area: None,
            area_noted: BTreeMap::new(),
            id_clashes: 0,
            return_profile: ReturnProfile::UNKNOWN_AUTOPILOT,
        }
    }

    /// How this drone's autopilot flies its return (read from its parameters): a member
    /// that falls silent in the air is reckoned on its autopilot's return for as long as
    /// this one's would take from there, with a margin.
    pub fn set_return_profile(&mut self, profile: ReturnProfile) {
        if profile.is_valid() {
            self.return_profile = profile;
        }
    }

    pub fn settings(&self) -> &FleetSettings {
        &self.settings
    }

    pub fn id(&self) -> DroneId {
        self.settings.drone_id
    }

    /// Takes in another member's news. Returns false for a message bearing our own id.
    pub fn hear(&mut self, grid: &Grid, message: &FleetMessage, now: f64) -> bool {
        if message.from == self.id() {
            self.id_clashes += 1;
            return false;
        }
        let member = self.members.entry(message.from).or_insert(Member {
            status: None,
            heard_at: f64::NEG_INFINITY,
            claim: None,
            home: None,
        });
        member.heard_at = member.heard_at.max(now);
        let other_area = differs(self.own_area, member);
        match message.news {
            FleetNews::Status(status) => {
                let on_ground = matches!(
                    status.phase,
                    Phase::WaitingForVehicle | Phase::Preflight | Phase::TakingOff
                ) && status.altitude_m.is_some_and(|a| a <= 1.0);
                if on_ground && let Some(at) = status.position.filter(|p| p.is_finite()) {
                    member.home = Some(at);
                }
                member.status = Some(status);
            }
            // A member searching another area says nothing of this one's cells.
            FleetNews::Claim { .. } | FleetNews::Looked { .. } if other_area => {}
            FleetNews::Claim { centre } if centre.is_finite() => {
                member.claim = Some(grid.nearest_cell(centre))
            }
            FleetNews::Looked { centre } if centre.is_finite() && message.sent_s.is_finite() => {
                // Reordered messages: the latest look wins.
                let at = self
                    .looks
                    .entry(grid.nearest_cell(centre))
                    .or_insert(message.sent_s);
                *at = at.max(message.sent_s);
            }
            _ => {}
        }
        true
    }

    /// The other members heard within the silence timeout, searching or about to, and
    /// flying this drone's area: a drone counts from its preflight (waiting for its take-off
    /// slot) and its climb, so the split does not send everyone airborne to the same cells
    /// meanwhile. One whose area is not known yet counts (its first status is on its way).
    fn others_alive(&self, now: f64) -> impl Iterator<Item = (DroneId, &Member)> {
        let timeout = self.settings.silence_timeout_s;
        let own_area = self.own_area;
        self.members.iter().filter_map(move |(&id, m)| {
            let searching = m.status.is_none_or(|s| {
                s.phase.is_searching() || matches!(s.phase, Phase::Preflight | Phase::TakingOff)
            });
            (now - m.heard_at <= timeout && searching && !differs(own_area, m)).then_some((id, m))
        })
    }

    /// The area this drone flies, from its own status: members flying another one are
    /// left out of the split from now on.
    pub fn set_own_area(&mut self, area: Option<u64>) {
        self.own_area = area;
    }

    /// Whether `id` is known to fly another area than this drone.
    pub fn area_differs(&self, id: DroneId) -> bool {
        self.members
            .get(&id)
            .is_some_and(|m| differs(self.own_area, m))
    }

    /// What to log about `from`'s area after hearing it: that it differs, the first time
    /// and once a minute while it does, and that it agrees again once.
    pub fn area_notice(&mut self, from: DroneId, now: f64) -> Option<AreaNotice> {
        let theirs = self.members.get(&from).and_then(|m| m.status?.area);
        match (self.area_differs(from), self.own_area, theirs) {
            (true, Some(ours), Some(theirs)) => {
                let due = self
                    .area_noted
                    .get(&from)
                    .is_none_or(|&at| now - at >= AREA_NOTICE_EVERY_S);
                if !due {
                    return None;
                }
                self.area_noted.insert(from, now);
                Some(AreaNotice::Differs { from, theirs, ours })
            }
            (false, ..) => self
                .area_noted
                .remove(&from)
                .map(|_| AreaNotice::Agrees { from }),
            _ => None,
        }
    }

    /// The drones alive, this one included, by id.
    pub fn alive(&self, now: f64) -> Vec<DroneId> {
        let mut ids: Vec<DroneId> = self.others_alive(now).map(|(id, _)| id).collect();
        ids.push(self.id());
        ids.sort_unstable();
        ids
    }

    /// The other members and what they last said, for a status table.
    pub fn members(&self) -> impl Iterator<Item = (DroneId, Option<&MemberStatus>, f64)> {
        self.members
            .iter()
            .map(|(&id, m)| (id, m.status.as_ref(), m.heard_at))
    }

    /// A new report: the search around `report` is split from now on, in the order of the
    /// drones' distances from it at this moment.
    pub fn begin_search(&mut self, grid: &Grid, report: Vec2, since_s: f64, me: Vec2, now: f64) {
        let mut distance: BTreeMap<DroneId, f64> = self
            .others_alive(now)
            .filter_map(|(id, m)| {
                let at = m.status.and_then(|s| s.position)?;
                Some((id, at.distance(report)))
            })
            .collect();
        distance.insert(self.id(), me.distance(report));
        self.split = Some(SearchSplit {
            grid: grid.clone(),
            survivor: grid.nearest_cell(report),
            report,
            since_s,
            distance,
            bucket_m: grid.cell_m(),
        });
        self.deferred.clear();
    }

    /// The order the drones alive take the search's wedges in. A drone whose position was
    /// not known when the report came is placed by its launch point when that is known, and
    /// otherwise by where it is when it is first counted (one that joins during the search).
    ///
    /// Not by where it is then, when its launch point is known: every drone must compute the
    /// same order, and a report at power-on comes before any status carries a position.
    /// Each drone first counts the others when it begins to fly the search, at its own
    /// moment in the staggered take-off, by when those above it have flown towards the
    /// report: each then put itself behind the others, all of them flew the same wedge and
    /// nobody the rest (`sarpilot sim --drones 3 --run 10`: never found in 1800 s, against
    /// 63 s alone). Where each launched from is the same for every drone, and is where each
    /// stood when the report came.
    fn search_order(&mut self, now: f64) -> Vec<DroneId> {
        let alive = self.alive(now);
        let positions: Vec<(DroneId, Option<Vec2>)> = alive
            .iter()
            .map(|&id| {
                let member = self.members.get(&id);
                let at = member
                    .and_then(|m| m.home)
                    .or_else(|| member.and_then(|m| m.status).and_then(|s| s.position));
                (id, at)
            })
            .collect();
        let Some(split) = &mut self.split else {
            return alive;
        };
        let order: Vec<(DroneId, Vec2)> = positions
            .into_iter()
            .map(|(id, at)| {
                let d = *split
                    .distance
                    .entry(id)
                    .or_insert_with(|| at.map_or(f64::MAX, |p| p.distance(split.report)));
                // search_order sorts by distance from the report: the distance in whole
                // cells stands for it.
                (id, Vec2::new((d / split.bucket_m).floor(), 0.0))
            })
            .collect();
        allocation::search_order(&order, Vec2::ZERO)
    }

    /// Another drone looked at `cell` since the report and within the staleness window.
    pub fn looked_recently(&self, cell: Cell, now: f64) -> bool {
        let since = self.split.as_ref().map_or(f64::NEG_INFINITY, |s| s.since_s);
        self.looks
            .get(&cell)
            .is_some_and(|&at| at >= since && now - at <= self.settings.look_staleness_s)
    }

    fn claimed_by_other(&self, cell: Cell, now: f64) -> bool {
        self.others_alive(now).any(|(_, m)| m.claim == Some(cell))
    }

    /// Whether to fly `cell`: `searching` (after a report) or patrolling; `split` for a
    /// strategy whose route the fleet splits (the paper's), not for a greedy one (which
    /// hears the others' looks and claims instead).
    pub fn verdict(
        &mut self,
        grid: &Grid,
        cell: Cell,
        searching: bool,
        split: bool,
        now: f64,
    ) -> Verdict {
        if self.looked_recently(cell, now) || self.claimed_by_other(cell, now) {
            return Verdict::Skip;
        }
        if !split {
            return Verdict::Fly;
        }
        let owner = match (searching, self.split.as_ref().map(|s| s.survivor)) {
            (true, Some(survivor)) => {
                let order = self.search_order(now);
                allocation::search_owner_on(grid, survivor, cell, &order)
            }
            _ => {
                let alive = self.alive(now);
                let split = self.patrol_split(grid, alive.len());
                allocation::patrol_owner_in(grid, split, cell, &alive)
            }
        };
        if owner.is_none_or(|o| o == self.id()) {
            return Verdict::Fly;
        }
        if searching && self.deferred.len() < MAX_DEFERRED {
            self.deferred.push(cell);
        }
        if searching {
            Verdict::Defer
        } else {
            Verdict::Skip
        }
    }

    /// The patrol split of `grid` between `drones`, made anew when either changed.
    fn patrol_split(&mut self, grid: &Grid, drones: usize) -> &PatrolSplit {
        let stale = self
            .patrol_split
            .as_ref()
            .is_none_or(|(g, split)| split.drones() != drones.max(1) || !g.same_layout(grid));
        if stale {
            self.patrol_split = None;
        }
        let (_, split) = self
            .patrol_split
            .get_or_insert_with(|| (grid.clone(), PatrolSplit::new(grid, drones)));
        split
    }

    /// A deferred cell that is now this drone's (its owner went silent or home) and that
    /// nobody has looked at since, earliest first.
    pub fn take_over(&mut self, now: f64) -> Option<Cell> {
        let (grid, survivor) = self.split.as_ref().map(|s| (s.grid.clone(), s.survivor))?;
        let order = self.search_order(now);
        let mut taken = None;
        let mut keep = Vec::with_capacity(self.deferred.len());
        for &cell in &self.deferred {
            if taken.is_none()
                && !self.looked_recently(cell, now)
                && allocation::search_owner_on(&grid, survivor, cell, &order) == Some(self.id())
            {
                taken = Some(cell);
            } else if !self.looked_recently(cell, now) {
                keep.push(cell);
            }
        }
        self.deferred = keep;
        taken
    }

    /// The status is due (every `status_interval_s`).
    pub fn status_due_at(&self) -> f64 {
        self.status_sent_at + self.settings.status_interval_s
    }

    /// Statuses go out from `now` on, the first at once, unless they have begun already.
    pub fn statuses_from(&mut self, now: f64) {
        if self.status_sent_at == f64::NEG_INFINITY && now.is_finite() {
            self.status_sent_at = now - self.settings.status_interval_s;
        }
    }

    /// The status went out now. Returns true every `REANNOUNCE_EVERY` statuses: time to
    /// repeat the latest report.
    pub fn status_sent(&mut self, now: f64) -> bool {
        self.status_sent_at = now;
        self.statuses_sent += 1;
        self.statuses_sent.is_multiple_of(REANNOUNCE_EVERY)
    }

    /// Another alive member with a lower id flies to `cell` too: this drone gives way.
    pub fn yields(&self, cell: Cell, now: f64) -> bool {
        self.others_alive(now)
            .any(|(id, m)| id < self.id() && m.claim == Some(cell))
    }
}

/// What keeps this drone out of another's keep-out on its way to its target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Separation {
    Clear,
    /// The leg from here would enter `from`'s keep-out: wait here (the target stands).
    Hold {
        from: DroneId,
    },
    /// `from`, of a lower id and in this layer, flies a leg through this drone's keep-out:
    /// step aside to `to`, off its leg, until it has passed.
    Sidestep {
        from: DroneId,
        to: Vec2,
    },
}

/// Whether this drone may start its descent at home.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LandingTurn {
    Land,
    /// `after` lands first: it is coming down near this home, or waits lower above it.
    Wait {
        after: DroneId,
    },
    /// `of` went silent in its take-off over this home, below this drone: its autopilot may
    /// hover there (at `at`) until its battery lands it. Land elsewhere, beside it.
    Beside {
        of: DroneId,
        at: Vec2,
    },
}

/// The point of segment `a`-`b` nearest `p`.
fn nearest_on_segment(a: Vec2, b: Vec2, p: Vec2) -> Vec2 {
    let ab = b - a;
    let length2 = ab.dot(ab);
    if length2.is_nan() || length2 <= 1e-9 {
        return a;
    }
    let t = ((p - a).dot(ab) / length2).clamp(0.0, 1.0);
    a + ab * t
}

/// Whether a leg from `from` to `to` brings it within `radius` of `p`, closer than it is
/// now: a leg that leads away from a drone already near is no threat.
fn leg_enters(from: Vec2, to: Vec2, p: Vec2, radius: f64) -> bool {
    let closest = nearest_on_segment(from, to, p).distance(p);
    closest < radius && closest < from.distance(p) - 1.0
}

impl FleetState {
    /// The members that may be in this drone's way: heard within the silence timeout, in
    /// the air, with a position and an altitude; whatever area they fly. And one that has
    /// missed its statuses in the air, as on its autopilot's return for as long as that could
    /// take ([`FleetState::presumed_return`]): from the third status missed, not the silence
    /// timeout, since a drone whose daemon died over home comes down soon after.
    fn airborne_others(&self, now: f64) -> impl Iterator<Item = (DroneId, MemberStatus)> + '_ {
        let timeout = self.settings.silence_timeout_s;
        let missed = MISSED_STATUSES * self.settings.status_interval_s;
        self.members.iter().flat_map(move |(&id, m)| {
            let airborne = m.status.filter(|s| {
                let flying = !matches!(
                    s.phase,
                    Phase::WaitingForVehicle | Phase::Preflight | Phase::Landed
                );
                let up = s.altitude_m.is_some_and(|a| a > 1.0);
                let placed = s.position.is_some_and(|p| p.is_finite());
                flying && up && placed
            });
            let silent_for = now - m.heard_at;
            let live = airborne.filter(|_| silent_for <= timeout);
            let presumed = airborne
                .filter(|_| silent_for > missed)
                .and_then(|s| self.presumed_return(m, s, now));
            [live, presumed].into_iter().flatten().map(move |s| (id, s))
        })
    }

    /// A member silent in the air: its daemon may have died, and nothing then tells where
    /// its autopilot's failsafe flies it. It flies home at its height (the return altitude
    /// is set to each drone's layer, and a drone higher up returns at its height) and comes
    /// down over its home through every layer below: so it is taken for a drone on the
    /// autopilot's return, over its home (where it stood before take-off; unknown, this
    /// drone's: the fleet's launch point), from when it fell silent until its return would
    /// have ended, reckoned by this drone's own return with a margin. One that was landing
    /// lands where it was.
    fn presumed_return(&self, m: &Member, s: MemberStatus, now: f64) -> Option<MemberStatus> {
        let (at, altitude_m) = (s.position?, s.altitude_m?);
        if s.phase == Phase::TakingOff {
            // Its autopilot's take-off goes on without the daemon and ends in a hold: PX4's
            // AUTO.TAKEOFF, then AUTO.LOITER, which has no companion-loss failsafe (the
            // daemon had not taken control yet), so only its battery brings it down. It is
            // taken to hover where it climbed for the rest of the flight.
            return Some(MemberStatus {
                target: Some(at),
                ..s
            });
        }
        let p = &self.return_profile;
        let (home, reckoned) = if s.phase == Phase::Landing {
            // The autopilot's landing goes on without the daemon: just the descent.
            let descent = (altitude_m - p.slow_below_m).max(0.0) / p.descent_mps
                + altitude_m.clamp(0.0, p.slow_below_m) / p.land_mps;
            (at, LANDING_DELAY_S + RETURN_TIME_FACTOR * descent)
        } else {
            let home = m.home.unwrap_or(Vec2::ZERO);
            let back = p.time_home_s(at.distance(home), altitude_m);
            (home, FAILSAFE_DELAY_S + RETURN_TIME_FACTOR * back)
        };
        let lasts = match self.settings.silent_return_s {
            cap if cap > 0.0 => reckoned.min(cap),
            _ => reckoned,
        };
        (now - m.heard_at <= lasts).then_some(MemberStatus {
            phase: Phase::Returning,
            position: Some(home),
            target: Some(home),
            ..s
        })
    }

    /// Whether `s` is in this drone's layer at `altitude_m`: less than a layer apart, or
    /// coming down (landing, or the autopilot's return, which ends in a descent) from above
    /// through it.
    fn in_my_layer(&self, s: &MemberStatus, altitude_m: f64) -> bool {
        let Some(theirs) = s.altitude_m else {
            return false;
        };
        let apart = self.settings.same_layer_m();
        let descending = matches!(s.phase, Phase::Landing | Phase::Returning);
        (theirs - altitude_m).abs() < apart || (descending && theirs > altitude_m - apart)
    }

    /// What this drone at `me`, `altitude_m` up, does about the others on its leg to
    /// `target`, by a rule every drone computes alike from the same statuses: a drone whose
    /// leg passes through another's keep-out holds short of it; a drone in the leg of one
    /// with a lower id steps aside, so that one of two drones in each other's way always
    /// moves on.
    pub fn separation(&self, me: Vec2, altitude_m: f64, target: Vec2, now: f64) -> Separation {
        let radius = self.settings.keep_out_m;
        if !(me.is_finite() && target.is_finite() && altitude_m.is_finite()) {
            return Separation::Clear;
        }
        let mut hold = None;
        for (id, s) in self.airborne_others(now) {
            // One gone silent in its climb hovers somewhere above its last altitude.
            let hovering = self.silent_in_take_off(id, &s, now)
                && s.altitude_m
                    .is_some_and(|a| a < altitude_m + self.settings.same_layer_m());
            if !(hovering || self.in_my_layer(&s, altitude_m)) {
                continue;
            }
            let Some(at) = s.position else { continue };
            let descending = hovering || matches!(s.phase, Phase::Landing | Phase::Returning);
            // A column coming down is kept out of with a margin: a silent member's is where
            // its autopilot brings it down, known to within its position hold, and a drone
            // holding at the keep-out's edge drifts a little into it (at the bare keep-out
            // one held 14.9 m from a dead drone's descent).
            let column = if descending {
                COLUMN_MARGIN * radius
            } else {
                radius
            };
            // Inside the keep-out of one coming down (an arrival that could not stop in
            // time, a silent member's return): out of it, straight away from it.
            if descending && at.distance(me) < column {
                let away = me - at;
                let side = if away.length() > 1e-6 {
                    away * (1.0 / away.length())
                } else {
                    Vec2::new(1.0, 0.0)
                };
                return Separation::Sidestep {
                    from: id,
                    to: at + side * (1.5 * radius),
                };
            }
            if id < self.id()
                && let Some(theirs) = s.target.filter(|t| t.is_finite())
                && leg_enters(at, theirs, me, radius)
            {
                // Off its leg, on this drone's side, half the keep-out again beyond it.
                let on_leg = nearest_on_segment(at, theirs, me);
                let away = me - on_leg;
                let side = if away.length() > 1e-6 {
                    away * (1.0 / away.length())
                } else {
                    let leg = theirs - at;
                    Vec2::new(-leg.y, leg.x) * (1.0 / leg.length().max(1e-6))
                };
                return Separation::Sidestep {
                    from: id,
                    to: on_leg + side * (1.5 * radius),
                };
            }
            if hold.is_none() && leg_enters(me, target, at, column) {
                hold = Some(id);
            }
        }
        match hold {
            Some(from) => Separation::Hold { from },
            None => Separation::Clear,
        }
    }

    /// Whether this drone, above its home (`me`, `altitude_m` up), may come down now: not
    /// while another drone within the keep-out of it is coming down (landing, or on the
    /// autopilot's return) or taking off within two keep-outs, nor while a lower one (the same altitude: a lower id) is in the
    /// way of the descent or about to be: flying home here, within two keep-outs (its
    /// status is a moment old, and it needs room to stop), or on a leg past here. So the
    /// lowest layer lands first, and a drone on its way counts before it arrives: counted
    /// only once it had arrived, a lower drone a second out was not, and flew in under the
    /// descent.
    pub fn landing_turn(&self, me: Vec2, altitude_m: f64, now: f64) -> LandingTurn {
        let radius = self.settings.keep_out_m;
        if let Some((of, at)) = self.hovering_near(me, altitude_m, now) {
            return LandingTurn::Beside { of, at };
        }
        // One taking off near here, still on the ground or climbing, comes up through the
        // descent (an early find ends the search while the lowest layers take off).
        // So does one on the autopilot's return still on the ground (a take-off cut short):
        // the return climbs to its return altitude first.
        let timeout = self.settings.silence_timeout_s;
        for (&id, m) in &self.members {
            let taking_off = m.status.is_some_and(|s| {
                let leaving = s.phase == Phase::TakingOff
                    || (s.phase == Phase::Returning && s.altitude_m.is_none_or(|a| a <= 1.0));
                leaving
                    && s.position.is_some_and(|p| p.distance(me) <= 2.0 * radius)
                    && !self.silent_in_take_off(id, &s, now)
            });
            if taking_off && now - m.heard_at <= timeout {
                return LandingTurn::Wait { after: id };
            }
        }
        for (id, s) in self.airborne_others(now) {
            let (Some(at), Some(theirs)) = (s.position, s.altitude_m) else {
                continue;
            };
            // One hovering where its climb ended does not come this way (see above).
            if self.silent_in_take_off(id, &s, now) {
                continue;
            }
            let descending = matches!(s.phase, Phase::Landing | Phase::Returning);
            if descending && at.distance(me) <= radius {
                return LandingTurn::Wait { after: id };
            }
            let lower =
                theirs < altitude_m - 1.0 || ((theirs - altitude_m).abs() <= 1.0 && id < self.id());
            if !lower {
                continue;
            }
            let target = s.target.filter(|t| t.is_finite());
            let homing = s.phase == Phase::ReturningBySetpoints
                && target.is_some_and(|t| t.distance(me) <= radius);
            let near = at.distance(me) <= 2.0 * radius;
            let passing =
                target.is_some_and(|t| nearest_on_segment(at, t, me).distance(me) <= radius);
            if homing || near || passing {
                return LandingTurn::Wait { after: id };
            }
        }
        LandingTurn::Land
    }

    /// Whether this drone, on the ground at `me` and due to take off (its slot in the
    /// stagger has come), climbs now to its layer at `altitude_m`: not while another drone
    /// near here (two keep-outs: its status is a moment old) comes down or is about to (a
    /// launch pad takes one at a time, and a landing goes first: the landing rule waits for
    /// a take-off only once it has begun), nor while one on its way home by setpoints will
    /// arrive here, nor while one is in the air here below this drone's layer (the climb
    /// would pass through it). The wait ends when it has landed or moved on. Another
    /// drone climbing from here is waited for if it is of a lower layer, or of a higher one
    /// still less than a layer spacing up ([`FleetState::climb_in_the_way`]).
    pub fn take_off_turn(&self, me: Vec2, altitude_m: f64, now: f64) -> LandingTurn {
        let near = 2.0 * self.settings.keep_out_m;
        // Landing here and not yet disarmed, however low: the last metre is flown too.
        let timeout = self.settings.silence_timeout_s;
        for (&id, m) in &self.members {
            let landing_here = m.status.is_some_and(|s| {
                s.phase == Phase::Landing && s.position.is_some_and(|p| p.distance(me) <= near)
            });
            if landing_here && now - m.heard_at <= timeout {
                return LandingTurn::Wait { after: id };
            }
            if now - m.heard_at <= timeout
                && m.status.is_some_and(|s| self.climb_in_the_way(id, &s, me))
            {
                return LandingTurn::Wait { after: id };
            }
        }
        for (id, s) in self.airborne_others(now) {
            let (Some(at), Some(theirs)) = (s.position, s.altitude_m) else {
                continue;
            };
            // Climbs are the rule above's; one gone silent in its climb hovers where it
            // climbed, and a climb from under it waits.
            if s.phase == Phase::TakingOff && !self.silent_in_take_off(id, &s, now) {
                continue;
            }
            let here = at.distance(me) <= near;
            let descending = matches!(s.phase, Phase::Landing | Phase::Returning);
            // On the autopilot's return it comes down over where it took off from.
            let bound_here = s
                .target
                .filter(|t| t.is_finite())
                .or_else(|| self.members.get(&id).and_then(|m| m.home))
                .is_some_and(|t| t.distance(me) <= near);
            let homing =
                matches!(s.phase, Phase::ReturningBySetpoints | Phase::Returning) && bound_here;
            let in_the_climb = here && theirs < altitude_m + self.settings.same_layer_m();
            if (here && descending) || homing || in_the_climb {
                return LandingTurn::Wait { after: id };
            }
        }
        LandingTurn::Land
    }

    /// A member gone silent in its take-off near `me` (its column's keep-out, with the
    /// margin) whose climb this drone at `altitude_m` is in or above: it climbs on from its
    /// last altitude to a layer the others cannot tell, and hovers there, so it is kept out
    /// of from that altitude up. Its id and where it is.
    pub fn hovering_near(&self, me: Vec2, altitude_m: f64, now: f64) -> Option<(DroneId, Vec2)> {
        let near = COLUMN_MARGIN * self.settings.keep_out_m;
        self.airborne_others(now).find_map(|(id, s)| {
            let (at, theirs) = (s.position?, s.altitude_m?);
            (self.silent_in_take_off(id, &s, now)
                && at.distance(me) <= near
                && theirs < altitude_m + self.settings.same_layer_m())
            .then_some((id, at))
        })
    }

    /// Whether member `id`, last heard (`s`) taking off, has missed its statuses since: its
    /// daemon may have died before taking control, and its autopilot hovers where it climbed.
    fn silent_in_take_off(&self, id: DroneId, s: &MemberStatus, now: f64) -> bool {
        let missed = MISSED_STATUSES * self.settings.status_interval_s;
        s.phase == Phase::TakingOff
            && self
                .members
                .get(&id)
                .is_some_and(|m| now - m.heard_at > missed)
    }

    /// Whether `s`, member `id`'s status, is a take-off from near `me` that a take-off from
    /// `me` must wait for. Layers go by id (the rank among the members, or the id less one),
    /// so both drones know which climbs higher:
    /// - one of a lower layer stops at its layer, in this drone's climb: wait until it has
    ///   climbed and moved away (then the rule for drones over the pad takes it);
    /// - one of a higher layer climbs on to its layer, at least a layer above this drone's,
    ///   by its autopilot's own take-off even if its daemon dies, and hands over only there
    ///   (`climb_done_m`): climbing as fast, this drone stays as far below it as it was when
    ///   it left, so it leaves once that one is a layer spacing up (by its last status: it is
    ///   higher by now). The stagger has it higher than that already; two drones released
    ///   from one hold at once would otherwise climb together.
    fn climb_in_the_way(&self, id: DroneId, s: &MemberStatus, me: Vec2) -> bool {
        let near = 2.0 * self.settings.keep_out_m;
        let here = s.position.is_some_and(|p| p.distance(me) <= near);
        let low = s
            .altitude_m
            .is_none_or(|a| a < self.settings.layer_spacing_m);
        s.phase == Phase::TakingOff && here && (id < self.id() || low)
    }

    /// How long a take-off held at `me` waits once the hold ends: the stagger again, behind
    /// each drone of a higher layer (a higher id) waiting on the ground near here, whose own
    /// hold ended at the same moment. Without it the drones held together all left together.
    pub fn restagger_s(&self, me: Vec2, now: f64) -> f64 {
        let near = 2.0 * self.settings.keep_out_m;
        let timeout = self.settings.silence_timeout_s;
        let above = self
            .members
            .iter()
            .filter(|&(&id, m)| {
                id > self.id()
                    && now - m.heard_at <= timeout
                    && m.status.is_some_and(|s| {
                        matches!(s.phase, Phase::Preflight | Phase::WaitingForVehicle)
                            && s.position.is_some_and(|p| p.distance(me) <= near)
                    })
            })
            .count();
        // A count of members: far below f64's exact integers.
        above as f64 * self.settings.take_off_stagger_s
    }
}

/// Both areas are known and they are not the same.
fn differs(own_area: Option<u64>, member: &Member) -> bool {
    match (own_area, member.status.and_then(|s| s.area)) {
        (Some(ours), Some(theirs)) => ours != theirs,
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::phase::Phase;

    fn grid() -> Grid {
        match Grid::new(Vec2::ZERO, 200.0, 200.0, 10.0) {
            Ok(grid) => grid,
            Err(e) => panic!("{e}"),
        }
    }

    fn status(at: Vec2, phase: Phase) -> FleetNews {
        FleetNews::Status(MemberStatus {
            phase,
            position: Some(at),
            battery_percent: Some(90.0),
            altitude_m: Some(20.0),
            target: None,
            cells_searched: 0,
            area: None,
        })
    }

    fn message(from: DroneId, sent_s: f64, news: FleetNews) -> FleetMessage {
        FleetMessage { from, sent_s, news }
    }

    fn fleet_of_three(g: &Grid) -> FleetState {
        let mut fleet = FleetState::new(FleetSettings::new(1));
        fleet.hear(
            g,
            &message(2, 0.0, status(Vec2::new(190.0, 10.0), Phase::Patrol)),
            0.0,
        );
        fleet.hear(
            g,
            &message(3, 0.0, status(Vec2::new(10.0, 190.0), Phase::Patrol)),
            0.0,
        );
        fleet
    }

    #[test]
    fn a_silent_member_and_one_gone_home_are_not_alive() {
        let g = grid();
        let mut fleet = fleet_of_three(&g);
        assert_eq!(fleet.alive(1.0), vec![1, 2, 3]);
        fleet.hear(
            &g,
            &message(2, 3.0, status(Vec2::ZERO, Phase::Returning)),
            3.0,
        );
        assert_eq!(fleet.alive(3.0), vec![1, 3]);
        // Drone 3 was last heard at 0 s: gone after the 5 s timeout.
        assert_eq!(fleet.alive(5.5), vec![1]);
    }

    #[test]
    fn our_own_id_from_elsewhere_is_counted_not_taken() {
        let g = grid();
        let mut fleet = fleet_of_three(&g);
        assert!(!fleet.hear(&g, &message(1, 0.0, status(Vec2::ZERO, Phase::Patrol)), 0.0));
        assert_eq!(fleet.id_clashes, 1);
        assert_eq!(fleet.alive(0.0), vec![1, 2, 3]);
    }

    #[test]
    fn a_recent_look_is_skipped_and_a_stale_one_is_not() {
        let g = grid();
        let mut fleet = fleet_of_three(&g);
        fleet.begin_search(&g, Vec2::new(100.0, 100.0), 10.0, Vec2::ZERO, 10.0);
        let centre = Vec2::new(105.0, 105.0);
        let cell = g.nearest_cell(centre);
        // A look from before the report says nothing of where the survivor is now.
        fleet.hear(&g, &message(2, 5.0, FleetNews::Looked { centre }), 10.0);
        assert!(!fleet.looked_recently(cell, 11.0));
        fleet.hear(&g, &message(2, 20.0, FleetNews::Looked { centre }), 20.0);
        // A duplicate, reordered older copy changes nothing.
        fleet.hear(&g, &message(2, 12.0, FleetNews::Looked { centre }), 21.0);
        assert!(fleet.looked_recently(cell, 21.0));
        assert_eq!(fleet.verdict(&g, cell, true, false, 21.0), Verdict::Skip);
        assert!(!fleet.looked_recently(cell, 20.0 + 121.0));
    }

    #[test]
    fn a_claimed_cell_is_skipped_while_its_claimant_lives() {
        let g = grid();
        let mut fleet = fleet_of_three(&g);
        let centre = Vec2::new(55.0, 55.0);
        let cell = g.nearest_cell(centre);
        fleet.hear(&g, &message(3, 1.0, FleetNews::Claim { centre }), 1.0);
        assert_eq!(fleet.verdict(&g, cell, false, false, 1.0), Verdict::Skip);
        assert!(!fleet.yields(cell, 1.0), "3 has the higher id");
        // Drone 3 goes silent: its claim lapses with it.
        assert_eq!(fleet.verdict(&g, cell, false, false, 7.0), Verdict::Fly);
    }

    #[test]
    fn the_search_is_split_and_a_silent_drones_cells_are_taken_over() {
        let g = grid();
        let mut fleet = fleet_of_three(&g);
        let report = Vec2::new(105.0, 105.0);
        // Drone 1 is nearest the report: it takes the survivor's cell.
        fleet.begin_search(&g, report, 0.0, Vec2::new(90.0, 90.0), 0.0);
        let s = g.nearest_cell(report);
        assert_eq!(fleet.verdict(&g, s, true, true, 0.5), Verdict::Fly);
        let mut verdicts = BTreeMap::new();
        for i in 0..g.cell_count() {
            let cell = g.cell_at_index(i);
            *verdicts
                .entry(format!("{:?}", fleet.verdict(&g, cell, true, true, 0.5)))
                .or_insert(0) += 1;
        }
        // About a third each.
        let fly = verdicts.get("Fly").copied().unwrap_or(0);
        assert!((120..=150).contains(&fly), "{verdicts:?}");
        assert_eq!(fleet.take_over(0.6), None);
        // Drones 2 and 3 keep talking until 1 s, then 3 goes silent and 2 goes on.
        fleet.hear(
            &g,
            &message(2, 4.0, status(Vec2::new(150.0, 150.0), Phase::Search)),
            4.0,
        );
        let taken = fleet.take_over(7.0);
        assert!(taken.is_some());
        // Not a cell drone 2 still owns: drone 2 still flies its share.
        let order = fleet.search_order(7.0);
        assert_eq!(order, vec![1, 2]);
        let mut count = 0;
        while let Some(cell) = fleet.take_over(7.0) {
            assert_eq!(allocation::search_owner(s, cell, &order), Some(1));
            count += 1;
        }
        assert!(count > 20, "{count}");
    }

    #[test]
    fn drones_within_a_cell_of_each_other_are_ordered_by_id() {
        // What each drone saw of the others' positions differs by a few metres (statuses of
        // different ages): the order must not.
        let g = grid();
        let report = Vec2::new(150.0, 150.0);
        let orders: Vec<Vec<DroneId>> = [(0.0, 3.0), (3.0, 0.0)]
            .into_iter()
            .map(|(a, b)| {
                let mut fleet = FleetState::new(FleetSettings::new(1));
                fleet.hear(
                    &g,
                    &message(2, 0.0, status(Vec2::new(10.0 + a, 10.0), Phase::Patrol)),
                    0.0,
                );
                fleet.begin_search(&g, report, 0.0, Vec2::new(10.0 + b, 10.0), 0.0);
                fleet.search_order(0.0)
            })
            .collect();
        assert_eq!(orders[0], vec![1, 2]);
        assert_eq!(orders[0], orders[1]);
    }

    #[test]
    fn a_report_at_power_on_is_split_alike_by_drones_that_take_off_in_turn() {
        // The report comes before any status carries a position; each drone first counts
        // the others when it begins to fly the search, the drones above it already on their
        // way to the report. Every cell must still be one drone's, and one drone's only.
        let g = grid();
        let report = Vec2::new(150.0, 150.0);
        let pad = Vec2::new(5.0, 5.0);
        let towards = |metres: f64| pad + (report - pad) * (metres / report.distance(pad));
        let at = |position: Vec2, phase: Phase, altitude_m: f64| {
            FleetNews::Status(MemberStatus {
                phase,
                position: Some(position),
                battery_percent: Some(90.0),
                altitude_m: Some(altitude_m),
                target: None,
                cells_searched: 0,
                area: None,
            })
        };
        let mut fleets: Vec<FleetState> = (1..=3)
            .map(|id| FleetState::new(FleetSettings::new(id)))
            .collect();
        // Drone 2 has the report first, the others a bus delay later.
        for (index, when) in [(1, 0.1), (0, 0.3), (2, 0.3)] {
            fleets[index].begin_search(&g, report, 0.1, pad, when);
        }
        // On the pad: every drone hears the others.
        for (index, fleet) in fleets.iter_mut().enumerate() {
            for other in (1..=3).filter(|&o| o != index as DroneId + 1) {
                fleet.hear(
                    &g,
                    &message(other, 1.0, at(pad, Phase::Preflight, 0.0)),
                    1.0,
                );
            }
        }
        // The top layer (drone 3) first: each drone's first look at the split comes when
        // it begins its dash, with the others where their latest statuses put them.
        let mut flies: BTreeMap<Cell, Vec<DroneId>> = BTreeMap::new();
        // Who, where, in what phase, how high.
        type Heard = (DroneId, Vec2, Phase, f64);
        let heard: [(usize, f64, [Heard; 2]); 3] = [
            (
                2,
                14.0,
                [
                    (1, pad, Phase::Preflight, 0.0),
                    (2, pad, Phase::TakingOff, 10.0),
                ],
            ),
            (
                1,
                16.0,
                [
                    (1, pad, Phase::Preflight, 0.0),
                    (3, towards(24.0), Phase::Dash, 29.0),
                ],
            ),
            (
                0,
                18.0,
                [
                    (2, towards(24.0), Phase::Dash, 19.0),
                    (3, towards(48.0), Phase::Dash, 29.0),
                ],
            ),
        ];
        for (index, now, news) in heard {
            let fleet = &mut fleets[index];
            for (from, position, phase, altitude) in news {
                fleet.hear(&g, &message(from, now, at(position, phase, altitude)), now);
            }
            for i in 0..g.cell_count() {
                let cell = g.cell_at_index(i);
                if fleet.verdict(&g, cell, true, true, now) == Verdict::Fly {
                    flies.entry(cell).or_default().push(fleet.id());
                }
            }
        }
        let unowned = g.cell_count() - flies.len();
        let shared = flies.values().filter(|who| who.len() > 1).count();
        assert_eq!(
            (unowned, shared),
            (0, 0),
            "cells nobody flies, cells several fly"
        );
    }

    #[test]
    fn on_a_masked_grid_the_shares_are_of_the_cells_to_search() {
        let g = crate::planner::test_grids::l_shape();
        let mut fleet = FleetState::new(FleetSettings::new(1));
        for (id, at) in [(2, Vec2::new(150.0, 10.0)), (3, Vec2::new(10.0, 110.0))] {
            fleet.hear(&g, &message(id, 0.0, status(at, Phase::Patrol)), 0.0);
        }
        let flown = |fleet: &mut FleetState, searching: bool, now: f64| {
            let cells: Vec<Cell> = g.searchable_cells().collect();
            cells
                .into_iter()
                .filter(|&c| fleet.verdict(&g, c, searching, true, now) == Verdict::Fly)
                .count()
        };
        let third = g.searchable_count() / 3;
        let patrol = flown(&mut fleet, false, 0.0);
        assert!(
            patrol.abs_diff(third) <= 20,
            "{patrol} of {}",
            g.searchable_count()
        );
        let report = g.center(Cell { col: 8, row: 4 });
        fleet.begin_search(&g, report, 0.0, report, 0.0);
        let search = flown(&mut fleet, true, 0.5);
        assert!(
            search.abs_diff(third) <= 15,
            "{search} of {}",
            g.searchable_count()
        );
        // Drones 2 and 3 fall silent: their deferred cells, all inside the area, come back.
        let mut taken = 0;
        while let Some(cell) = fleet.take_over(10.0) {
            assert!(g.is_searchable(cell));
            taken += 1;
        }
        assert_eq!(taken + search, g.searchable_count());
    }

    #[test]
    fn the_patrol_is_split_into_bands_by_id() {
        let g = grid();
        let mut fleet = fleet_of_three(&g);
        let owned = (0..g.cell_count())
            .filter(|&i| fleet.verdict(&g, g.cell_at_index(i), false, true, 0.0) == Verdict::Fly)
            .count();
        assert!((120..=140).contains(&owned), "{owned}");
        // Alone, drone 1 patrols everything.
        let owned = (0..g.cell_count())
            .filter(|&i| fleet.verdict(&g, g.cell_at_index(i), false, true, 9.0) == Verdict::Fly)
            .count();
        assert_eq!(owned, g.cell_count());
    }

    #[test]
    fn drones_waiting_for_their_take_off_or_climbing_keep_their_share_of_the_patrol() {
        // Counted from their preflight: the drone in the air does not take everything while
        // the others wait for their slot in the stagger (it flew to the same corner cell as
        // them, together, when they were not counted).
        let g = grid();
        let mut fleet = FleetState::new(FleetSettings::new(1));
        fleet.hear(
            &g,
            &message(2, 0.0, status(Vec2::ZERO, Phase::Preflight)),
            0.0,
        );
        fleet.hear(
            &g,
            &message(3, 0.0, status(Vec2::ZERO, Phase::TakingOff)),
            0.0,
        );
        assert_eq!(fleet.alive(0.5), vec![1, 2, 3]);
        let owned = (0..g.cell_count())
            .filter(|&i| fleet.verdict(&g, g.cell_at_index(i), false, true, 0.5) == Verdict::Fly)
            .count();
        assert!((120..=140).contains(&owned), "{owned}");
    }

    fn status_over(at: Vec2, area: u64) -> FleetNews {
        let FleetNews::Status(s) = status(at, Phase::Patrol) else {
            unreachable!("status() makes a status")
        };
        FleetNews::Status(MemberStatus {
            area: Some(area),
            ..s
        })
    }

    #[test]
    fn a_member_flying_another_area_is_left_out_and_said_so_once_a_minute() {
        let g = grid();
        let mut fleet = FleetState::new(FleetSettings::new(1));
        fleet.set_own_area(Some(0xA));
        fleet.hear(
            &g,
            &message(2, 0.0, status_over(Vec2::new(190.0, 10.0), 0xA)),
            0.0,
        );
        fleet.hear(
            &g,
            &message(3, 0.0, status_over(Vec2::new(10.0, 190.0), 0xB)),
            0.0,
        );
        assert_eq!(fleet.alive(0.5), vec![1, 2]);
        assert!(fleet.area_differs(3) && !fleet.area_differs(2));
        // The patrol is split in two, not three.
        let owned = (0..g.cell_count())
            .filter(|&i| fleet.verdict(&g, g.cell_at_index(i), false, true, 0.5) == Verdict::Fly)
            .count();
        assert!((190..=210).contains(&owned), "{owned}");
        // Its looks and claims say nothing of this area's cells.
        let centre = Vec2::new(55.0, 55.0);
        let cell = g.nearest_cell(centre);
        fleet.hear(&g, &message(3, 1.0, FleetNews::Looked { centre }), 1.0);
        fleet.hear(&g, &message(3, 1.0, FleetNews::Claim { centre }), 1.0);
        assert!(!fleet.looked_recently(cell, 1.5));
        assert_eq!(fleet.verdict(&g, cell, false, false, 1.5), Verdict::Fly);
        // Said the first time, not again within the minute, again after it.
        assert_eq!(
            fleet.area_notice(3, 1.0),
            Some(AreaNotice::Differs {
                from: 3,
                theirs: 0xB,
                ours: 0xA
            })
        );
        assert_eq!(fleet.area_notice(3, 30.0), None);
        assert_eq!(fleet.area_notice(2, 30.0), None);
        assert!(matches!(
            fleet.area_notice(3, 61.5),
            Some(AreaNotice::Differs { .. })
        ));
        // It takes this drone's area: counted again, and said so once.
        fleet.hear(
            &g,
            &message(3, 62.0, status_over(Vec2::new(10.0, 190.0), 0xA)),
            62.0,
        );
        assert_eq!(fleet.alive(62.0), vec![1, 3], "2 is silent by now");
        assert_eq!(
            fleet.area_notice(3, 62.0),
            Some(AreaNotice::Agrees { from: 3 })
        );
        assert_eq!(fleet.area_notice(3, 63.0), None);
        // A drone that does not know its own area yet leaves nobody out.
        fleet.set_own_area(None);
        fleet.hear(
            &g,
            &message(3, 63.0, status_over(Vec2::new(10.0, 190.0), 0xC)),
            63.0,
        );
        assert_eq!(fleet.alive(63.0), vec![1, 3]);
    }

    fn flying(at: Vec2, altitude_m: f64, target: Option<Vec2>, phase: Phase) -> FleetNews {
        FleetNews::Status(MemberStatus {
            phase,
            position: Some(at),
            battery_percent: Some(90.0),
            altitude_m: Some(altitude_m),
            target,
            cells_searched: 0,
            area: None,
        })
    }

    #[test]
    fn a_leg_into_a_drone_of_the_same_layer_holds_and_the_one_in_the_way_steps_aside() {
        let g = grid();
        // Drone 1 flies east along y = 100 through where drone 2 hovers at (100, 100).
        let leg = (Vec2::new(0.0, 100.0), Vec2::new(200.0, 100.0));
        let mut one = FleetState::new(FleetSettings::new(1));
        let mut two = FleetState::new(FleetSettings::new(2));
        two.hear(
            &g,
            &message(1, 0.0, flying(leg.0, 20.0, Some(leg.1), Phase::Patrol)),
            0.0,
        );
        one.hear(
            &g,
            &message(
                2,
                0.0,
                flying(
                    Vec2::new(100.0, 100.0),
                    22.0,
                    Some(Vec2::new(100.0, 180.0)),
                    Phase::Patrol,
                ),
            ),
            0.0,
        );
        // Drone 1 holds short of drone 2.
        assert_eq!(
            one.separation(leg.0, 20.0, leg.1, 0.5),
            Separation::Hold { from: 2 }
        );
        // Drone 2, whose leg north is clear of drone 1, steps off drone 1's leg: north, 1.5
        // keep-outs off it, rather than wait in its way.
        let Separation::Sidestep { from: 1, to } =
            two.separation(Vec2::new(100.0, 100.0), 22.0, Vec2::new(100.0, 180.0), 0.5)
        else {
            panic!("drone 2 should step aside")
        };
        assert!(to.distance(Vec2::new(100.0, 100.0 + 22.5)) < 1e-6, "{to:?}");
        // Once drone 2 has stepped aside drone 1's leg is clear.
        one.hear(
            &g,
            &message(
                2,
                1.0,
                flying(to, 22.0, Some(Vec2::new(100.0, 180.0)), Phase::Patrol),
            ),
            1.0,
        );
        assert_eq!(one.separation(leg.0, 20.0, leg.1, 1.5), Separation::Clear);
        // A layer apart, nobody is in anybody's way.
        one.hear(
            &g,
            &message(
                2,
                2.0,
                flying(Vec2::new(100.0, 100.0), 30.0, None, Phase::Patrol),
            ),
            2.0,
        );
        assert_eq!(one.separation(leg.0, 20.0, leg.1, 2.5), Separation::Clear);
        // But a drone landing above comes down through this layer: its column is kept out of.
        one.hear(
            &g,
            &message(
                2,
                3.0,
                flying(Vec2::new(100.0, 100.0), 40.0, None, Phase::Landing),
            ),
            3.0,
        );
        assert_eq!(
            one.separation(leg.0, 20.0, leg.1, 3.5),
            Separation::Hold { from: 2 }
        );
        // Inside the keep-out of one coming down, a drone steps straight out of it.
        assert_eq!(
            one.separation(Vec2::new(95.0, 100.0), 20.0, Vec2::new(0.0, 100.0), 3.5),
            Separation::Sidestep {
                from: 2,
                to: Vec2::new(100.0 - 22.5, 100.0)
            }
        );
        // Silent, it is still taken to be landing there (its autopilot goes on with the
        // landing) until its descent would be long over, and then it is in nobody's way.
        assert_eq!(
            one.separation(leg.0, 20.0, leg.1, 9.0),
            Separation::Hold { from: 2 }
        );
        assert_eq!(one.separation(leg.0, 20.0, leg.1, 300.0), Separation::Clear);
        // A leg away from a drone of this layer already near is flown.
        one.hear(
            &g,
            &message(
                2,
                400.0,
                flying(Vec2::new(100.0, 100.0), 22.0, None, Phase::Patrol),
            ),
            400.0,
        );
        assert_eq!(
            one.separation(Vec2::new(95.0, 100.0), 20.0, Vec2::new(0.0, 100.0), 400.5),
            Separation::Clear
        );
    }

    #[test]
    fn a_drone_silent_in_the_air_is_kept_out_of_over_its_home_until_its_return_is_over() {
        // Drone 3 took off from (0, 0) and fell silent at 40 m, 150 m east: its daemon died,
        // and its autopilot's failsafe brings it home at its height and down over home.
        let g = grid();
        let mut one = FleetState::new(FleetSettings::new(1));
        one.hear(
            &g,
            &message(3, 0.0, flying(Vec2::ZERO, 0.0, None, Phase::Preflight)),
            0.0,
        );
        one.hear(
            &g,
            &message(
                3,
                50.0,
                flying(
                    Vec2::new(150.0, 0.0),
                    40.0,
                    Some(Vec2::new(150.0, 90.0)),
                    Phase::Search,
                ),
            ),
            50.0,
        );
        let profile = ReturnProfile {
            speed_mps: 5.0,
            accel_mps2: 3.0,
            climb_mps: 3.0,
            descent_mps: 1.5,
            land_mps: 0.7,
            slow_below_m: 10.0,
            return_altitude_m: 20.0,
            loiter_s: 0.0,
        };
        one.set_return_profile(profile);
        let lasts = 15.0 + 1.5 * profile.time_home_s(150.0, 40.0);
        // Heard, where it is, a layer above: in nobody's way.
        let across = (Vec2::new(-60.0, 5.0), Vec2::new(60.0, 5.0));
        assert_eq!(
            one.separation(across.0, 20.0, across.1, 51.0),
            Separation::Clear
        );
        // Silent: a leg of drone 1, below it, across home holds; one inside its column steps
        // out of it; drone 1 does not land at home meanwhile.
        let silent = 50.0 + 6.0;
        assert_eq!(
            one.separation(across.0, 20.0, across.1, silent),
            Separation::Hold { from: 3 }
        );
        assert_eq!(
            one.separation(Vec2::new(0.0, -5.0), 20.0, Vec2::new(0.0, 80.0), silent),
            Separation::Sidestep {
                from: 3,
                to: Vec2::new(0.0, -22.5)
            }
        );
        assert_eq!(
            one.landing_turn(Vec2::ZERO, 20.0, silent),
            LandingTurn::Wait { after: 3 }
        );
        // Until its return would be long over: then nothing is in the way.
        let over = 50.0 + lasts + 1.0;
        assert_eq!(
            one.separation(across.0, 20.0, across.1, over - 2.0),
            Separation::Hold { from: 3 }
        );
        assert_eq!(
            one.separation(across.0, 20.0, across.1, over),
            Separation::Clear
        );
        assert_eq!(one.landing_turn(Vec2::ZERO, 20.0, over), LandingTurn::Land);
        // A drone above it is not in its way down, but does not land under it.
        let mut four = FleetState::new(FleetSettings::new(4));
        four.hear(
            &g,
            &message(3, 0.0, flying(Vec2::ZERO, 0.0, None, Phase::Preflight)),
            0.0,
        );
        four.hear(
            &g,
            &message(
                3,
                50.0,
                flying(Vec2::new(150.0, 0.0), 40.0, None, Phase::Search),
            ),
            50.0,
        );
        assert_eq!(
            four.separation(across.0, 50.0, across.1, silent),
            Separation::Clear
        );
        assert_eq!(
            four.landing_turn(Vec2::ZERO, 50.0, silent),
            LandingTurn::Wait { after: 3 }
        );
        // A drone heard landing (on the ground) is not taken for one in the air.
        four.hear(
            &g,
            &message(3, 60.0, flying(Vec2::ZERO, 0.0, None, Phase::Landed)),
            60.0,
        );
        assert_eq!(four.landing_turn(Vec2::ZERO, 50.0, 70.0), LandingTurn::Land);
    }

    #[test]
    fn at_a_shared_home_the_lowest_lands_first_and_the_others_wait_for_it() {
        let g = grid();
        let home = Vec2::ZERO;
        let waiting = |fleet: &mut FleetState, id: DroneId, alt: f64, phase: Phase, t: f64| {
            fleet.hear(
                &g,
                &message(id, t, flying(Vec2::new(5.0, 0.0), alt, Some(home), phase)),
                t,
            );
        };
        // Drone 2 at 30 m above home; drone 1 waits at 20 m beside it, drone 3 at 40 m.
        let mut two = FleetState::new(FleetSettings::new(2));
        waiting(&mut two, 1, 20.0, Phase::ReturningBySetpoints, 0.0);
        waiting(&mut two, 3, 40.0, Phase::ReturningBySetpoints, 0.0);
        assert_eq!(
            two.landing_turn(home, 30.0, 0.5),
            LandingTurn::Wait { after: 1 }
        );
        let mut one = FleetState::new(FleetSettings::new(1));
        waiting(&mut one, 2, 30.0, Phase::ReturningBySetpoints, 0.0);
        assert_eq!(one.landing_turn(home, 20.0, 0.5), LandingTurn::Land);
        // Drone 1 comes down: 2 still waits, until drone 1 is on the ground.
        waiting(&mut two, 1, 12.0, Phase::Landing, 1.0);
        assert_eq!(
            two.landing_turn(home, 30.0, 1.5),
            LandingTurn::Wait { after: 1 }
        );
        waiting(&mut two, 1, 0.2, Phase::Landing, 2.0);
        assert_eq!(two.landing_turn(home, 30.0, 2.5), LandingTurn::Land);
        // A lower drone still far from home, flying elsewhere, holds nobody up; flying home
        // here, it lands first, however far it still is (counted only once it had arrived,
        // it came in under the higher one's descent); and one whose leg passes over home, or
        // within two keep-outs of it, is waited for too.
        let lower_at = |at: Vec2, target: Vec2, phase: Phase| {
            let mut three = FleetState::new(FleetSettings::new(3));
            three.hear(
                &g,
                &message(1, 0.0, flying(at, 20.0, Some(target), phase)),
                0.0,
            );
            three.landing_turn(home, 40.0, 0.5)
        };
        let far = Vec2::new(150.0, 0.0);
        assert_eq!(
            lower_at(far, Vec2::new(150.0, 90.0), Phase::Patrol),
            LandingTurn::Land
        );
        assert_eq!(
            lower_at(far, home, Phase::ReturningBySetpoints),
            LandingTurn::Wait { after: 1 }
        );
        assert_eq!(
            lower_at(far, Vec2::new(-150.0, 5.0), Phase::Search),
            LandingTurn::Wait { after: 1 }
        );
        assert_eq!(
            lower_at(Vec2::new(25.0, 0.0), Vec2::new(25.0, 90.0), Phase::Patrol),
            LandingTurn::Wait { after: 1 }
        );
        // One taking off from here, still on the ground, comes up through the descent.
        assert_eq!(
            lower_at(Vec2::new(1.0, 0.0), home, Phase::TakingOff),
            LandingTurn::Wait { after: 1 }
        );
        let mut on_ground = FleetState::new(FleetSettings::new(3));
        on_ground.hear(
            &g,
            &message(1, 0.0, flying(home, 0.0, None, Phase::TakingOff)),
            0.0,
        );
        assert_eq!(
            on_ground.landing_turn(home, 40.0, 0.5),
            LandingTurn::Wait { after: 1 }
        );
        // Above this drone, nobody is in the way of its descent.
        let mut low = FleetState::new(FleetSettings::new(1));
        low.hear(
            &g,
            &message(
                3,
                0.0,
                flying(
                    Vec2::new(2.0, 0.0),
                    40.0,
                    Some(Vec2::new(-150.0, 5.0)),
                    Phase::Patrol,
                ),
            ),
            0.0,
        );
        assert_eq!(low.landing_turn(home, 20.0, 0.5), LandingTurn::Land);
        // Two at one altitude: the lower id first.
        let mut four = FleetState::new(FleetSettings::new(4));
        waiting(&mut four, 3, 40.5, Phase::ReturningBySetpoints, 0.0);
        assert_eq!(
            four.landing_turn(home, 40.0, 0.5),
            LandingTurn::Wait { after: 3 }
        );
    }

    #[test]
    fn a_landing_at_the_launch_point_goes_before_a_take_off_from_it() {
        let g = grid();
        let home = Vec2::ZERO;
        // This drone, on the ground at home, takes off to 20 m (layer 1 of 2).
        let turn = |id: DroneId, at: Vec2, altitude_m: f64, target: Option<Vec2>, phase: Phase| {
            let mut fleet = FleetState::new(FleetSettings::new(2));
            fleet.hear(
                &g,
                &message(id, 0.0, flying(at, altitude_m, target, phase)),
                0.0,
            );
            fleet.take_off_turn(home, 20.0, 0.5)
        };
        let beside = Vec2::new(5.0, 0.0);
        // Coming down here, by its own landing or the autopilot's return: wait.
        assert_eq!(
            turn(1, beside, 12.0, None, Phase::Landing),
            LandingTurn::Wait { after: 1 }
        );
        assert_eq!(
            turn(3, beside, 40.0, None, Phase::Returning),
            LandingTurn::Wait { after: 3 }
        );
        // On its way home by setpoints, far still: it lands here first.
        let far = Vec2::new(150.0, 0.0);
        assert_eq!(
            turn(3, far, 30.0, Some(home), Phase::ReturningBySetpoints),
            LandingTurn::Wait { after: 3 }
        );
        // Over home below this drone's layer (the climb passes through it), or within a
        // layer above it: wait.
        assert_eq!(
            turn(1, beside, 10.0, Some(Vec2::new(5.0, 90.0)), Phase::Patrol),
            LandingTurn::Wait { after: 1 }
        );
        // Far away, or over home a layer and more above the layer climbed to, or still
        // climbing itself (the stagger has the layers above go first): go.
        assert_eq!(
            turn(1, far, 10.0, Some(Vec2::new(150.0, 90.0)), Phase::Patrol),
            LandingTurn::Land
        );
        assert_eq!(
            turn(3, beside, 30.0, Some(Vec2::new(5.0, 90.0)), Phase::Patrol),
            LandingTurn::Land
        );
        assert_eq!(
            turn(3, beside, 15.0, Some(home), Phase::TakingOff),
            LandingTurn::Land
        );
        // Landed, it holds nobody up.
        assert_eq!(turn(1, beside, 0.0, None, Phase::Landed), LandingTurn::Land);
        // A member on the autopilot's return, known to have taken off from here, comes
        // down here wherever it is now.
        let mut fleet = FleetState::new(FleetSettings::new(2));
        fleet.hear(
            &g,
            &message(1, 0.0, flying(home, 0.0, None, Phase::TakingOff)),
            0.0,
        );
        fleet.hear(
            &g,
            &message(1, 1.0, flying(far, 10.0, None, Phase::Returning)),
            1.0,
        );
        assert_eq!(
            fleet.take_off_turn(home, 20.0, 1.5),
            LandingTurn::Wait { after: 1 }
        );
    }

    #[test]
    fn a_take_off_cut_short_on_the_ground_is_waited_for_by_a_landing() {
        // The autopilot's return of a drone still on the ground climbs to its return
        // altitude first: a drone above waits.
        let g = grid();
        let mut fleet = FleetState::new(FleetSettings::new(2));
        fleet.hear(
            &g,
            &message(
                1,
                0.0,
                flying(Vec2::new(3.0, 0.0), 0.3, None, Phase::Returning),
            ),
            0.0,
        );
        assert_eq!(
            fleet.landing_turn(Vec2::ZERO, 20.0, 0.5),
            LandingTurn::Wait { after: 1 }
        );
    }

    #[test]
    fn a_take_off_waits_for_a_climb_below_it_and_for_one_above_until_a_layer_up() {
        let g = grid();
        let home = Vec2::ZERO;
        let beside = Vec2::new(5.0, 0.0);
        // Drone 2 (layer 1 of 3: 20 m) on the ground at home, its slot come.
        let turn = |id: DroneId, altitude_m: f64, phase: Phase| {
            let mut fleet = FleetState::new(FleetSettings::new(2));
            fleet.hear(
                &g,
                &message(id, 0.0, flying(beside, altitude_m, None, phase)),
                0.0,
            );
            fleet.take_off_turn(home, 20.0, 0.5)
        };
        // Drone 3 climbs to the layer above: on the ground still, or less than a layer
        // spacing up, drone 2 would climb with it; 10 m up, it climbs on above drone 2.
        assert_eq!(
            turn(3, 0.0, Phase::TakingOff),
            LandingTurn::Wait { after: 3 }
        );
        assert_eq!(
            turn(3, 6.0, Phase::TakingOff),
            LandingTurn::Wait { after: 3 }
        );
        assert_eq!(turn(3, 10.0, Phase::TakingOff), LandingTurn::Land);
        // Drone 1 climbs to the layer below: it stops in drone 2's climb, however high.
        assert_eq!(
            turn(1, 0.0, Phase::TakingOff),
            LandingTurn::Wait { after: 1 }
        );
        assert_eq!(
            turn(1, 9.0, Phase::TakingOff),
            LandingTurn::Wait { after: 1 }
        );
        // Far from this launch point, nobody's climb is in the way.
        let mut fleet = FleetState::new(FleetSettings::new(2));
        fleet.hear(
            &g,
            &message(
                1,
                0.0,
                flying(Vec2::new(150.0, 0.0), 2.0, None, Phase::TakingOff),
            ),
            0.0,
        );
        assert_eq!(fleet.take_off_turn(home, 20.0, 0.5), LandingTurn::Land);
        // Nor a climb heard last beyond the silence timeout (a silent one in the air is
        // taken for a return).
        let mut fleet = FleetState::new(FleetSettings::new(2));
        fleet.hear(
            &g,
            &message(3, 0.0, flying(beside, 0.0, None, Phase::TakingOff)),
            0.0,
        );
        assert_eq!(fleet.take_off_turn(home, 20.0, 6.0), LandingTurn::Land);
    }

    #[test]
    fn drones_released_from_one_hold_are_staggered_again_the_higher_layers_first() {
        let g = grid();
        let home = Vec2::ZERO;
        let mut one = FleetState::new(FleetSettings::new(1));
        for id in [2, 3] {
            one.hear(
                &g,
                &message(
                    id,
                    0.0,
                    flying(Vec2::new(3.0, 0.0), 0.0, None, Phase::Preflight),
                ),
                0.0,
            );
        }
        // Drone 4 on the ground far away, drone 3 in the air: neither waits with it.
        one.hear(
            &g,
            &message(
                4,
                0.0,
                flying(Vec2::new(150.0, 0.0), 0.0, None, Phase::Preflight),
            ),
            0.0,
        );
        assert_eq!(one.restagger_s(home, 0.5), 10.0);
        let mut three = FleetState::new(FleetSettings::new(3));
        three.hear(
            &g,
            &message(1, 0.0, flying(home, 0.0, None, Phase::Preflight)),
            0.0,
        );
        assert_eq!(three.restagger_s(home, 0.5), 0.0);
        // One not heard within the silence timeout waits for nothing.
        assert_eq!(one.restagger_s(home, 6.0), 0.0);
    }

    #[test]
    fn a_column_coming_down_is_kept_out_of_with_a_margin() {
        // Drone 3 lands at (0, 0) from above; drone 1, at 20 m, 16 m from it (outside the
        // bare 15 m keep-out), steps further out, and a leg that passes 17 m from it holds.
        let g = grid();
        let mut one = FleetState::new(FleetSettings::new(1));
        one.hear(
            &g,
            &message(3, 0.0, flying(Vec2::ZERO, 35.0, None, Phase::Landing)),
            0.0,
        );
        assert_eq!(
            one.separation(Vec2::new(16.0, 0.0), 20.0, Vec2::new(16.0, 90.0), 0.5),
            Separation::Sidestep {
                from: 3,
                to: Vec2::new(22.5, 0.0)
            }
        );
        assert_eq!(
            one.separation(Vec2::new(-60.0, 17.0), 20.0, Vec2::new(60.0, 17.0), 0.5),
            Separation::Hold { from: 3 }
        );
        // Clear of the margin, and for a drone of its layer not coming down, the bare
        // keep-out.
        assert_eq!(
            one.separation(Vec2::new(-60.0, 19.0), 20.0, Vec2::new(60.0, 19.0), 0.5),
            Separation::Clear
        );
        one.hear(
            &g,
            &message(3, 1.0, flying(Vec2::ZERO, 22.0, None, Phase::Patrol)),
            1.0,
        );
        assert_eq!(
            one.separation(Vec2::new(-60.0, 17.0), 20.0, Vec2::new(60.0, 17.0), 1.5),
            Separation::Clear
        );
    }

    #[test]
    fn a_drone_silent_in_its_climb_is_kept_out_of_from_its_altitude_up_for_good() {
        // Drone 2 was last heard climbing over the pad at 15 m; its autopilot's take-off
        // goes on to a layer nobody else knows, and it hovers there.
        let g = grid();
        let mut one = FleetState::new(FleetSettings::new(1));
        let pad = Vec2::ZERO;
        one.hear(
            &g,
            &message(2, 0.0, flying(pad, 15.0, None, Phase::TakingOff)),
            0.0,
        );
        // Heard a moment ago, it is a live climb: the take-off rule's.
        assert_eq!(one.hovering_near(pad, 30.0, 0.2), None);
        // Silent for good: drones above 7 m land beside it, however long after.
        for now in [5.0, 600.0] {
            assert_eq!(
                one.hovering_near(Vec2::new(15.0, 0.0), 30.0, now),
                Some((2, pad))
            );
            assert_eq!(
                one.landing_turn(pad, 30.0, now),
                LandingTurn::Beside { of: 2, at: pad }
            );
            // A take-off from under it waits.
            assert_eq!(
                one.take_off_turn(pad, 30.0, now),
                LandingTurn::Wait { after: 2 }
            );
            // A leg at 30 m across the pad holds short of its column.
            assert_eq!(
                one.separation(Vec2::new(-60.0, 0.0), 30.0, Vec2::new(60.0, 0.0), now),
                Separation::Hold { from: 2 }
            );
            // Two keep-outs away, the landing spot is clear.
            assert_eq!(
                one.landing_turn(Vec2::new(30.0, 0.0), 30.0, now),
                LandingTurn::Land
            );
        }
        // One more than a layer below it lands under it.
        assert_eq!(one.landing_turn(pad, 5.0, 600.0), LandingTurn::Land);
    }
}
