//! E_range = λ Σ_t (ln z_near,t − ln z_near,t−1)² + (ln z_far,t − ln z_far,t−1)²: the depth range
//! that turns each frame's disparity into metres changes slowly.
//!
//! Not in the paper, whose ranges are free per frame (trap 2 of the reference report). With a
//! static camera the nearest and farthest things in view are mostly the same scene points in
//! every frame, so the true range hardly changes; free per-frame ranges are constrained only by
//! the few people in view and wander far from it where they extrapolate — to the floor at the
//! bottom of the picture and the far wall — which is where the scene cloud, and the contact term
//! with it, is built. Log-depths keep the term unitless. `--disable range` returns to the paper.

use super::{GlobalAt, GlobalGradient, GlobalTerm, Scope, Term};

/// Value; adds dE/dz_near,t and dE/dz_far,t into `grad`.
pub fn energy(ranges: &[(f64, f64)], weight: f64, grad: &mut [(f64, f64)]) -> f64 {
    let mut value = 0.0;
    for t in 1..ranges.len() {
        let ((n0, f0), (n1, f1)) = (ranges[t - 1], ranges[t]);
        let (dn, df) = ((n1 / n0).ln(), (f1 / f0).ln());
        value += weight * (dn * dn + df * df);
        grad[t].0 += 2.0 * weight * dn / n1;
        grad[t - 1].0 -= 2.0 * weight * dn / n0;
        grad[t].1 += 2.0 * weight * df / f1;
        grad[t - 1].1 -= 2.0 * weight * df / f0;
    }
    value
}

/// The term in the fit's registry: only with depth (without it the ranges turn nothing into
/// metres).
pub struct Range;

impl Term for Range {
    fn name(&self) -> &'static str {
        "range"
    }
    fn default_weight(&self) -> f64 {
        1.0
    }
    fn scope(&self) -> Scope<'_> {
        Scope::Global(self)
    }
    fn deviations(&self) -> &'static [&'static str] {
        &[
            "E_range: an added smoothness prior on the per-frame depth ranges (log z_near, log z_far); --disable range removes it",
        ]
    }
}

impl GlobalTerm for Range {
    fn add(&self, at: &GlobalAt<'_>, weight: f64, value: &mut f64, grad: &mut GlobalGradient<'_>) {
        if at.problem.obs.depth.is_some() {
            *value += energy(at.ranges, weight, grad.ranges);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let ranges = vec![(1.5, 9.0), (1.7, 8.0), (1.6, 12.0)];
        let mut g = vec![(0.0, 0.0); 3];
        energy(&ranges, 0.5, &mut g);
        let e = |r: &[(f64, f64)]| energy(r, 0.5, &mut [(0.0, 0.0); 3]);
        let h = 1e-7;
        for t in 0..3 {
            for far in [false, true] {
                let (mut p, mut m) = (ranges.clone(), ranges.clone());
                if far {
                    p[t].1 += h;
                    m[t].1 -= h;
                } else {
                    p[t].0 += h;
                    m[t].0 -= h;
                }
                let numeric = (e(&p) - e(&m)) / (2.0 * h);
                let analytic = if far { g[t].1 } else { g[t].0 };
                assert!((analytic - numeric).abs() < 1e-6, "{t} far={far}: {analytic} vs {numeric}");
            }
        }
    }

    #[test]
    fn a_constant_range_costs_nothing() {
        let ranges = vec![(2.0, 10.0); 5];
        assert_eq!(energy(&ranges, 1.0, &mut [(0.0, 0.0); 5]), 0.0);
    }
}
