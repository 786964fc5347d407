//! E_temporal = λ · (V_ref / V) Σ_v ‖(V_t[v] − V_{t−1}[v]) − Δ̄_t[v]‖² over a person's consecutive
//! frames, where Δ̄_t = V̄_t − V̄_{t−1} is the velocity of a 1€-filtered copy V̄ of the vertices:
//! the bodies move as smoothly as their filtered motion, without being pulled back to the lagging
//! filtered positions (a velocity match, as the reference; metres² per frame²).
//!
//! The fit poses a decimated subset of V vertices rather than SMPL's V_ref = 6890; the factor
//! V_ref / V keeps the paper's weight meaning what it means over SMPL's full mesh. The targets
//! are refreshed every few iterations by the optimiser (with a constant time step and a
//! forward-backward filter, unlike the reference's growing step and causal pass — see
//! `crate::filter`).

use super::{PairAt, PairGradient, PairTerm, Scope, Stage, Term};
use glam::DVec3;

/// SMPL's vertex count, the reference for the term's weight.
pub const REFERENCE_VERTICES: f64 = 6890.0;

/// Value for one pair of frames; `target` is Δ̄_t, [V] × 3 flattened, metres. Adds the gradients
/// into `d_now` (frame t) and `d_before` (frame t − 1).
pub fn energy(
    now: &[DVec3],
    before: &[DVec3],
    target: &[f32],
    weight: f64,
    d_now: &mut [DVec3],
    d_before: &mut [DVec3],
) -> f64 {
    debug_assert_eq!(target.len(), 3 * now.len());
    let w = weight * REFERENCE_VERTICES / now.len().max(1) as f64;
    let mut value = 0.0;
    for (v, (n, b)) in now.iter().zip(before).enumerate() {
        let t =
            DVec3::new(f64::from(target[3 * v]), f64::from(target[3 * v + 1]), f64::from(target[3 * v + 2]));
        let r = *n - *b - t;
        value += r.length_squared();
        let g = r * (2.0 * w);
        d_now[v] += g;
        d_before[v] -= g;
    }
    w * value
}

/// The term in the fit's registry, over the problem's temporal subset of vertices. Its gradient
/// moves only the pose: a person's size and shape are constant over time, so velocities say
/// nothing about them, and with the targets held between refreshes the term would pin them
/// (measured on the family scene: the child stayed 28 % too tall instead of 7 %); the
/// translations' smoothness is E_speed's and E_slip's.
pub struct Temporal;

impl Term for Temporal {
    fn name(&self) -> &'static str {
        "temporal"
    }
    fn default_weight(&self) -> f64 {
        0.002
    }
    fn stage(&self) -> Stage {
        Stage::Temporal
    }
    fn scope(&self) -> Scope<'_> {
        Scope::Pair(self)
    }
    fn deviations(&self) -> &'static [&'static str] {
        &[
            "1€ filters use a constant time step and run forward and backward (the reference's step grows)",
            "E_temporal moves the pose (global orientation included), not shape, scale or translation; over every 8th vertex of the render mesh",
        ]
    }
}

impl PairTerm for Temporal {
    fn add(&self, at: &PairAt<'_>, weight: f64, value: &mut f64, grad: &mut PairGradient<'_>) {
        let Some(targets) = at.state.targets else { return };
        let subset = &at.problem.subset.temporal;
        let floats = subset.len() * 3;
        let pick = |body: &crate::body::PosedBody| -> Vec<DVec3> {
            subset.iter().map(|&v| body.vertices[v]).collect()
        };
        *value += energy(
            &pick(at.now),
            &pick(at.before),
            &targets[at.person][at.index * floats..(at.index + 1) * floats],
            weight,
            grad.pose_only_now,
            grad.pose_only_before,
        );
    }

    fn pose_only(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let now = vec![DVec3::new(0.1, 1.0, 4.0), DVec3::new(0.3, 0.2, 4.2)];
        let before = vec![DVec3::new(0.12, 1.01, 3.98), DVec3::new(0.28, 0.21, 4.15)];
        let target = [0.01f32, -0.02, 0.03, -0.01, 0.0, 0.02];
        let (mut gn, mut gb) = (vec![DVec3::ZERO; 2], vec![DVec3::ZERO; 2]);
        energy(&now, &before, &target, 0.002, &mut gn, &mut gb);
        let e = |n: &[DVec3], b: &[DVec3]| {
            energy(n, b, &target, 0.002, &mut [DVec3::ZERO; 2], &mut [DVec3::ZERO; 2])
        };
        let h = 1e-7;
        for v in 0..2 {
            for a in 0..3 {
                let (mut p, mut m) = (now.clone(), now.clone());
                p[v][a] += h;
                m[v][a] -= h;
                let numeric = (e(&p, &before) - e(&m, &before)) / (2.0 * h);
                assert!((gn[v][a] - numeric).abs() < 1e-8, "now {v}.{a}: {} vs {numeric}", gn[v][a]);
                let (mut p, mut m) = (before.clone(), before.clone());
                p[v][a] += h;
                m[v][a] -= h;
                let numeric = (e(&now, &p) - e(&now, &m)) / (2.0 * h);
                assert!((gb[v][a] - numeric).abs() < 1e-8, "before {v}.{a}: {} vs {numeric}", gb[v][a]);
            }
        }
    }

    #[test]
    fn moving_with_the_target_costs_nothing() {
        let before = vec![DVec3::new(0.1, 1.0, 4.0); 3];
        let step = DVec3::new(0.02, 0.0, -0.01);
        let now: Vec<DVec3> = before.iter().map(|b| *b + step).collect();
        let target: Vec<f32> = (0..3).flat_map(|_| [0.02f32, 0.0, -0.01]).collect();
        let e = energy(&now, &before, &target, 1.0, &mut [DVec3::ZERO; 3], &mut [DVec3::ZERO; 3]);
        assert!(e < 1e-12, "{e}");
    }
}
