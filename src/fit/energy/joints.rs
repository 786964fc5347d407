//! E_joints = λ Σ_j w_j ‖(π(P_j) − x_j) ⊘ (W, H)‖²: projected COCO-17 joints against the tracked
//! 2D keypoints, coordinates normalised by the image size, w_j = 1 for keypoints at least as
//! confident as the threshold (binary, as the reference), else 0. Units: squared image fractions.

use glam::DVec3;

use super::{FrameAt, FrameGradient, PersonFrameTerm, Scope, Term};
use crate::video::Intrinsics;

/// The term's value for one person-frame, and dE/dP_j added into `d_points`. `(w, h)`: the
/// image's size in pixels (not 2·(cx, cy): the principal point need not be its centre).
pub fn energy(
    points: &[DVec3],
    keypoints: &[[f32; 3]],
    min_confidence: f32,
    k: &Intrinsics,
    (w, h): (f64, f64),
    weight: f64,
    d_points: &mut [DVec3],
) -> f64 {
    let mut value = 0.0;
    for ((p, kp), d) in points.iter().zip(keypoints).zip(d_points.iter_mut()) {
        if kp[2] < min_confidence || p.z <= 1e-3 {
            continue;
        }
        let ru = (k.fx * p.x / p.z + k.cx - f64::from(kp[0])) / w;
        let rv = (k.fy * p.y / p.z + k.cy - f64::from(kp[1])) / h;
        value += weight * (ru * ru + rv * rv);
        // d(ru)/dP = fx/w · (1/z, 0, −x/z²); likewise for rv.
        let du = DVec3::new(k.fx / p.z, 0.0, -k.fx * p.x / (p.z * p.z)) / w;
        let dv = DVec3::new(0.0, k.fy / p.z, -k.fy * p.y / (p.z * p.z)) / h;
        *d += (du * ru + dv * rv) * (2.0 * weight);
    }
    value
}

/// The term in the fit's registry.
pub struct Joints;

impl Term for Joints {
    fn name(&self) -> &'static str {
        "joints"
    }
    fn default_weight(&self) -> f64 {
        1.0
    }
    fn scope(&self) -> Scope<'_> {
        Scope::PersonFrame(self)
    }
}

impl PersonFrameTerm for Joints {
    fn add(&self, at: &FrameAt<'_>, weight: f64, value: &mut f64, grad: &mut FrameGradient<'_>) {
        let problem = at.problem;
        let subset = &problem.subset;
        let body = at.body;
        let support: Vec<DVec3> = subset.support.iter().map(|&s| body.vertices[s]).collect();
        let points = problem.coco.evaluate(&body.joints, &support);
        let mut d_points = vec![DVec3::ZERO; points.len()];
        *value += energy(
            &points,
            &problem.people[at.person].keypoints[at.index],
            problem.config.min_confidence,
            problem.k,
            problem.image_size,
            weight,
            &mut d_points,
        );
        let mut d_support = vec![DVec3::ZERO; support.len()];
        problem.coco.backward(&d_points, grad.joints, &mut d_support);
        for (&s, d) in subset.support.iter().zip(&d_support) {
            grad.vertices[s] += *d;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let k = Intrinsics { fx: 300.0, fy: 310.0, cx: 160.0, cy: 90.0 };
        let points: Vec<DVec3> = (0..17)
            .map(|i| DVec3::new(0.1 * (i as f64).sin(), 0.05 * i as f64 - 0.4, 3.0 + 0.01 * i as f64))
            .collect();
        let keypoints: Vec<[f32; 3]> = (0..17)
            .map(|i| [150.0 + i as f32, 80.0 + 3.0 * i as f32, if i % 4 == 0 { 0.2 } else { 0.9 }])
            .collect();
        let mut grad = vec![DVec3::ZERO; 17];
        energy(&points, &keypoints, 0.5, &k, (320.0, 180.0), 1.0, &mut grad);
        for j in 0..17 {
            for a in 0..3 {
                let h = 1e-6;
                let at = |d: f64| {
                    let mut p = points.clone();
                    p[j][a] += d;
                    energy(&p, &keypoints, 0.5, &k, (320.0, 180.0), 1.0, &mut [DVec3::ZERO; 17])
                };
                let numeric = (at(h) - at(-h)) / (2.0 * h);
                assert!(
                    (grad[j][a] - numeric).abs() < 1e-7,
                    "joint {j} axis {a}: {} vs {numeric}",
                    grad[j][a]
                );
            }
        }
        assert_eq!(grad[0], DVec3::ZERO, "unconfident keypoints do not count");
    }

    #[test]
    fn an_off_centre_principal_point_does_not_change_the_normalisation() {
        // A 640 × 360 image whose principal point is off its centre (cx = 250, cy = 200): the
        // residuals are fractions of the image's size, not of 2·(cx, cy).
        let k = Intrinsics { fx: 500.0, fy: 500.0, cx: 250.0, cy: 200.0 };
        let point = DVec3::new(0.2, -0.1, 4.0);
        let (u, v) = (k.fx * 0.2 / 4.0 + k.cx, k.fy * -0.1 / 4.0 + k.cy);
        let keypoints = [[(u + 32.0) as f32, (v - 18.0) as f32, 1.0]];
        let value = energy(&[point], &keypoints, 0.5, &k, (640.0, 360.0), 1.0, &mut [DVec3::ZERO]);
        let expected = (32.0f64 / 640.0).powi(2) + (18.0f64 / 360.0).powi(2);
        assert!((value - expected).abs() < 1e-9, "{value} vs {expected}");
    }
}
