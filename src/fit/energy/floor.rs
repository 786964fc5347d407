//! E_floor = λ Σ_{t,n} ( [planted ∧ |h| < ζ] ρ(h) + κ [¬contact ∧ h < 0] ρ(h) ), h = n·v* + d: the lowest
//! vertex v* of a body along gravity, against the floor plane found from the people's feet
//! (`fit::floor`, caches without depth). A planted foot within ζ is pulled onto the plane from
//! either side alike (contact); any other body below the floor pays κ times more (penetration). ρ is
//! E_contact's Charbonnier penalty (smooth L1, ε = 1 cm), so both share their form with energy
//! II against the scene cloud; with depth, E_contact does this job against the cloud instead.
//! Metres.

use glam::DVec3;

use super::contact::EPSILON_M;
use crate::fit::scene::Plane;

/// How much more a body below the floor pays than a planted foot above it.
pub const PENETRATION_FACTOR: f64 = 10.0;

/// Value for one body; adds dE/dv* into `d_foot`. Returns `(value, in_contact)`, in contact when
/// planted and within `zeta_m` of the plane (the slip term keeps such feet still).
pub fn energy(
    foot: DVec3,
    floor: &Plane,
    planted: bool,
    zeta_m: f64,
    weight: f64,
    d_foot: &mut DVec3,
) -> (f64, bool) {
    let h = floor.height(foot);
    let contact = planted && h.abs() < zeta_m;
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
        return (0.0, false);
    }
    let root = (h * h + EPSILON_M * EPSILON_M).sqrt();
    *d_foot += floor.normal * (factor * weight * h / root);
    (factor * weight * (root - EPSILON_M), contact)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let floor = Plane { normal: DVec3::new(0.05, -0.95, -0.3).normalize(), offset: 2.0 };
        // Above (planted and not), below, far above.
        for (foot, planted) in [
            (DVec3::new(0.2, 1.6, 5.0), true),
            (DVec3::new(0.2, 1.6, 5.0), false),
            (DVec3::new(-0.3, 2.4, 4.0), false),
            (DVec3::new(0.0, 0.5, 3.0), true),
        ] {
            let mut g = DVec3::ZERO;
            energy(foot, &floor, planted, 0.5, 0.01, &mut g);
            for a in 0..3 {
                let h = 1e-7;
                let (mut p, mut m) = (foot, foot);
                p[a] += h;
                m[a] -= h;
                let e = |f| energy(f, &floor, planted, 0.5, 0.01, &mut DVec3::default()).0;
                let numeric = (e(p) - e(m)) / (2.0 * h);
                assert!((g[a] - numeric).abs() < 1e-8, "{a}: {} vs {numeric}", g[a]);
            }
        }
    }

    #[test]
    fn planted_feet_are_pulled_and_bodies_below_pushed_up() {
        let floor = Plane { normal: DVec3::NEG_Y, offset: 1.5 };
        // 10 cm above the floor (y = 1.4, camera y down), planted: pulled down (+y).
        let mut g = DVec3::ZERO;
        let (e, contact) = energy(DVec3::new(0.0, 1.4, 4.0), &floor, true, 0.5, 1.0, &mut g);
        assert!(contact && e > 0.08 && g.y < 0.0, "{e} {g}");
        // Not planted and above: free.
        let mut g = DVec3::ZERO;
        assert_eq!(energy(DVec3::new(0.0, 1.4, 4.0), &floor, false, 0.5, 1.0, &mut g), (0.0, false));
        // 10 cm below, not planted: pushed up (−y), ten times harder than a planted foot.
        let mut g = DVec3::ZERO;
        let (e, contact) = energy(DVec3::new(0.0, 1.6, 4.0), &floor, false, 0.5, 1.0, &mut g);
        assert!(!contact && e > 0.8 && g.y > 0.0, "{e} {g}");
    }
}
