//! E_shape = ½ λ F ‖β‖²: a N(0, I) prior on the shape coefficients, for a regressor whose β are
//! in another shape space than the body model's (then the fit starts from the mean shape and the
//! L1 prior of E_smpl on β is off). F, the person's frame count, weights it as the per-frame
//! terms add up. Unitless (β is in standard deviations).

use super::{PersonAt, PersonTerm, Scope, Term};

/// Value of ½ λ ‖β‖², and λ β added into `grad`.
pub fn energy(betas: &[f64], weight: f64, grad: &mut [f64]) -> f64 {
    let mut value = 0.0;
    for (b, g) in betas.iter().zip(grad.iter_mut()) {
        value += 0.5 * weight * b * b;
        *g += weight * b;
    }
    value
}

/// The term in the fit's registry.
pub struct ShapePrior;

impl Term for ShapePrior {
    fn name(&self) -> &'static str {
        "shape"
    }
    fn default_weight(&self) -> f64 {
        0.002
    }
    fn scope(&self) -> Scope<'_> {
        Scope::Person(self)
    }
    fn deviations(&self) -> &'static [&'static str] {
        &[
            "a regressor whose β are not in the body model's shape space: a N(0, I) prior on β instead of the L1 prior towards the regressor's",
        ]
    }
}

impl PersonTerm for ShapePrior {
    fn add(&self, at: &PersonAt<'_>, weight: f64, value: &mut f64, grad: &mut [f64]) {
        if at.problem.use_betas {
            return;
        }
        let b = at.problem.layout.betas(at.person);
        let frames = at.problem.people[at.person].frames.len() as f64;
        *value += energy(&at.x[b.clone()], weight * frames, &mut grad[b]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let betas = [0.4, -1.2, 0.0, 2.5];
        let mut grad = [0.0; 4];
        energy(&betas, 0.3, &mut grad);
        for j in 0..betas.len() {
            let h = 1e-6;
            let (mut up, mut down) = (betas, betas);
            up[j] += h;
            down[j] -= h;
            let numeric = (energy(&up, 0.3, &mut [0.0; 4]) - energy(&down, 0.3, &mut [0.0; 4])) / (2.0 * h);
            assert!((numeric - grad[j]).abs() < 1e-6, "β{j}: {numeric} vs {}", grad[j]);
        }
    }
}
