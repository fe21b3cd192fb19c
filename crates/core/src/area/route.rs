//! Paths around the no-fly zones: each zone grown by the margin into a polygon that holds it
//! (a circle by a 16-sided polygon around the grown circle), a visibility graph over the
//! grown zones' corners and the inclusion polygon's concave corners, built once per area, and
//! A* over it for each leg that is not clear.
//!
//! When both ends of a leg are inside the inclusion polygon the path stays inside it. When one
//! end is outside (home outside the area), the path enters or leaves the polygon once and
//! only the zones constrain the part outside; when both are outside, only the zones count.

use super::Area;
use super::polygon::{
    self, Bbox, circle_polygon, dot, edges, inflate, nearest_on_boundary, orient,
};
use crate::geo::Vec2;
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::sync::Arc;

/// Sides of the polygon standing for a grown circle: its corners are at most 2 % farther out.
const CIRCLE_SIDES: usize = 16;
/// How far inside the polygon the paths round its concave corners.
const CORNER_INSET_M: f64 = 1.0;
/// How far outside a grown zone a drone that drifted into it is first sent.
const EXIT_PUSH_M: f64 = 0.5;
/// Closer than this to a boundary counts as on it.
const ON_BOUNDARY_M: f64 = 1e-6;

/// A polygon with its bounding box.
#[derive(Debug, Clone)]
pub(crate) struct Outline {
    pub points: Vec<Vec2>,
    pub bbox: Bbox,
}

impl Outline {
    fn new(points: Vec<Vec2>) -> Self {
        let bbox = Bbox::of(&points);
        Outline { points, bbox }
    }

    /// Inside, and not on the boundary.
    fn strictly_contains(&self, p: Vec2) -> bool {
        self.bbox.contains(p)
            && polygon::contains(&self.points, p)
            && nearest_on_boundary(&self.points, p).1 > ON_BOUNDARY_M
    }

    /// Inside or on the boundary.
    fn holds(&self, p: Vec2) -> bool {
        self.bbox.grown(ON_BOUNDARY_M).contains(p)
            && (polygon::contains(&self.points, p)
                || nearest_on_boundary(&self.points, p).1 <= ON_BOUNDARY_M)
    }

    /// The parameters (0..1 along a -> b) where the segment meets the boundary, after 0 and
    /// 1. With `stop_at_crossing`, returns true at the first crossing through an edge.
    fn cuts(&self, a: Vec2, b: Vec2, stop_at_crossing: bool, out: &mut Vec<f64>) -> bool {
        out.clear();
        out.extend([0.0, 1.0]);
        let ab = b - a;
        let len2 = dot(ab, ab);
        if len2 == 0.0 {
            return false;
        }
        let seg = Bbox::of(&[a, b]).grown(ON_BOUNDARY_M);
        if !seg.overlaps(&self.bbox) {
            return false;
        }
        let len = len2.sqrt();
        for (p, q) in edges(&self.points) {
            if p.x.max(q.x) < seg.min.x
                || p.x.min(q.x) > seg.max.x
                || p.y.max(q.y) < seg.min.y
                || p.y.min(q.y) > seg.max.y
            {
                continue;
            }
            let pq = q - p;
            let pq_len = pq.length();
            let sign = |d: f64, scale: f64| {
                if d > scale {
                    1
                } else if d < -scale {
                    -1
                } else {
                    0
                }
            };
            let d1 = orient(a, b, p);
            let d2 = orient(a, b, q);
            let d3 = orient(p, q, a);
            let d4 = orient(p, q, b);
            let (s1, s2) = (sign(d1, ON_BOUNDARY_M * len), sign(d2, ON_BOUNDARY_M * len));
            let (s3, s4) = (
                sign(d3, ON_BOUNDARY_M * pq_len),
                sign(d4, ON_BOUNDARY_M * pq_len),
            );
            if s1 * s2 < 0 && s3 * s4 < 0 {
                if stop_at_crossing {
                    return true;
                }
                out.push(d3 / (d3 - d4));
                continue;
            }
            for (s, point) in [(s1, p), (s2, q)] {
                if s == 0 {
                    let t = dot(point - a, ab) / len2;
                    if t > 0.0 && t < 1.0 {
                        out.push(t);
                    }
                }
            }
        }
        out.sort_by(f64::total_cmp);
        false
    }
}

