//! Plane geometry on polygons in metres: areas and centroids, containment, distances,
//! clipping by convex shapes, hulls, triangles, circles as polygons and inflated polygons.
//! A polygon is its vertices in order, the closing edge implied.

use crate::geo::Vec2;

pub(crate) fn cross(a: Vec2, b: Vec2) -> f64 {
    a.x * b.y - a.y * b.x
}

pub(crate) fn dot(a: Vec2, b: Vec2) -> f64 {
    a.x * b.x + a.y * b.y
}

/// Twice the signed area of the triangle a, b, c: above 0 when c is left of a -> b.
pub(crate) fn orient(a: Vec2, b: Vec2, c: Vec2) -> f64 {
    cross(b - a, c - a)
}

/// The edges of a polygon, the closing one last.
pub(crate) fn edges(poly: &[Vec2]) -> impl Iterator<Item = (Vec2, Vec2)> + '_ {
    let n = poly.len();
    (0..n).map(move |i| (poly[i], poly[(i + 1) % n]))
}

/// Signed area (counter-clockwise above 0) and first moment (area times centroid). Exact for
/// the self-overlapping outlines clipping leaves: each point counts with its winding number.
pub(crate) fn area_and_moment(poly: &[Vec2]) -> (f64, Vec2) {
    let Some(&base) = poly.first() else {
        return (0.0, Vec2::ZERO);
    };
    // Relative to the first vertex, so that far-off coordinates do not cancel digits.
    let mut area2 = 0.0;
    let mut mx = 0.0;
    let mut my = 0.0;
    for (a, b) in edges(poly) {
        let (a, b) = (a - base, b - base);
        let c = cross(a, b);
        area2 += c;
        mx += (a.x + b.x) * c;
        my += (a.y + b.y) * c;
    }
    let area = area2 / 2.0;
    (area, base * area + Vec2::new(mx / 6.0, my / 6.0))
}

pub(crate) fn signed_area(poly: &[Vec2]) -> f64 {
    area_and_moment(poly).0
}

pub(crate) fn perimeter(poly: &[Vec2]) -> f64 {
    edges(poly).map(|(a, b)| a.distance(b)).sum()
}

