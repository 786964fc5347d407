//! E_slip = λ Σ ρ(‖V_t[i*] − V_{t−1}[i*]‖) over a person's consecutive frames in which the lowest
//! vertex i* of frame t is in contact with the scene (within ζ of it, as E_contact): a foot on
//! the ground does not move. ρ is the Charbonnier penalty of E_contact (smooth L1, ε = 1 cm), as
//! the reference's L1 norm but differentiable at rest. Metres.
//!
//! The reference (trap 8) pairs neighbouring entries of a shuffled mini-batch, i.e. random
//! frames; here t − 1 is the previous video frame, as the paper means, and only frames the person
//! has on both sides are paired. The reference also divides by the number of pairs in a batch;
//! here the term is a sum like the other per-frame terms.

use glam::DVec3;

use super::contact::EPSILON_M;
use super::{PairAt, PairGradient, PairTerm, Scope, Stage, Term};

/// Value for one pair; adds dE/dV_t[i*] into `d_now` and dE/dV_{t−1}[i*] into `d_before`.
pub fn energy(now: DVec3, before: DVec3, weight: f64, d_now: &mut DVec3, d_before: &mut DVec3) -> f64 {
    let d = now - before;
    let root = (d.length_squared() + EPSILON_M * EPSILON_M).sqrt();
    let g = d * (weight / root);
    *d_now += g;
    *d_before -= g;
    weight * (root - EPSILON_M)
}

/// The term in the fit's registry: pairs whose later body stands on the ground.
pub struct Slip;

impl Term for Slip {
    fn name(&self) -> &'static str {
        "slip"
    }
    fn default_weight(&self) -> f64 {
        0.01
    }
    fn stage(&self) -> Stage {
        Stage::EnergyTwo
    }
    fn scope(&self) -> Scope<'_> {
        Scope::Pair(self)
    }
    fn deviations(&self) -> &'static [&'static str] {
        &["E_slip pairs consecutive video frames (the reference pairs neighbours of a shuffled batch)"]
    }
}

impl PairTerm for Slip {
    fn add(&self, at: &PairAt<'_>, weight: f64, value: &mut f64, grad: &mut PairGradient<'_>) {
        let Some(footing) = at.footing_now.filter(|f| f.in_contact) else { return };
        let v = footing.vertex;
        *value +=
            energy(at.now.vertices[v], at.before.vertices[v], weight, &mut grad.now[v], &mut grad.before[v]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let now = DVec3::new(0.31, 1.58, 4.02);
        let before = DVec3::new(0.29, 1.6, 4.0);
        let (mut gn, mut gb) = (DVec3::ZERO, DVec3::ZERO);
        energy(now, before, 0.01, &mut gn, &mut gb);
        let e = |n, b| energy(n, b, 0.01, &mut DVec3::default(), &mut DVec3::default());
        let h = 1e-7;
        for a in 0..3 {
            let (mut p, mut m) = (now, now);
            p[a] += h;
            m[a] -= h;
            let numeric = (e(p, before) - e(m, before)) / (2.0 * h);
            assert!((gn[a] - numeric).abs() < 1e-9, "now {a}: {} vs {numeric}", gn[a]);
            let (mut p, mut m) = (before, before);
            p[a] += h;
            m[a] -= h;
            let numeric = (e(now, p) - e(now, m)) / (2.0 * h);
            assert!((gb[a] - numeric).abs() < 1e-9, "before {a}: {} vs {numeric}", gb[a]);
        }
    }

    #[test]
    fn a_still_foot_costs_nothing() {
        let p = DVec3::new(0.0, 1.6, 4.0);
        assert_eq!(energy(p, p, 1.0, &mut DVec3::default(), &mut DVec3::default()), 0.0);
        // A 5 cm slide costs about 4 cm (smooth L1).
        let e = energy(p + DVec3::X * 0.05, p, 1.0, &mut DVec3::default(), &mut DVec3::default());
        assert!((e - 0.041).abs() < 1e-3, "{e}");
    }
}