/// The way a leg meets the inclusion polygon, from its start to its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Shape {
    AllIn,
    AllOut,
    OutIn,
    InOut,
    Mixed,
}

impl Shape {
    fn reversed(self) -> Shape {
        match self {
            Shape::OutIn => Shape::InOut,
            Shape::InOut => Shape::OutIn,
            other => other,
        }
    }
}

/// Which legs a path may use, from where its ends are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Mode {
    from_inside: bool,
    to_inside: bool,
}

impl Mode {
    fn allows(self, shape: Shape) -> bool {
        match (self.from_inside, self.to_inside) {
            (true, true) => shape == Shape::AllIn,
            (false, true) => matches!(shape, Shape::AllOut | Shape::OutIn | Shape::AllIn),
            (true, false) => matches!(shape, Shape::AllIn | Shape::InOut | Shape::AllOut),
            (false, false) => true,
        }
    }

    fn needs_inclusion(self) -> bool {
        self.from_inside || self.to_inside
    }
}

/// The grown zones and the inclusion polygon.
#[derive(Debug, Clone)]
pub(crate) struct Obstacles {
    zones: Vec<Outline>,
    inclusion: Outline,
}

impl Obstacles {
    pub fn new(area: &Area, margin_m: f64) -> Self {
        let margin = if margin_m.is_finite() {
            margin_m.max(0.0)
        } else {
            0.0
        };
        let zones = area
            .exclusions()
            .iter()
            .map(|zone| match zone {
                super::Zone::Circle { centre, radius_m } => {
                    Outline::new(circle_polygon(*centre, radius_m + margin, CIRCLE_SIDES))
                }
                super::Zone::Polygon(points) => Outline::new(inflate(points, margin)),
            })
            .collect();
        Obstacles {
            zones,
            inclusion: Outline::new(area.inclusion().to_vec()),
        }
    }

    /// Strictly inside a grown zone.
    pub fn blocks_point(&self, p: Vec2) -> bool {
        self.zones.iter().any(|z| z.strictly_contains(p))
    }

    /// Inside the inclusion polygon or on its boundary.
    pub fn inside_inclusion(&self, p: Vec2) -> bool {
        self.inclusion.holds(p)
    }

    /// The nearest point of the inclusion polygon's boundary and that edge's inward normal.
    pub fn inclusion_edge(&self, p: Vec2) -> (Vec2, Vec2) {
        let (q, _, edge) = nearest_on_boundary(&self.inclusion.points, p);
        (q, left_normal(&self.inclusion.points, edge))
    }

    /// A point just inside the inclusion polygon, outside the grown zones, next to the
    /// boundary point nearest `p`: moved in across the nearest edge, or along the bisector
    /// when that point is a corner, or on along the way from `p`.
    pub fn entry_near(&self, p: Vec2, inset: f64) -> Option<Vec2> {
        let points = &self.inclusion.points;
        let n = points.len();
        let (q, _, edge) = nearest_on_boundary(points, p);
        let normal = left_normal(points, edge);
        let mut directions = vec![normal];
        for corner in [edge, (edge + 1) % n] {
            if points[corner].distance(q) < inset {
                let before = left_normal(points, (corner + n - 1) % n);
                let after = left_normal(points, corner);
                let bisector = before + after;
                if bisector.length() > 1e-12 {
                    directions.push(bisector * (1.0 / bisector.length()));
                }
            }
        }
        let along = q - p;
        if along.length() > 1e-12 {
            directions.push(along * (1.0 / along.length()));
        }
        [inset, inset / 10.0, inset / 100.0]
            .into_iter()
            .flat_map(|step| directions.iter().map(move |&d| q + d * step))
            .find(|&e| polygon::contains(points, e) && !self.blocks_point(e))
    }

