//! E_smpl = λ (Σ ‖θ − θ̂‖₁ + ‖β − β̂‖₁): stay near the regressor's pose (frames where a body was
//! matched, not filled) and the person's average shape. An L1 penalty, as the reference.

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
