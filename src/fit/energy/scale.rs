//! E_scale = λ Σ_n (s_n − 1)² + (s̃ − 1)², s_n = 1.1^{x_n}, s̃ the median of the s_n: each
//! person's size stays near the body model's, and the group's typical size is pinned to it —
//! the metric scale of the scene comes from the bodies.
//!
//! The paper pins the group's *sum* Σ_n (s_n − 1) instead. With a regressor that sizes adults
//! well and children like adults (as most do), that sum makes every adult pay for the child's
//! correction: in a family of two adults and a child whose scale should be 0.7, the adults grow
//! by 10–15 %. The median is the same constraint for one or two people and ignores the minority
//! that the regressor got wrong for three or more.
//!
//! Without depth the pin is a second gauge beside E_stature ("the median person is the body
//! model's size"), and it is kept on purpose though it costs the crowds: there the median person
//! is the 14-year-old, whom it inflates by 3 %, and as the children walk near the camera and the
//! adults far, the people come out compressed in depth and the floor refitted from them tilts
//! (crowd seed 6: camera +5.9 %, +3.8 % with the term off). Off, family seed 1 collapses
//! (everyone 9–14 % small): its tall man and short woman are a near tie in E_stature's
//! adults-or-children mixture, the start already sizes the woman small, and only the pin brings
//! her back (issue #13's note of 2026-12-21). Evidence of age from the body's proportions would let
//! both go.

use super::{GlobalAt, GlobalGradient, GlobalTerm, Scope, Term};

/// Value, and dE/dx_n added into `grad`.
pub fn energy(x: &[f64], individual_weight: f64, grad: &mut [f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    let ln = 1.1f64.ln();
    let s: Vec<f64> = x.iter().map(|&v| 1.1f64.powf(v)).collect();
    let mut order: Vec<usize> = (0..s.len()).collect();
    order.sort_by(|&a, &b| s[a].total_cmp(&s[b]).then(a.cmp(&b)));
    // The median and the people it is made of (one, or the two middle ones, each weighing ½).
    let middle: Vec<usize> = if s.len() % 2 == 1 {
        vec![order[s.len() / 2]]
    } else {
        vec![order[s.len() / 2 - 1], order[s.len() / 2]]
    };
    let share = 1.0 / middle.len() as f64;
    let median: f64 = middle.iter().map(|&n| s[n] * share).sum();
    let mut value = (median - 1.0).powi(2);
    for (n, (si, g)) in s.iter().zip(grad.iter_mut()).enumerate() {
        value += individual_weight * (si - 1.0).powi(2);
        let mut ds = 2.0 * individual_weight * (si - 1.0);
        if middle.contains(&n) {
            ds += 2.0 * (median - 1.0) * share;
        }
        *g += ds * si * ln;
    }
    value
}

/// The term in the fit's registry, over every person's scale variable.
pub struct Scale;

impl Term for Scale {
    fn name(&self) -> &'static str {
        "scale"
    }
    fn default_weight(&self) -> f64 {
        1e-4
    }
    fn scope(&self) -> Scope<'_> {
        Scope::Global(self)
    }
    fn deviations(&self) -> &'static [&'static str] {
        &[
            "E_scale pins the median person's scale, not the sum of deviations (a child does not inflate the adults)",
        ]
    }
}

impl GlobalTerm for Scale {
    fn add(&self, at: &GlobalAt<'_>, weight: f64, value: &mut f64, grad: &mut GlobalGradient<'_>) {
        let layout = &at.problem.layout;
        let people = at.problem.people.len();
        let scales: Vec<f64> = (0..people).map(|n| at.x[layout.scale(n)]).collect();
        let mut d_scales = vec![0.0; people];
        *value += energy(&scales, weight, &mut d_scales);
        for (n, g) in d_scales.iter().enumerate() {
            grad.x[layout.scale(n)] += g;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        for x in [vec![0.5, -2.0, 0.1], vec![0.5, -2.0, 0.1, 1.5], vec![-0.7]] {
            let mut g = vec![0.0; x.len()];
            energy(&x, 1e-4, &mut g);
            for i in 0..x.len() {
                let h = 1e-6;
                let (mut p, mut m) = (x.clone(), x.clone());
                p[i] += h;
                m[i] -= h;
                let e = |v: &[f64]| energy(v, 1e-4, &mut vec![0.0; v.len()]);
                let numeric = (e(&p) - e(&m)) / (2.0 * h);
                assert!((g[i] - numeric).abs() < 1e-7, "{x:?} {i}: {} vs {numeric}", g[i]);
            }
        }
    }

    #[test]
    fn a_small_person_does_not_pull_the_others_up() {
        // Two adults at scale 1 and a child at 0.7: only the child's individual term costs.
        let child = 0.7f64.ln() / 1.1f64.ln();
        let mut g = [0.0; 3];
        let e = energy(&[0.0, 0.0, child], 1e-4, &mut g);
        assert!((e - 1e-4 * 0.09).abs() < 1e-12, "{e}");
        assert_eq!(g[0], 0.0);
        // With the paper's sum the same family would cost 0.09 and push the adults up.
        // Everyone twice as large: the group term pulls them back. (This once asserted "all
        // d > 0 or three of three d > 0", one condition twice, which the individual terms meet
        // with no group term at all.) Alone, the group term costs (2 − 1)² and shrinking
        // everyone together (the sum of the gradient) lowers it at 2·(s̃ − 1)·s̃·ln 1.1.
        let two = 2f64.ln() / 1.1f64.ln();
        let mut g = [0.0; 3];
        let e = energy(&[two, two, two], 0.0, &mut g);
        assert!((e - 1.0).abs() < 1e-9, "{e}");
        let pull: f64 = g.iter().sum();
        assert!((pull - 2.0 * 2.0 * 1.1f64.ln()).abs() < 1e-9, "{g:?}");
        // With the individual terms every person is pulled down too.
        let mut g = [0.0; 3];
        let e = energy(&[two, two, two], 1e-4, &mut g);
        assert!((e - (1.0 + 3e-4)).abs() < 1e-9, "{e}");
        assert!(g.iter().all(|&d| d > 0.0), "{g:?}");
    }
}