    /// For each grown zone strictly holding `p`: its nearest boundary point and outward normal.
    pub fn zone_exits(&self, p: Vec2) -> impl Iterator<Item = (Vec2, Vec2)> + '_ {
        self.zones
            .iter()
            .filter(move |z| z.strictly_contains(p))
            .map(move |z| {
                let (q, _, edge) = nearest_on_boundary(&z.points, p);
                (q, left_normal(&z.points, edge) * -1.0)
            })
    }

    /// The straight leg touches no grown zone's inside.
    pub fn zones_clear(&self, a: Vec2, b: Vec2, scratch: &mut Vec<f64>) -> bool {
        self.zones.iter().all(|zone| {
            if zone.cuts(a, b, true, scratch) {
                return false;
            }
            !scratch.windows(2).any(|w| {
                w[1] - w[0] > 1e-12 && zone.strictly_contains(a + (b - a) * ((w[0] + w[1]) / 2.0))
            })
        })
    }

    /// How the straight leg meets the inclusion polygon.
    fn inclusion_shape(&self, a: Vec2, b: Vec2, scratch: &mut Vec<f64>) -> Shape {
        self.inclusion.cuts(a, b, false, scratch);
        let mut states = scratch
            .windows(2)
            .filter(|w| w[1] - w[0] > 1e-12)
            .map(|w| self.inside_inclusion(a + (b - a) * ((w[0] + w[1]) / 2.0)));
        let Some(first) = states.next() else {
            return if self.inside_inclusion(a) {
                Shape::AllIn
            } else {
                Shape::AllOut
            };
        };
        let mut switches = 0;
        let mut last = first;
        for state in states {
            if state != last {
                switches += 1;
                last = state;
            }
        }
        match (switches, first) {
            (0, true) => Shape::AllIn,
            (0, false) => Shape::AllOut,
            (1, false) => Shape::OutIn,
            (1, true) => Shape::InOut,
            _ => Shape::Mixed,
        }
    }

    fn leg_ok(&self, a: Vec2, b: Vec2, mode: Mode, scratch: &mut Vec<f64>) -> bool {
        self.zones_clear(a, b, scratch)
            && (!mode.needs_inclusion() || mode.allows(self.inclusion_shape(a, b, scratch)))
    }
}

/// The unit normal to the left of edge `i` (inward for a counter-clockwise polygon).
fn left_normal(points: &[Vec2], i: usize) -> Vec2 {
    let a = points[i];
    let b = points[(i + 1) % points.len()];
    let e = b - a;
    let len = e.length();
    if len == 0.0 {
        Vec2::ZERO
    } else {
        Vec2::new(-e.y / len, e.x / len)
    }
}

/// Paths around an area's no-fly zones; cheap to clone.
#[derive(Debug, Clone)]
pub struct Router {
    inner: Arc<Graph>,
}

#[derive(Debug)]
struct Graph {
    obstacles: Obstacles,
    margin_m: f64,
    nodes: Vec<Vec2>,
    /// Per node: (other node, length, shape of the leg from this node to it).
    links: Vec<Vec<(usize, f64, Shape)>>,
}

