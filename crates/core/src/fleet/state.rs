//! What one mission knows of the fleet: who is alive and where, who looked where and when,
//! who flies where next; and from that, whether this drone should fly a cell.

use super::allocation::{self, DroneId, PatrolSplit};
use super::{FleetMessage, FleetNews, FleetSettings, MemberStatus};
use crate::geo::Vec2;
use crate::planner::{Cell, Grid};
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
}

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
    /// Messages bearing this drone's own id from elsewhere: a misconfigured fleet.
    pub id_clashes: u64,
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
            id_clashes: 0,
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
        });
        member.heard_at = member.heard_at.max(now);
        match message.news {
            FleetNews::Status(status) => member.status = Some(status),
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

    /// The other members heard within the silence timeout and still searching.
    fn others_alive(&self, now: f64) -> impl Iterator<Item = (DroneId, &Member)> {
        let timeout = self.settings.silence_timeout_s;
        self.members.iter().filter_map(move |(&id, m)| {
            let searching = m.status.is_none_or(|s| s.phase.is_searching());
            (now - m.heard_at <= timeout && searching).then_some((id, m))
        })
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

    /// The order the drones alive take the search's wedges in. A drone that joins during
    /// the search is placed by its distance when it is first counted.
    fn search_order(&mut self, now: f64) -> Vec<DroneId> {
        let alive = self.alive(now);
        let positions: Vec<(DroneId, Option<Vec2>)> = alive
            .iter()
            .map(|&id| {
                let at = self
                    .members
                    .get(&id)
                    .and_then(|m| m.status)
                    .and_then(|s| s.position);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mission::Phase;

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
            target: None,
            cells_searched: 0,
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
}
