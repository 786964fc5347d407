//! E_floor = λ Σ_{t,n} ( [planted ∧ |h| < ζ] ρ(h) + κ [¬contact ∧ h < 0] ρ(h) ), h = n·v* + d: the lowest
//! vertex v* of a body along gravity, against the floor plane found from the people's feet
//! (`fit::floor`: without depth, and with depth unless `--floor-from scene`). A planted foot within
//! ζ is pulled onto the plane from either side alike (contact); any other body below the floor pays
//! κ times more (penetration). ρ is E_contact's Charbonnier penalty (smooth L1, ε = 1 cm), so both
//! share their form with energy II against the scene cloud, which E_contact reads instead with
//! `--floor-from scene`. Metres.

use glam::DVec3;

use super::contact::EPSILON_M;
use super::{FrameAt, FrameGradient, PersonFrameTerm, Scope, Stage, Term};
use crate::fit::scene::Plane;

/// How much more a body below the floor pays than a planted foot above it.
pub const PENETRATION_FACTOR: f64 = 10.0;

/// Whether a foot at height `h_m` above the floor stands on it: planted and within `zeta_m`
/// (the slip term then keeps it still).
pub fn in_contact(h_m: f64, planted: bool, zeta_m: f64) -> bool {
    planted && h_m.abs() < zeta_m
}

/// Value for one body whose lowest vertex is `foot`; adds dE/dv* into `d_foot`. `contact`: the
/// foot stands on the floor ([`in_contact`]).
pub fn energy(foot: DVec3, floor: &Plane, contact: bool, weight: f64, d_foot: &mut DVec3) -> f64 {
    let h = floor.height(foot);
    // A planted foot is pulled from both sides alike (a one-sided push would ratchet the feet,
    // and the floor refitted to them, upwards); anything else below the floor is pushed up.
    let factor = if contact {
        1.0
    } else if h < 0.0 {
        PENETRATION_FACTOR
    } else {
        0.0
    };
    if factor == 0.0 {
        return 0.0;
    }
    let root = (h * h + EPSILON_M * EPSILON_M).sqrt();
    *d_foot += floor.normal * (factor * weight * h / root);
    factor * weight * (root - EPSILON_M)
}

/// The term in the fit's registry: the body's footing against the floor found from the people
/// (when the feet do not stand on the scene cloud).
pub struct Floor;

impl Term for Floor {
    fn name(&self) -> &'static str {
        "floor"
    }
    fn default_weight(&self) -> f64 {
        0.01
    }
    fn stage(&self) -> Stage {
        Stage::EnergyTwo
    }
    fn scope(&self) -> Scope<'_> {
        Scope::PersonFrame(self)
    }
    fn deviations(&self) -> &'static [&'static str] {
        &[
            "E_floor pulls planted feet onto a floor found from the people's feet, with depth too, instead of E_contact against the depth's scene cloud, whose floor bends with the depth network's errors (--floor-from scene: the paper's)",
        ]
    }
}

impl PersonFrameTerm for Floor {
    fn add(&self, at: &FrameAt<'_>, weight: f64, value: &mut f64, grad: &mut FrameGradient<'_>) {
        let (None, Some(floor), Some(footing)) = (at.state.scene, at.state.floor, at.footing) else {
            return;
        };
        let mut d = DVec3::ZERO;
        *value += energy(at.body.vertices[footing.vertex], floor, footing.in_contact, weight, &mut d);
        grad.vertices[footing.vertex] += d;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let floor = Plane { normal: DVec3::new(0.05, -0.95, -0.3).normalize(), offset: 2.0 };
        // Above (in contact and not), below, far above.
        for (foot, contact) in [
            (DVec3::new(0.2, 1.6, 5.0), true),
            (DVec3::new(0.2, 1.6, 5.0), false),
            (DVec3::new(-0.3, 2.4, 4.0), false),
            (DVec3::new(0.0, 0.5, 3.0), true),
        ] {
            let mut g = DVec3::ZERO;
            energy(foot, &floor, contact, 0.01, &mut g);
            for a in 0..3 {
                let h = 1e-7;
                let (mut p, mut m) = (foot, foot);
                p[a] += h;
                m[a] -= h;
                let e = |f| energy(f, &floor, contact, 0.01, &mut DVec3::default());
                let numeric = (e(p) - e(m)) / (2.0 * h);
                assert!((g[a] - numeric).abs() < 1e-8, "{a}: {} vs {numeric}", g[a]);
            }
        }
    }

    #[test]
    fn planted_feet_are_pulled_and_bodies_below_pushed_up() {
        let floor = Plane { normal: DVec3::NEG_Y, offset: 1.5 };
        // 10 cm above the floor (y = 1.4, camera y down), planted: in contact, pulled down (+y).
        let above = DVec3::new(0.0, 1.4, 4.0);
        assert!(in_contact(floor.height(above), true, 0.5));
        let mut g = DVec3::ZERO;
        let e = energy(above, &floor, true, 1.0, &mut g);
        assert!(e > 0.08 && g.y < 0.0, "{e} {g}");
        // Not planted and above: not in contact, free.
        assert!(!in_contact(floor.height(above), false, 0.5));
        let mut g = DVec3::ZERO;
        assert_eq!(energy(above, &floor, false, 1.0, &mut g), 0.0);
        // Planted but farther than ζ: not in contact.
        assert!(!in_contact(floor.height(above), true, 0.05));
        // 10 cm below, not planted: pushed up (−y), ten times harder than a planted foot.
        let below = DVec3::new(0.0, 1.6, 4.0);
        assert!(!in_contact(floor.height(below), false, 0.5));
        let mut g = DVec3::ZERO;
        let e = energy(below, &floor, false, 1.0, &mut g);
        assert!(e > 0.8 && g.y > 0.0, "{e} {g}");
    }
}
