//! E_scale = λ Σ_n (s_n − 1)² + (Σ_n (s_n − 1))², s_n = 1.1^{x_n}: each person's size stays near
//! the body model's, and the group's average is pinned to it — the metric scale of the scene comes
//! from the bodies (a person may still be small if another is large).

/// Value, and dE/dx_n added into `grad`.
pub fn energy(x: &[f64], individual_weight: f64, grad: &mut [f64]) -> f64 {
    let ln = 1.1f64.ln();
    let s: Vec<f64> = x.iter().map(|&v| 1.1f64.powf(v)).collect();
    let group: f64 = s.iter().map(|s| s - 1.0).sum();
    let mut value = group * group;
    for (si, g) in s.iter().zip(grad.iter_mut()) {
        value += individual_weight * (si - 1.0).powi(2);
        let ds = 2.0 * individual_weight * (si - 1.0) + 2.0 * group;
        *g += ds * si * ln;
    }
    value
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let x = [0.5, -2.0, 0.1];
        let mut g = [0.0; 3];
        energy(&x, 1e-4, &mut g);
        for i in 0..3 {
            let h = 1e-6;
            let (mut p, mut m) = (x, x);
            p[i] += h;
            m[i] -= h;
            let numeric = (energy(&p, 1e-4, &mut [0.0; 3]) - energy(&m, 1e-4, &mut [0.0; 3])) / (2.0 * h);
            assert!((g[i] - numeric).abs() < 1e-7, "{i}: {} vs {numeric}", g[i]);
        }
    }
}
