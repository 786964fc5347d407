//! E_stature = λ (1/|A| Σ_{a∈A} ln h_a − ln H*)², h_n = s_n·H(β_n): the gauge of a scene without
//! depth. Everyone's size, their distances and the floor's height × one factor explain the same
//! picture; this prior sets that factor so that the adults in view (A, chosen from the heights
//! themselves by `fit::floor::adults`: at least 85 % of the tallest people's height) are on
//! average H* = 1.70 m tall. It acts on the group's mean only, so each person's size relative to
//! the others stays the floor's, and a child's height never comes from it. `h` in metres; the
//! weight is per person-frame (it must outweigh metre-valued terms summed over every frame).

use crate::fit::floor::{ADULT_STATURE_M, adults};

/// Value; adds dE/dh_n into `d_heights`.
pub fn energy(heights_m: &[f64], weight: f64, d_heights: &mut [f64]) -> f64 {
    let adult = adults(heights_m);
    let count = adult.iter().filter(|&&a| a).count();
    if count == 0 {
        return 0.0;
    }
    let mean: f64 =
        heights_m.iter().zip(&adult).filter(|(_, a)| **a).map(|(h, _)| h.ln()).sum::<f64>() / count as f64;
    let r = mean - ADULT_STATURE_M.ln();
    for ((h, a), d) in heights_m.iter().zip(&adult).zip(d_heights.iter_mut()) {
        if *a {
            *d += 2.0 * weight * r / (count as f64 * h);
        }
    }
    weight * r * r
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
        let e = energy(&[1.7 * 1.05, 1.7 / 1.05, 1.0], 1.0, &mut g);
        assert!(e < 1e-20 && g.iter().all(|d| d.abs() < 1e-12), "{e} {g:?}");
    }
}
