//! Axis-angle rotations (Rodrigues) and their derivatives.
//!
//! R(r) = I + A(φ)·K + B(φ)·K², with φ = |r|, K = [r]× (the cross-product matrix of r),
//! A = sin φ / φ and B = (1 − cos φ) / φ². Written this way R is smooth in r everywhere, including
//! at r = 0 (where A → 1, B → 1/2) and at φ = π, so no axis has to be normalised. The derivative is
//!
//! ∂R/∂r_i = (A'/φ)·r_i·K + A·E_i + (B'/φ)·r_i·K² + B·(E_i·K + K·E_i),   E_i = [e_i]×,
//!
//! where A'/φ and B'/φ are evaluated by their Taylor series below a small angle, where the closed
//! forms lose all precision to cancellation.

use glam::{DMat3, DVec3};

/// Below this angle the coefficients come from their Taylor series (error < φ⁶/5040 ≈ 2e-22).
const SERIES_BELOW: f64 = 1e-3;

/// [v]×: the matrix with [v]× · w = v × w.
pub fn skew(v: DVec3) -> DMat3 {
    DMat3::from_cols(DVec3::new(0.0, v.z, -v.y), DVec3::new(-v.z, 0.0, v.x), DVec3::new(v.y, -v.x, 0.0))
}

/// A(φ), B(φ), A'(φ)/φ, B'(φ)/φ.
fn coefficients(phi: f64) -> (f64, f64, f64, f64) {
    let p2 = phi * phi;
    if phi < SERIES_BELOW {
        let a = 1.0 - p2 / 6.0 + p2 * p2 / 120.0;
        let b = 0.5 - p2 / 24.0 + p2 * p2 / 720.0;
        let da = -1.0 / 3.0 + p2 / 30.0 - p2 * p2 / 840.0;
        let db = -1.0 / 12.0 + p2 / 180.0 - p2 * p2 / 6720.0;
        (a, b, da, db)
    } else {
        let (s, c) = phi.sin_cos();
        let a = s / phi;
        let b = (1.0 - c) / p2;
        let da = (c - a) / p2;
        let db = (a - 2.0 * b) / p2;
        (a, b, da, db)
    }
}

/// The rotation matrix of the axis-angle vector `r` (radians).
pub fn rodrigues(r: DVec3) -> DMat3 {
    let (a, b, _, _) = coefficients(r.length());
    let k = skew(r);
    DMat3::IDENTITY + k * a + (k * k) * b
}

/// The rotation matrix and its derivatives with respect to r.x, r.y, r.z.
pub fn rodrigues_with_jacobian(r: DVec3) -> (DMat3, [DMat3; 3]) {
    let (a, b, da, db) = coefficients(r.length());
    let k = skew(r);
    let k2 = k * k;
    let rotation = DMat3::IDENTITY + k * a + k2 * b;
    let jacobian = std::array::from_fn(|i| {
        let e = skew(DVec3::AXES[i]);
        let ri = r[i];
        k * (da * ri) + e * a + k2 * (db * ri) + (e * k + k * e) * b
    });
    (rotation, jacobian)
}

/// The Frobenius inner product Σ_ab X_ab · Y_ab.
pub fn frobenius(x: &DMat3, y: &DMat3) -> f64 {
    x.x_axis.dot(y.x_axis) + x.y_axis.dot(y.y_axis) + x.z_axis.dot(y.z_axis)
}

/// The outer product a · bᵀ.
pub fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// The axis-angle vector of a rotation matrix (angle in [0, π]).
pub fn axis_angle(m: &DMat3) -> DVec3 {
    let cos = ((m.x_axis.x + m.y_axis.y + m.z_axis.z - 1.0) * 0.5).clamp(-1.0, 1.0);
    // The antisymmetric part gives sin φ · axis; atan2 keeps full precision near 0 and π, where
    // acos alone would lose half the digits.
    let w = DVec3::new(m.y_axis.z - m.z_axis.y, m.z_axis.x - m.x_axis.z, m.x_axis.y - m.y_axis.x) * 0.5;
    let angle = w.length().atan2(cos);
    if angle < 1e-6 {
        return w;
    }
    if std::f64::consts::PI - angle > 1e-4 {
        return w * (angle / angle.sin());
    }
    // Near π the antisymmetric part vanishes: take the axis from the symmetric part, R + I = 2·a·aᵀ
    // (up to sin terms), using its largest column, and the sign from w.
    let s = (*m + DMat3::IDENTITY) * 0.5;
    let cols = [s.x_axis, s.y_axis, s.z_axis];
    let best = (0..3).max_by(|&i, &j| cols[i][i].total_cmp(&cols[j][j])).unwrap_or(0);
    let mut axis = cols[best].normalize_or_zero();
    if axis.dot(w) < 0.0 {
        axis = -axis;
    }
    axis * angle
}

#[cfg(test)]
mod tests {
    use super::*;

    fn max_abs_diff(a: &DMat3, b: &DMat3) -> f64 {
        (0..3).flat_map(|c| (0..3).map(move |r| (a.col(c)[r] - b.col(c)[r]).abs())).fold(0.0, f64::max)
    }

    #[test]
    fn matches_the_axis_angle_closed_form() {
        let r = DVec3::new(0.3, -1.1, 0.7);
        let m = rodrigues(r);
        let reference = DMat3::from_axis_angle(r.normalize(), r.length());
        assert!(max_abs_diff(&m, &reference) < 1e-14);
        assert!(max_abs_diff(&rodrigues(DVec3::ZERO), &DMat3::IDENTITY) == 0.0);
    }

    #[test]
    fn small_and_large_angle_paths_agree_at_the_switch() {
        let axis = DVec3::new(1.0, 2.0, -0.5).normalize();
        let below = rodrigues_with_jacobian(axis * (SERIES_BELOW * (1.0 - 1e-9)));
        let above = rodrigues_with_jacobian(axis * (SERIES_BELOW * (1.0 + 1e-9)));
        assert!(max_abs_diff(&below.0, &above.0) < 1e-11);
        for i in 0..3 {
            assert!(max_abs_diff(&below.1[i], &above.1[i]) < 1e-11, "{i}");
        }
    }

    #[test]
    fn jacobian_matches_finite_differences_at_zero_small_generic_and_pi() {
        let axis = DVec3::new(0.2, -0.9, 0.4).normalize();
        for r in [
            DVec3::ZERO,
            axis * 1e-9,
            axis * 2e-4,
            axis * 1.3,
            axis * (std::f64::consts::PI - 1e-6),
            axis * std::f64::consts::PI,
        ] {
            let (_, jac) = rodrigues_with_jacobian(r);
            for i in 0..3 {
                let h = 1e-6;
                let mut plus = r;
                plus[i] += h;
                let mut minus = r;
                minus[i] -= h;
                let fd = (rodrigues(plus) - rodrigues(minus)) * (0.5 / h);
                assert!(max_abs_diff(&fd, &jac[i]) < 1e-8, "r = {r:?}, i = {i}");
            }
        }
    }

    #[test]
    fn axis_angle_inverts_rodrigues() {
        for r in [
            DVec3::new(0.1, 0.2, 0.3),
            DVec3::new(1e-8, 0.0, 0.0),
            DVec3::new(0.0, 0.0, 3.1),
            DVec3::new(std::f64::consts::PI - 1e-7, 0.0, 0.0),
            DVec3::new(0.0, -2.0, 1.0),
        ] {
            let back = axis_angle(&rodrigues(r));
            assert!(max_abs_diff(&rodrigues(back), &rodrigues(r)) < 1e-9, "{r:?} -> {back:?}");
        }
    }
}