/// Even-odd containment; a point on the boundary may fall either way.
pub(crate) fn contains(poly: &[Vec2], p: Vec2) -> bool {
    let mut inside = false;
    for (a, b) in edges(poly) {
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
            if p.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// The point of segment a-b nearest p.
pub(crate) fn nearest_on_segment(p: Vec2, a: Vec2, b: Vec2) -> Vec2 {
    let ab = b - a;
    let len2 = dot(ab, ab);
    if len2 == 0.0 {
        return a;
    }
    let t = (dot(p - a, ab) / len2).clamp(0.0, 1.0);
    a + ab * t
}

/// The nearest point of the polygon's boundary, its distance and the index of its edge.
pub(crate) fn nearest_on_boundary(poly: &[Vec2], p: Vec2) -> (Vec2, f64, usize) {
    let mut best = (poly.first().copied().unwrap_or(p), f64::INFINITY, 0);
    for (i, (a, b)) in edges(poly).enumerate() {
        let q = nearest_on_segment(p, a, b);
        let d = q.distance(p);
        if d < best.1 {
            best = (q, d, i);
        }
    }
    best
}

/// Whether closed segments a-b and c-d share a point (touching and overlapping count).
pub(crate) fn segments_meet(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> bool {
    let d1 = orient(c, d, a);
    let d2 = orient(c, d, b);
    let d3 = orient(a, b, c);
    let d4 = orient(a, b, d);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |p: Vec2, q: Vec2, r: Vec2, o: f64| {
        o == 0.0
            && r.x >= p.x.min(q.x)
            && r.x <= p.x.max(q.x)
            && r.y >= p.y.min(q.y)
            && r.y <= p.y.max(q.y)
    };
    on(c, d, a, d1) || on(c, d, b, d2) || on(a, b, c, d3) || on(a, b, d, d4)
}

/// The first pair of edges (by index, edge i from vertex i to i + 1) that meet although they
/// are not neighbours, or neighbours that fold back onto each other.
pub(crate) fn self_intersection(poly: &[Vec2]) -> Option<(usize, usize)> {
    let n = poly.len();
    let boxes: Vec<Bbox> = edges(poly).map(|(a, b)| Bbox::of(&[a, b])).collect();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        for j in i + 1..n {
            let (c, d) = (poly[j], poly[(j + 1) % n]);
            let neighbours = j == i + 1 || (i == 0 && j == n - 1);
            if neighbours {
                // They share a vertex; they intersect only when they run back along each other.
                let (shared, u, v) = if j == i + 1 { (b, a, d) } else { (a, b, c) };
                let (eu, ev) = (u - shared, v - shared);
                if cross(eu, ev) == 0.0 && dot(eu, ev) > 0.0 {
                    return Some((i, j));
                }
                continue;
            }
            if boxes[i].overlaps(&boxes[j]) && segments_meet(a, b, c, d) {
                return Some((i, j));
            }
        }
    }
    None
}

/// Keeps the part of `poly` where `dot(normal, p) <= offset` (Sutherland-Hodgman, one line).
pub(crate) fn clip_half_plane(poly: &[Vec2], normal: Vec2, offset: f64, out: &mut Vec<Vec2>) {
    out.clear();
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        let da = dot(normal, a) - offset;
        let db = dot(normal, b) - offset;
        if da <= 0.0 {
            out.push(a);
        }
        if (da < 0.0 && db > 0.0) || (da > 0.0 && db < 0.0) {
            let t = da / (da - db);
            out.push(a + (b - a) * t);
        }
    }
}

/// The part of `poly` (any simple polygon) inside the convex counter-clockwise `clipper`.
pub(crate) fn clip_convex(poly: &[Vec2], clipper: &[Vec2]) -> Vec<Vec2> {
    let mut current = poly.to_vec();
    let mut next = Vec::with_capacity(poly.len() + clipper.len());
    for (a, b) in edges(clipper) {
        if current.is_empty() {
            break;
        }
        let e = b - a;
        let outward = Vec2::new(e.y, -e.x);
        clip_half_plane(&current, outward, dot(outward, a), &mut next);
        std::mem::swap(&mut current, &mut next);
    }
    current
}

/// Whether a counter-clockwise polygon has no reflex vertex.
pub(crate) fn is_convex(poly: &[Vec2]) -> bool {
    let n = poly.len();
    (0..n).all(|i| orient(poly[(i + n - 1) % n], poly[i], poly[(i + 1) % n]) >= 0.0)
}

/// Convex hull, counter-clockwise (Andrew's monotone chain).
pub(crate) fn convex_hull(points: &[Vec2]) -> Vec<Vec2> {
    let mut pts: Vec<Vec2> = points.to_vec();
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let mut hull: Vec<Vec2> = Vec::with_capacity(pts.len() * 2);
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &Vec2>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && orient(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Triangles covering a simple counter-clockwise polygon (ear clipping).
pub(crate) fn triangulate(poly: &[Vec2]) -> Vec<[Vec2; 3]> {
    let mut rest: Vec<Vec2> = poly.to_vec();
    let mut triangles = Vec::with_capacity(poly.len().saturating_sub(2));
    while rest.len() > 3 {
        let n = rest.len();
        let ear = (0..n).find(|&i| {
            let (a, b, c) = (rest[(i + n - 1) % n], rest[i], rest[(i + 1) % n]);
            orient(a, b, c) > 0.0
                && rest.iter().all(|&p| {
                    p == a
                        || p == b
                        || p == c
                        || !(orient(a, b, p) >= 0.0
                            && orient(b, c, p) >= 0.0
                            && orient(c, a, p) >= 0.0)
                })
        });
        // A simple polygon always has an ear; rounding may hide it, then cut anywhere.
        let i = ear.unwrap_or(0);
        triangles.push([rest[(i + n - 1) % n], rest[i], rest[(i + 1) % n]]);
        rest.remove(i);
    }
    if rest.len() == 3 {
        triangles.push([rest[0], rest[1], rest[2]]);
    }
    triangles
}

/// A regular polygon of `sides` that contains the circle: its edges touch it.
pub(crate) fn circle_polygon(centre: Vec2, radius: f64, sides: usize) -> Vec<Vec2> {
    let step = std::f64::consts::TAU / sides as f64;
    let vertex_radius = radius / (step / 2.0).cos();
    (0..sides)
        .map(|k| {
            let angle = step * k as f64;
            centre + Vec2::new(angle.cos(), angle.sin()) * vertex_radius
        })
        .collect()
}

/// Angle step of the arcs rounding an inflated polygon's corners: their chords are drawn
/// outside the circle, at most 8 % of the margin farther out than it.
pub(crate) const ARC_STEP_RAD: f64 = std::f64::consts::FRAC_PI_4;

/// A counter-clockwise simple polygon grown by `margin`: a polygon containing every point
/// within `margin` of it (edges pushed out, convex corners rounded by arcs drawn outside the
/// circle). When growing a concave polygon folds it onto itself, its convex hull is grown.
pub(crate) fn inflate(poly: &[Vec2], margin: f64) -> Vec<Vec2> {
    if margin <= 0.0 {
        return poly.to_vec();
    }
    let grown = inflate_simple(poly, margin);
    if is_convex(poly) || self_intersection(&grown).is_none() {
        return grown;
    }
    inflate_simple(&convex_hull(poly), margin)
}

fn inflate_simple(poly: &[Vec2], margin: f64) -> Vec<Vec2> {
    let n = poly.len();
    let outward = |a: Vec2, b: Vec2| {
        let e = b - a;
        let len = e.length();
        Vec2::new(e.y / len, -e.x / len)
    };
    let mut out = Vec::with_capacity(n * 4);
    for i in 0..n {
        let (prev, v, next) = (poly[(i + n - 1) % n], poly[i], poly[(i + 1) % n]);
        let n1 = outward(prev, v);
        let n2 = outward(v, next);
        let turn = cross(n1, n2).atan2(dot(n1, n2));
        if turn >= 0.0 {
            // Convex corner: an arc from n1 to n2, its chords outside the circle.
            let steps = (turn / ARC_STEP_RAD).ceil().max(1.0) as usize;
            let delta = turn / steps as f64;
            let base = n1.y.atan2(n1.x);
            out.push(v + n1 * margin);
            for k in 1..=steps {
                let angle = base + delta * (k as f64 - 0.5);
                out.push(v + Vec2::new(angle.cos(), angle.sin()) * (margin / (delta / 2.0).cos()));
            }
            out.push(v + n2 * margin);
        } else {
            // Reflex corner: where the two pushed-out edges meet.
            let sum = n1 + n2;
            let k = margin / (1.0 + dot(n1, n2)).max(1e-9);
            out.push(v + sum * k);
        }
    }
    out.dedup_by(|a, b| a.distance(*b) < 1e-9);
    out
}

/// An axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Bbox {
    pub min: Vec2,
    pub max: Vec2,
}

impl Bbox {
    pub fn of(points: &[Vec2]) -> Bbox {
        let mut b = Bbox {
            min: Vec2::new(f64::INFINITY, f64::INFINITY),
            max: Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
        };
        for p in points {
            b.min = Vec2::new(b.min.x.min(p.x), b.min.y.min(p.y));
            b.max = Vec2::new(b.max.x.max(p.x), b.max.y.max(p.y));
        }
        b
    }

    pub fn overlaps(&self, other: &Bbox) -> bool {
        self.min.x <= other.max.x
            && other.min.x <= self.max.x
            && self.min.y <= other.max.y
            && other.min.y <= self.max.y
    }

    pub fn contains(&self, p: Vec2) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    pub fn grown(&self, by: f64) -> Bbox {
        Bbox {
            min: self.min - Vec2::new(by, by),
            max: self.max + Vec2::new(by, by),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(side: f64) -> Vec<Vec2> {
        vec![
            Vec2::ZERO,
            Vec2::new(side, 0.0),
            Vec2::new(side, side),
            Vec2::new(0.0, side),
        ]
    }

    fn l_shape() -> Vec<Vec2> {
        vec![
            Vec2::ZERO,
            Vec2::new(20.0, 0.0),
            Vec2::new(20.0, 10.0),
            Vec2::new(10.0, 10.0),
            Vec2::new(10.0, 20.0),
            Vec2::new(0.0, 20.0),
        ]
    }

    #[test]
    fn area_and_centroid() {
        let (a, m) = area_and_moment(&square(2.0));
        assert_eq!(a, 4.0);
        assert_eq!(m * (1.0 / a), Vec2::new(1.0, 1.0));
        let (a, m) = area_and_moment(&l_shape());
        assert_eq!(a, 300.0);
        // Three 10 m squares centred at (5,5), (15,5), (5,15).
        let c = m * (1.0 / a);
        assert!(
            c.distance(Vec2::new(25.0 / 3.0, 25.0 / 3.0)) < 1e-9,
            "{c:?}"
        );
        let mut cw = square(1.0);
        cw.reverse();
        assert_eq!(signed_area(&cw), -1.0);
        assert_eq!(perimeter(&square(3.0)), 12.0);
    }

    #[test]
    fn containment_and_distance() {
        let l = l_shape();
        assert!(contains(&l, Vec2::new(5.0, 15.0)));
        assert!(!contains(&l, Vec2::new(15.0, 15.0)));
        let (q, d, edge) = nearest_on_boundary(&l, Vec2::new(15.0, 15.0));
        assert!((d - 5.0).abs() < 1e-12);
        assert!(q == Vec2::new(15.0, 10.0) || q == Vec2::new(10.0, 15.0));
        assert!(edge == 2 || edge == 3);
    }

    #[test]
    fn self_intersections_name_their_edges() {
        assert_eq!(self_intersection(&l_shape()), None);
        // A bow tie: edge 0 (0,0)-(1,1) crosses edge 2 (1,0)-(0,1).
        let bow = [
            Vec2::ZERO,
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.0, 1.0),
        ];
        assert_eq!(self_intersection(&bow), Some((0, 2)));
        // A spike folding back along itself.
        let spike = [
            Vec2::ZERO,
            Vec2::new(2.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.0, 1.0),
        ];
        assert!(self_intersection(&spike).is_some());
    }

    #[test]
    fn clipping_a_concave_polygon_keeps_its_area() {
        let clipper = [
            Vec2::new(5.0, 5.0),
            Vec2::new(15.0, 5.0),
            Vec2::new(15.0, 15.0),
            Vec2::new(5.0, 15.0),
        ];
        let part = clip_convex(&l_shape(), &clipper);
        // The 10 m window over the L's inner corner holds three quarters of L.
        assert!((signed_area(&part) - 75.0).abs() < 1e-9);
        let far = [
            Vec2::new(5.0, 5.0),
            Vec2::new(6.0, 5.0),
            Vec2::new(6.0, 6.0),
        ];
        assert!(clip_convex(&square(1.0), &far).is_empty());
    }

    #[test]
    fn hulls_triangles_and_circles() {
        let hull = convex_hull(&l_shape());
        assert_eq!(hull.len(), 5);
        assert!((signed_area(&hull) - 350.0).abs() < 1e-9);
        let triangles = triangulate(&l_shape());
        assert_eq!(triangles.len(), 4);
        let total: f64 = triangles.iter().map(|t| signed_area(t)).sum();
        assert!((total - 300.0).abs() < 1e-9);
        let circle = circle_polygon(Vec2::new(3.0, 4.0), 10.0, 16);
        for (a, b) in edges(&circle) {
            let d = nearest_on_segment(Vec2::new(3.0, 4.0), a, b).distance(Vec2::new(3.0, 4.0));
            assert!(d >= 10.0 - 1e-9, "{d}");
        }
    }

    #[test]
    fn inflated_polygons_hold_the_margin() {
        for poly in [square(10.0), l_shape()] {
            let grown = inflate(&poly, 3.0);
            assert!(self_intersection(&grown).is_none());
            // Every boundary point of the grown polygon is at least the margin away.
            for (a, b) in edges(&grown) {
                for k in 0..=10 {
                    let p = a + (b - a) * (f64::from(k) / 10.0);
                    let d = nearest_on_boundary(&poly, p).1;
                    assert!(d >= 3.0 - 1e-9 && !contains(&poly, p), "{p:?} {d}");
                }
            }
        }
        // A U whose gap is narrower than twice the margin is grown from its hull.
        let u = vec![
            Vec2::ZERO,
            Vec2::new(10.0, 0.0),
            Vec2::new(10.0, 10.0),
            Vec2::new(6.0, 10.0),
            Vec2::new(6.0, 2.0),
            Vec2::new(4.0, 2.0),
            Vec2::new(4.0, 10.0),
            Vec2::new(0.0, 10.0),
        ];
        let grown = inflate(&u, 3.0);
        assert!(self_intersection(&grown).is_none());
        assert!(contains(&grown, Vec2::new(5.0, 8.0)));
    }
}
