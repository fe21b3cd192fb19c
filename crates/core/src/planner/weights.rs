//! The paper's quadrant weights, equations (4)-(7), and the pinwheel quadrants around the
//! survivor's cell.

use super::PlanError;
use crate::geo::normalize_bearing_deg;
use serde::{Deserialize, Serialize};
use std::fmt;

/// One of the four quadrants around the survivor's cell. Each takes one half-axis, so every
/// other cell belongs to exactly one (a pinwheel): NE = {dx>0, dy>=0}, NW = {dx<=0, dy>0},
/// SW = {dx<0, dy<=0}, SE = {dx>=0, dy<0}, with dx east and dy north in cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Quadrant {
    NE,
    NW,
    SW,
    SE,
}

impl Quadrant {
    /// Counter-clockwise order, starting at NE; `index` is the position in it.
    pub const CCW: [Quadrant; 4] = [Quadrant::NE, Quadrant::NW, Quadrant::SW, Quadrant::SE];

    pub fn index(self) -> usize {
        self as usize
    }

    /// The next quadrant counter-clockwise (to the left when facing out of this one).
    pub fn left(self) -> Quadrant {
        Self::CCW[(self.index() + 1) % 4]
    }

    /// The next quadrant clockwise.
    pub fn right(self) -> Quadrant {
        Self::CCW[(self.index() + 3) % 4]
    }

    pub fn opposite(self) -> Quadrant {
        Self::CCW[(self.index() + 2) % 4]
    }

    /// The quadrant of a cell offset from the survivor's cell; `None` for the survivor's own.
    pub fn of_offset(dx: i64, dy: i64) -> Option<Quadrant> {
        match (dx, dy) {
            (0, 0) => None,
            (dx, dy) if dx > 0 && dy >= 0 => Some(Quadrant::NE),
            (dx, dy) if dx <= 0 && dy > 0 => Some(Quadrant::NW),
            (dx, dy) if dx < 0 && dy <= 0 => Some(Quadrant::SW),
            _ => Some(Quadrant::SE),
        }
    }

    /// The quadrant a compass heading points into. Bearings in (0, 90] are NE, (90, 180] SE,
    /// (180, 270] SW, (270, 360] NW, so a heading exactly on an axis goes to the quadrant on
    /// its left, as the paper asks.
    pub fn of_heading(heading_deg: f64) -> Result<Quadrant, PlanError> {
        if !heading_deg.is_finite() {
            return Err(PlanError::invalid(
                "heading",
                "must be a finite number of degrees",
            ));
        }
        let bearing = normalize_bearing_deg(heading_deg);
        Ok(if bearing == 0.0 || bearing > 270.0 {
            Quadrant::NW
        } else if bearing > 180.0 {
            Quadrant::SW
        } else if bearing > 90.0 {
            Quadrant::SE
        } else {
            Quadrant::NE
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Quadrant::NE => "NE",
            Quadrant::NW => "NW",
            Quadrant::SW => "SW",
            Quadrant::SE => "SE",
        }
    }
}

impl fmt::Display for Quadrant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The search priority of the quadrants for one heading: heading, left, right, opposite.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QuadrantPriority {
    pub order: [Quadrant; 4],
}

impl QuadrantPriority {
    pub fn for_heading(heading_deg: f64) -> Result<Self, PlanError> {
        let heading = Quadrant::of_heading(heading_deg)?;
        Ok(Self {
            order: [heading, heading.left(), heading.right(), heading.opposite()],
        })
    }

    /// 0 for the heading quadrant up to 3 for the opposite one.
    pub fn rank(&self, quadrant: Quadrant) -> usize {
        self.order.iter().position(|&q| q == quadrant).unwrap_or(3)
    }
}

/// The paper's weights for a grid whose largest ring is `n`: W1 heading, W2 left, W3 right,
/// W4 opposite (= 1), W5 the survivor's cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Weights {
    pub n: u64,
    pub w1: u64,
    pub w2: u64,
    pub w3: u64,
    pub w4: u64,
    pub w5: u64,
}