impl Router {
    pub(super) fn new(area: &Area, margin_m: f64) -> Router {
        let obstacles = Obstacles::new(area, margin_m);
        // The corners paths may bend at: the grown zones' convex corners (with their
        // neighbours, for the tangent rule below) and the polygon's concave ones.
        let mut nodes: Vec<Vec2> = Vec::new();
        let mut neighbours: Vec<Option<(Vec2, Vec2)>> = Vec::new();
        for zone in &obstacles.zones {
            let points = &zone.points;
            let n = points.len();
            for i in 0..n {
                let (prev, v, next) = (points[(i + n - 1) % n], points[i], points[(i + 1) % n]);
                let convex = orient(prev, v, next) > 1e-9 * prev.distance(v) * v.distance(next);
                if convex && !obstacles.blocks_point(v) {
                    nodes.push(v);
                    neighbours.push(Some((prev, next)));
                }
            }
        }
        let inclusion = &obstacles.inclusion.points;
        let n = inclusion.len();
        for i in 0..n {
            let (prev, v, next) = (
                inclusion[(i + n - 1) % n],
                inclusion[i],
                inclusion[(i + 1) % n],
            );
            if orient(prev, v, next) >= 0.0 {
                continue;
            }
            let inward = left_normal(inclusion, (i + n - 1) % n) + left_normal(inclusion, i);
            let len = inward.length();
            let inset = if len > 0.0 {
                v + inward * (CORNER_INSET_M / len)
            } else {
                v
            };
            let corner = if obstacles.inside_inclusion(inset) {
                inset
            } else {
                v
            };
            if !obstacles.blocks_point(corner) {
                nodes.push(corner);
                neighbours.push(None);
            }
        }
        // A shortest path only bends at a zone's corner around it: its legs there are tangent,
        // both of the corner's neighbours on one side. Other legs are not worth testing.
        let tangent = |node: usize, other: Vec2| match neighbours[node] {
            None => true,
            Some((prev, next)) => {
                let u = nodes[node];
                let (a, b) = (orient(u, other, prev), orient(u, other, next));
                !((a > 0.0 && b < 0.0) || (a < 0.0 && b > 0.0))
            }
        };
        let mut links = vec![Vec::new(); nodes.len()];
        let mut scratch = Vec::new();
        for i in 0..nodes.len() {
            for j in i + 1..nodes.len() {
                let (a, b) = (nodes[i], nodes[j]);
                if !tangent(i, b) || !tangent(j, a) || !obstacles.zones_clear(a, b, &mut scratch) {
                    continue;
                }
                let shape = obstacles.inclusion_shape(a, b, &mut scratch);
                let length = a.distance(b);
                links[i].push((j, length, shape));
                links[j].push((i, length, shape.reversed()));
            }
        }
        Router {
            inner: Arc::new(Graph {
                obstacles,
                margin_m,
                nodes,
                links,
            }),
        }
    }

    /// The corners of the visibility graph.
    pub fn node_count(&self) -> usize {
        self.inner.nodes.len()
    }

    pub fn margin_m(&self) -> f64 {
        self.inner.margin_m
    }

    /// Inside a no-fly zone grown by the margin (as the router draws it): no path ends there.
    pub fn in_zone(&self, p: Vec2) -> bool {
        self.inner.obstacles.blocks_point(p)
    }

    /// Whether the straight leg is clear of every grown zone.
    pub fn clear(&self, from: Vec2, to: Vec2) -> bool {
        from.is_finite()
            && to.is_finite()
            && self.inner.obstacles.zones_clear(from, to, &mut Vec::new())
    }

    /// The points to fly through from `from` to `to`, ending with `to`; `[to]` when the
    /// straight leg is allowed. A `from` inside a grown zone (a drone that drifted in) first
    /// goes to the nearest point outside it. `None` when `to` is inside a grown zone, or no
    /// path exists (a zone cutting the polygon in two, with both ends inside it).
    pub fn route(&self, from: Vec2, to: Vec2) -> Option<Vec<Vec2>> {
        let graph = &*self.inner;
        let obstacles = &graph.obstacles;
        if !from.is_finite() || !to.is_finite() || obstacles.blocks_point(to) {
            return None;
        }
        let mut path = Vec::new();
        let start = if obstacles.blocks_point(from) {
            let exit = self.exit_point(from)?;
            path.push(exit);
            exit
        } else {
            from
        };
        let mode = Mode {
            from_inside: obstacles.inside_inclusion(start),
            to_inside: obstacles.inside_inclusion(to),
        };
        let mut scratch = Vec::new();
        if obstacles.leg_ok(start, to, mode, &mut scratch) {
            path.push(to);
            return Some(path);
        }
        // Extra corners: where the path enters or leaves the polygon, next to the end outside.
        let mut extra = Vec::new();
        for (outside, inside) in [(start, mode.to_inside), (to, mode.from_inside)] {
            if inside && !obstacles.inside_inclusion(outside) {
                extra.extend(obstacles.entry_near(outside, CORNER_INSET_M / 2.0));
            }
        }
        let middle = self.search(start, to, &extra, mode, &mut scratch)?;
        path.extend(middle);
        Some(path)
    }

