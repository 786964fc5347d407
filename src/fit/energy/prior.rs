//! E_smpl = λ (Σ ‖θ − θ̂‖₁ + ‖β − β̂‖₁): stay near the regressor's pose (frames where a body was
//! matched, not filled) and the person's average shape. An L1 penalty, as the reference.

use super::{PersonAt, PersonTerm, Scope, Term};

/// Value of λ·Σ|x − x̂|, and λ·sign(x − x̂) added into `grad`.
pub fn l1(x: &[f64], target: &[f64], weight: f64, grad: &mut [f64]) -> f64 {
    let mut value = 0.0;
    for ((v, t), g) in x.iter().zip(target).zip(grad.iter_mut()) {
        let d = v - t;
        value += weight * d.abs();
        *g += weight
            * if d > 0.0 {
                1.0
            } else if d < 0.0 {
                -1.0
            } else {
                0.0
            };
    }
    value
}

/// The term in the fit's registry: the pose prior on frames where a body was matched, and the
/// shape prior when the regressor's β are in the body model's space (else [`super::shape`]).
pub struct SmplPrior;

impl Term for SmplPrior {
    fn name(&self) -> &'static str {
        "smpl"
    }
    fn default_weight(&self) -> f64 {
        0.002
    }
    fn scope(&self) -> Scope<'_> {
        Scope::Person(self)
    }
}

impl PersonTerm for SmplPrior {
    fn add(&self, at: &PersonAt<'_>, weight: f64, value: &mut f64, grad: &mut [f64]) {
        let (layout, n) = (&at.problem.layout, at.person);
        let p = &at.problem.people[n];
        for i in 0..p.frames.len() {
            if p.matched[i] {
                let pose = layout.pose(n, i);
                *value += l1(&at.x[pose.clone()], &p.pose_hat[i], weight, &mut grad[pose]);
            }
        }
        if at.problem.use_betas {
            let b = layout.betas(n);
            // β is one per person: weighted by the person's frames, as the pose terms add up.
            *value += l1(&at.x[b.clone()], &p.betas_hat, weight * p.frames.len() as f64, &mut grad[b]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences_away_from_the_kink() {
        let x = [0.3, -0.2, 1.5];
        let t = [0.1, 0.4, 1.5 + 1e-3];
        let mut g = [0.0; 3];
        let v = l1(&x, &t, 2.0, &mut g);
        assert!((v - 2.0 * (0.2 + 0.6 + 1e-3)).abs() < 1e-12);
        for i in 0..3 {
            let h = 1e-7;
            let mut p = x;
            p[i] += h;
            let numeric = (l1(&p, &t, 2.0, &mut [0.0; 3]) - v) / h;
            assert!((g[i] - numeric).abs() < 1e-5);
        }
    }
}