impl Weights {
    /// Equations (4)-(7) with W4 = 1:
    /// W1 = W4 N^3 + N + N^2 + N^3, W2 = (W1 - N) / N, W3 = ((W1 - N) - N^2) / N^2,
    /// W5 = W1 N + 1. Checked, so an absurd N is an error and never a wrapped weight.
    pub fn for_rings(n: u64) -> Result<Self, PlanError> {
        if n == 0 {
            return Err(PlanError::invalid("area", "must have more than one cell"));
        }
        let overflow = || PlanError::WeightOverflow { n };
        let n2 = n.checked_mul(n).ok_or_else(overflow)?;
        let n3 = n2.checked_mul(n).ok_or_else(overflow)?;
        let w4: u64 = 1;
        let w1 = w4
            .checked_mul(n3)
            .and_then(|v| v.checked_add(n))
            .and_then(|v| v.checked_add(n2))
            .and_then(|v| v.checked_add(n3))
            .ok_or_else(overflow)?;
        let w2 = (w1 - n) / n;
        let w3 = (w1 - n - n2) / n2;
        let w5 = w1
            .checked_mul(n)
            .and_then(|v| v.checked_add(1))
            .ok_or_else(overflow)?;
        Ok(Self {
            n,
            w1,
            w2,
            w3,
            w4,
            w5,
        })
    }

    /// The base weight of the quadrant at priority `rank` (0 = heading).
    pub fn of_rank(&self, rank: usize) -> u64 {
        [self.w1, self.w2, self.w3, self.w4][rank.min(3)]
    }

    /// A cell's weight: W_q (N - d + 1) at ring d of the quadrant ranked `rank`; W5 at ring 0.
    pub fn of_cell(&self, rank: usize, ring: u64) -> u64 {
        if ring == 0 {
            self.w5
        } else {
            self.of_rank(rank) * (self.n + 1 - ring.min(self.n))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_follow_equations_4_to_7() {
        for n in 1..=50u64 {
            let w = Weights::for_rings(n).unwrap();
            assert_eq!(w.w1, n * n * n + n + n * n + n * n * n);
            assert_eq!(w.w2, (w.w1 - n) / n);
            assert_eq!(w.w3, (w.w1 - n - n * n) / (n * n));
            assert_eq!(w.w4, 1);
            assert_eq!(w.w5, w.w1 * n + 1);
            // No two quadrants share a weight: each band starts above the next one's top.
            assert!(w.w5 > n * w.w1);
            assert!(w.w1 > n * w.w2);
            assert!(w.w2 > n * w.w3);
            assert!(w.w3 > n * w.w4);
        }
    }

    #[test]
    fn known_weights_for_small_n() {
        let w = Weights::for_rings(1).unwrap();
        assert_eq!((w.w1, w.w2, w.w3, w.w4, w.w5), (4, 3, 2, 1, 5));
        let w = Weights::for_rings(10).unwrap();
        assert_eq!((w.w1, w.w2, w.w3, w.w4, w.w5), (2110, 210, 20, 1, 21101));
    }

    #[test]
    fn overflow_is_an_error() {
        assert!(matches!(
            Weights::for_rings(1 << 22),
            Err(PlanError::WeightOverflow { .. })
        ));
        assert!(Weights::for_rings(0).is_err());
    }

    #[test]
    fn quadrant_of_every_heading_including_the_axes() {
        use Quadrant::*;
        let cases = [
            (0.0, NW),
            (360.0, NW),
            (0.001, NE),
            (45.0, NE),
            (90.0, NE),
            (90.001, SE),
            (180.0, SE),
            (180.5, SW),
            (270.0, SW),
            (270.5, NW),
            (359.9, NW),
            (-90.0, SW),
            (450.0, NE),
        ];
        for (heading, expected) in cases {
            assert_eq!(
                Quadrant::of_heading(heading).unwrap(),
                expected,
                "{heading}"
            );
        }
        assert!(Quadrant::of_heading(f64::NAN).is_err());
        assert!(Quadrant::of_heading(f64::INFINITY).is_err());
    }

    #[test]
    fn pinwheel_puts_every_offset_in_one_quadrant() {
        use Quadrant::*;
        assert_eq!(Quadrant::of_offset(0, 0), None);
        assert_eq!(Quadrant::of_offset(1, 0), Some(NE));
        assert_eq!(Quadrant::of_offset(0, 1), Some(NW));
        assert_eq!(Quadrant::of_offset(-1, 0), Some(SW));
        assert_eq!(Quadrant::of_offset(0, -1), Some(SE));
        assert_eq!(Quadrant::of_offset(3, 3), Some(NE));
        assert_eq!(Quadrant::of_offset(-3, 3), Some(NW));
        assert_eq!(Quadrant::of_offset(-3, -3), Some(SW));
        assert_eq!(Quadrant::of_offset(3, -3), Some(SE));
    }

    #[test]
    fn priority_is_heading_left_right_opposite() {
        use Quadrant::*;
        let p = QuadrantPriority::for_heading(45.0).unwrap();
        assert_eq!(p.order, [NE, NW, SE, SW]);
        let p = QuadrantPriority::for_heading(200.0).unwrap();
        assert_eq!(p.order, [SW, SE, NW, NE]);
        assert_eq!(p.rank(SW), 0);
        assert_eq!(p.rank(NE), 3);
    }
}