    /// A* from `start` to `to` over the graph's corners and `extra`; the path without `start`.
    fn search(
        &self,
        start: Vec2,
        to: Vec2,
        extra: &[Vec2],
        mode: Mode,
        scratch: &mut Vec<f64>,
    ) -> Option<Vec<Vec2>> {
        let graph = &*self.inner;
        let obstacles = &graph.obstacles;
        let corners = graph.nodes.len();
        // Points: the corners, then `extra`, then start, then to.
        let count = corners + extra.len() + 2;
        let (source, target) = (count - 2, count - 1);
        let position = |i: usize| -> Vec2 {
            if i < corners {
                graph.nodes[i]
            } else if i < source {
                extra[i - corners]
            } else if i == source {
                start
            } else {
                to
            }
        };
        // Legs from and to the points that are not corners, tested now.
        let mut dynamic: Vec<Vec<(usize, f64)>> = vec![Vec::new(); count];
        for special in corners..count {
            for other in 0..count {
                if other == special || (other >= corners && other < special) {
                    continue;
                }
                let (a, b) = (position(special), position(other));
                if !obstacles.zones_clear(a, b, scratch) {
                    continue;
                }
                let (forward, backward) = if mode.needs_inclusion() {
                    let shape = obstacles.inclusion_shape(a, b, scratch);
                    (mode.allows(shape), mode.allows(shape.reversed()))
                } else {
                    (true, true)
                };
                let length = a.distance(b);
                if forward {
                    dynamic[special].push((other, length));
                }
                if backward {
                    dynamic[other].push((special, length));
                }
            }
        }
        let mut best = vec![f64::INFINITY; count];
        let mut previous = vec![usize::MAX; count];
        let mut heap = BinaryHeap::new();
        best[source] = 0.0;
        heap.push(Entry {
            estimate: start.distance(to),
            node: source,
        });
        while let Some(Entry { estimate, node }) = heap.pop() {
            if node == target {
                break;
            }
            let here = best[node];
            if estimate - position(node).distance(to) > here + 1e-9 {
                continue;
            }
            let fixed = graph
                .links
                .get(node)
                .into_iter()
                .flatten()
                .filter(|(_, _, shape)| !mode.needs_inclusion() || mode.allows(*shape))
                .map(|&(next, length, _)| (next, length));
            for (next, length) in fixed.chain(dynamic[node].iter().copied()) {
                let cost = here + length;
                if cost < best[next] {
                    best[next] = cost;
                    previous[next] = node;
                    heap.push(Entry {
                        estimate: cost + position(next).distance(to),
                        node: next,
                    });
                }
            }
        }
        if !best[target].is_finite() {
            return None;
        }
        let mut reversed = Vec::new();
        let mut node = target;
        while node != source {
            reversed.push(position(node));
            node = previous[node];
        }
        reversed.reverse();
        Some(reversed)
    }

    /// The nearest point outside every grown zone from a point inside one: just outside the
    /// nearest boundary of the zone holding it, or of the zone that point falls in, and so on.
    fn exit_point(&self, from: Vec2) -> Option<Vec2> {
        let obstacles = &self.inner.obstacles;
        let mut candidates = vec![from];
        for _ in 0..4 {
            let mut next: Vec<Vec2> = candidates
                .iter()
                .flat_map(|&p| obstacles.zone_exits(p).collect::<Vec<_>>())
                .map(|(q, outward)| q + outward * EXIT_PUSH_M)
                .collect();
            let free = next
                .iter()
                .copied()
                .filter(|&p| !obstacles.blocks_point(p))
                .min_by(|a, b| a.distance(from).total_cmp(&b.distance(from)));
            if free.is_some() || next.is_empty() {
                return free;
            }
            next.truncate(16);
            candidates = next;
        }
        None
    }
}

/// A point on the A* frontier, smallest estimate first.
#[derive(Debug, Clone, Copy)]
struct Entry {
    estimate: f64,
    node: usize,
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .estimate
            .total_cmp(&self.estimate)
            .then(other.node.cmp(&self.node))
    }
}
