//! E_stature = λ u², u = ln k*(h), h_n = s_n·H(β_n): the gauge of a scene without depth.
//! Everyone's size, their distances and the floor's height × one factor explain the same picture;
//! this prior sets that factor to k*, the one under which the adults in view (A, chosen from the
//! heights themselves by `fit::floor::adults`: the tallest k under an adults-and-children mixture)
//! are likeliest, each a woman or a man of their sex's mean stature (`fit::floor::stature_gauge`).
//! It acts on the group's size only (Σ_a ∂u/∂ln h_a = −1), so each person's size relative to the
//! others stays the floor's, and a child's height never comes from it. `h` in metres; the
//! weight is per person-frame (it must outweigh metre-valued terms summed over every frame).

use super::{GlobalAt, GlobalGradient, GlobalTerm, Scope, Term};
use crate::fit::floor::stature_gauge_log;
use crate::fit::optimize::{chain_scale, scale};

/// Value; adds dE/dh_n into `d_heights`. E = λ u², u = ln of the factor that would bring the
/// adults to their likeliest size (`fit::floor::stature_gauge_log`).
pub fn energy(heights_m: &[f64], weight: f64, d_heights: &mut [f64]) -> f64 {
    let Some((u, sensitivity)) = stature_gauge_log(heights_m) else {
        return 0.0;
    };
    for ((h, s), d) in heights_m.iter().zip(&sensitivity).zip(d_heights.iter_mut()) {
        if *s != 0.0 {
            *d += 2.0 * weight * u * s / h;
        }
    }
    weight * u * u
}

/// The term in the fit's registry: the gauge without depth, unless the user gave the camera's
/// height. With depth the same prior sets the scale by gauge moves instead
/// (`fit::optimize::gauge`), which this term's weight switches on and off. Weighted per
/// person-frame.
pub struct Stature;

impl Term for Stature {
    fn name(&self) -> &'static str {
        "stature"
    }
    fn default_weight(&self) -> f64 {
        1.0
    }
    fn scope(&self) -> Scope<'_> {
        Scope::Global(self)
    }
    fn deviations(&self) -> &'static [&'static str] {
        &[
            "without depth, E_stature sets the scene's metric scale from the adults' statures (each a woman or a man)",
            "with depth, gauge moves scale the whole scene to the adults' likeliest size, each a woman (1.63 m) or a man (1.76 m) (the paper leaves the scale to its terms)",
        ]
    }
}

impl GlobalTerm for Stature {
    fn add(&self, at: &GlobalAt<'_>, weight: f64, value: &mut f64, grad: &mut GlobalGradient<'_>) {
        let problem = at.problem;
        if problem.obs.depth.is_some() || problem.config.camera_height_m.is_some() {
            return;
        }
        let (layout, model) = (&problem.layout, problem.model);
        let people = problem.people.len();
        let shapes: Vec<(f64, Vec<f64>)> =
            (0..people).map(|n| model.height_with_gradient(&at.x[layout.betas(n)])).collect();
        let scales: Vec<f64> = (0..people).map(|n| scale(at.x[layout.scale(n)])).collect();
        let heights: Vec<f64> = shapes.iter().zip(&scales).map(|((h, _), s)| h * s).collect();
        let mut d_heights = vec![0.0; people];
        *value += energy(&heights, weight * problem.person_frames() as f64, &mut d_heights);
        for (n, ((_, d_shape), d)) in shapes.iter().zip(&d_heights).enumerate() {
            // h = s·H(β), s = 1.1^x: dh/dx = h ln 1.1.
            grad.x[layout.scale(n)] += chain_scale(*d, heights[n]);
            for (g, dh) in grad.x[layout.betas(n)].iter_mut().zip(d_shape) {
                *g += d * scales[n] * dh;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let heights = [1.8, 1.55, 1.1, 1.7];
        let mut g = [0.0; 4];
        energy(&heights, 2.0, &mut g);
        for i in 0..4 {
            let (mut p, mut m) = (heights, heights);
            p[i] += 1e-6;
            m[i] -= 1e-6;
            let numeric = (energy(&p, 2.0, &mut [0.0; 4]) - energy(&m, 2.0, &mut [0.0; 4])) / 2e-6;
            assert!((g[i] - numeric).abs() < 1e-7, "{i}: {} vs {numeric}", g[i]);
        }
        assert_eq!(g[2], 0.0, "the child is not an adult");
    }

    #[test]
    fn adults_at_the_prior_cost_nothing() {
        let mut g = [0.0; 3];
        let e = energy(&[1.76, 1.63, 1.0], 1.0, &mut g);
        assert!(e < 1e-20 && g.iter().all(|d| d.abs() < 1e-12), "{e} {g:?}");
    }
}
