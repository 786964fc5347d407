//! The outline's distance band: for every pixel of the outline's window within the soft
//! silhouette's reach, the nearest outline piece and the squared distance d(p)² from the pixel
//! centre to it, px², and the way back from a loss on d² to the projected vertices.
//!
//! d(p) is the distance to the nearest piece: to its interior or to one of its ends, and the
//! gradient flows through that feature's vertices (two for an edge, one for a vertex, four for a
//! crossing). It is continuous in the vertices and differentiable except where two features are
//! equally near.

use glam::DVec2;

use super::outline::{End, Outline, Piece, cross};
use super::pixels::centres;

/// Which part of a piece a pixel is nearest to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Feature {
    Start,
    Interior,
    End,
}

/// The vector r with u · r = cross(u, v).
fn rot(v: DVec2) -> DVec2 {
    DVec2::new(v.y, -v.x)
}

impl Outline {
    /// For every window pixel within the reach of a piece, the nearest piece and its distance.
    pub(super) fn stamp(&mut self, reach: f64) {
        let limit = reach * reach;
        let (x0, y0) = (self.x0 as f64 + 0.5, self.y0 as f64 + 0.5);
        for (n, piece) in self.pieces.iter().enumerate() {
            let (a, b) = (self.vertex(piece.a), self.vertex(piece.b));
            let e = b - a;
            let (p0, p1) = (a + piece.t0 * e, a + piece.t1 * e);
            let (lo, hi) = (p0.min(p1), p0.max(p1));
            let xs = centres(lo.x - reach, hi.x + reach, self.x0, self.w);
            // The nearest point of the piece is a + τ e with τ clamped to [t0, t1].
            let inverse = if e.length_squared() > 0.0 { e / e.length_squared() } else { DVec2::ZERO };
            for py in centres(lo.y - reach, hi.y + reach, self.y0, self.h) {
                let y = y0 + py as f64;
                let row = py * self.w;
                for px in xs.clone() {
                    let p = DVec2::new(x0 + px as f64, y);
                    let tau = (p - a).dot(inverse).clamp(piece.t0, piece.t1);
                    let d2 = (p - a - tau * e).length_squared();
                    let slot = row + px;
                    if d2 < limit && d2 < self.nearest_d2[slot] {
                        self.nearest_d2[slot] = d2;
                        self.nearest[slot] = n as u32;
                    }
                }
            }
        }
    }

    /// Adds dL/d(projected feature) · (the feature's derivative) for pixel `p` nearest to
    /// `piece`, given g2 = dL/d(d²), to the 2-D vertex gradients through `add`.
    pub(crate) fn backward(&self, p: DVec2, piece: &Piece, g2: f64, add: &mut impl FnMut(u32, DVec2)) {
        let (a, b) = (self.vertex(piece.a), self.vertex(piece.b));
        let (_, feature) = distance(p, a, b, piece.t0, piece.t1);
        let (t, end) = match feature {
            Feature::Start => (piece.t0, piece.end0),
            Feature::End => (piece.t1, piece.end1),
            Feature::Interior => {
                // d² = cross(e, p − a)² / |e|².
                let e = b - a;
                let l = e.length_squared();
                let c = cross(e, p - a);
                let k = 2.0 * c / l;
                let q = 2.0 * c * c / (l * l);
                add(piece.a, g2 * (k * rot(b - p) + q * e));
                add(piece.b, g2 * (k * rot(p - a) - q * e));
                return;
            }
        };
        match end {
            End::Vertex(v) => add(v, g2 * 2.0 * (self.vertex(v) - p)),
            End::Crossing(ci, di) => {
                // X = a + t e1 on the line through c, d; dL/dX = g. See the derivation in
                // `crossing_gradient`.
                let (c, d) = (self.vertex(ci), self.vertex(di));
                let e1 = b - a;
                let x = a + t * e1;
                let g = g2 * 2.0 * (x - p);
                let [da, db, dc, dd] = crossing_gradient(a, b, c, d, t, g);
                add(piece.a, da);
                add(piece.b, db);
                add(ci, dc);
                add(di, dd);
            }
        }
    }
}

/// The squared distance from `p` to the part t ∈ [t0, t1] of the segment a → b, and which
/// feature is nearest.
pub(crate) fn distance(p: DVec2, a: DVec2, b: DVec2, t0: f64, t1: f64) -> (f64, Feature) {
    let e = b - a;
    let l = e.length_squared();
    if l < 1e-300 {
        return ((p - a).length_squared(), Feature::Start);
    }
    let tau = (p - a).dot(e) / l;
    if tau <= t0 {
        ((p - (a + t0 * e)).length_squared(), Feature::Start)
    } else if tau >= t1 {
        ((p - (a + t1 * e)).length_squared(), Feature::End)
    } else {
        let c = cross(e, p - a);
        (c * c / l, Feature::Interior)
    }
}

/// dL/d(a, b, c, d) for the crossing X = a + t(b − a) of the lines a b and c d, given g = dL/dX.
///
/// t = cross(c − a, e2) / D with e1 = b − a, e2 = d − c, D = cross(e1, e2). With
/// cross(u, v) = u · rot(v) and γ = g · e1 / D:
/// dL/da = (1 − t)(g − γ rot e2), dL/db = t (g − γ rot e2), dL/dc = γ rot(d − X),
/// dL/dd = γ rot(X − c). Moving line c d slides X along a b and vice versa; the four sum to g.
fn crossing_gradient(a: DVec2, b: DVec2, c: DVec2, d: DVec2, t: f64, g: DVec2) -> [DVec2; 4] {
    let (e1, e2) = (b - a, d - c);
    let denominator = cross(e1, e2);
    if denominator == 0.0 {
        // Parallel lines do not cross; the piece's end cannot have come from here.
        return [(1.0 - t) * g, t * g, DVec2::ZERO, DVec2::ZERO];
    }
    let x = a + t * e1;
    let gamma = g.dot(e1) / denominator;
    let along = g - gamma * rot(e2);
    [(1.0 - t) * along, t * along, gamma * rot(d - x), gamma * rot(x - c)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossing_gradient_matches_central_differences() {
        let (a, b, c, d) =
            (DVec2::new(0.1, 0.2), DVec2::new(3.0, 1.1), DVec2::new(1.0, -1.0), DVec2::new(1.7, 2.5));
        let g = DVec2::new(0.3, -0.7);
        let crossing = |a: DVec2, b: DVec2, c: DVec2, d: DVec2| {
            let t = cross(c - a, d - c) / cross(b - a, d - c);
            a + t * (b - a)
        };
        let t = cross(c - a, d - c) / cross(b - a, d - c);
        let analytic = crossing_gradient(a, b, c, d, t, g);
        let h = 1e-6;
        for (n, point) in analytic.iter().enumerate() {
            for axis in 0..2 {
                let mut plus = [a, b, c, d];
                let mut minus = [a, b, c, d];
                plus[n][axis] += h;
                minus[n][axis] -= h;
                let numeric = (g.dot(crossing(plus[0], plus[1], plus[2], plus[3]))
                    - g.dot(crossing(minus[0], minus[1], minus[2], minus[3])))
                    / (2.0 * h);
                assert!(
                    (point[axis] - numeric).abs() < 1e-8,
                    "point {n} axis {axis}: {} vs {numeric}",
                    point[axis]
                );
            }
        }
    }
}
