//! E_joints = λ Σ_j w_j ρ(‖(π(P_j) − x_j) ⊘ (W, H)‖²): projected COCO-17 joints against the
//! tracked 2D keypoints, coordinates normalised by the image size, w_j = 1 for keypoints at least
//! as confident as the threshold (binary, as the reference), else 0. Units: squared image
//! fractions.
//!
//! **Robust loss.** ρ is Geman-McClure, ρ(r²) = r² σ² / (σ² + r²): the reference's square for
//! errors well under σ, bounded by σ² beyond, so a keypoint placed confidently on the wrong limb
//! or on a passer-by (a swap, an outlier) pulls on the body with a force that fades as it is
//! further off instead of growing. σ is [`ROBUST_SCALE`] of the person's size in the image
//! ([`person_sizes`]: their keypoints' box, steadied over a second), so the same error of a limb
//! means the same on a child far away and an adult near the camera; in the term's normalised
//! units σ² = (σ_px/W)²/2 + (σ_px/H)²/2, exact for an error split evenly between the axes.
//! `None` is the reference's plain square.
//!
//! **Off by default** (`--robust-2d` on `mocap VIDEO` and `mocap fit`, the `robust-2d` variant of
//! `mocap bench fit`), because that is what the measurements say (2026-12-21, README "Robust 2D
//! term"): with a fifth of the keypoints placed wrong it fits the poses better on every scene tried
//! (MPJPE 84 against 87 mm on family 4–5, 74 against 84 on crowd 4–5), but on the default scenes
//! (2 % detector-like noise, no outliers) and on the hard scenes' held-out seeds (5 % outliers) it
//! does not beat the square (held out: MRPE 849 against 760 mm).

use glam::DVec3;

use super::{FrameAt, FrameGradient, PersonFrameTerm, Scope, Term};
use crate::body::JointSet;
use crate::fit::optimize::Problem;
use crate::video::Intrinsics;

/// σ of the robust loss as a fraction of the person's size in the image, a few times the error
/// of a well-seen joint (a few percent of the body: its weight dρ/dr² stays above 0.9 under 4 %),
/// so the inliers keep the reference's square and its balance with the other terms; a keypoint
/// on the wrong limb or person, 10–30 % off, weighs 0.64 at 10 %, 0.09 at 30 %. Chosen on the
/// hard `captured` scenes' seeds 1 and 2 (0.1: MPJPE 140 mm; 0.2: 118; 0.3: 122; the square:
/// 121) and a family scene with 20 % outliers (MPJPE 76 against the square's 80 mm).
pub const ROBUST_SCALE: f64 = 0.2;

/// The term's value for one person-frame, and dE/dP_j added into `d_points`. `(w, h)`: the
/// image's size in pixels (not 2·(cx, cy): the principal point need not be its centre);
/// `sigma_px`: the robust loss's σ in pixels, `None` for the plain square.
#[allow(clippy::too_many_arguments)]
pub fn energy(
    points: &[DVec3],
    keypoints: &[[f32; 3]],
    min_confidence: f32,
    k: &Intrinsics,
    (w, h): (f64, f64),
    sigma_px: Option<f64>,
    weight: f64,
    d_points: &mut [DVec3],
) -> f64 {
    let sigma2 = sigma_px.map(|s| 0.5 * ((s / w).powi(2) + (s / h).powi(2)));
    let mut value = 0.0;
    for ((p, kp), d) in points.iter().zip(keypoints).zip(d_points.iter_mut()) {
        if kp[2] < min_confidence || p.z <= 1e-3 {
            continue;
        }
        let ru = (k.fx * p.x / p.z + k.cx - f64::from(kp[0])) / w;
        let rv = (k.fy * p.y / p.z + k.cy - f64::from(kp[1])) / h;
        let r2 = ru * ru + rv * rv;
        // ρ(r²) and dρ/d(r²).
        let (rho, slope) = match sigma2 {
            None => (r2, 1.0),
            Some(s2) => (r2 * s2 / (s2 + r2), (s2 / (s2 + r2)).powi(2)),
        };
        value += weight * rho;
        // d(ru)/dP = fx/w · (1/z, 0, −x/z²); likewise for rv.
        let du = DVec3::new(k.fx / p.z, 0.0, -k.fx * p.x / (p.z * p.z)) / w;
        let dv = DVec3::new(0.0, k.fy / p.z, -k.fy * p.y / (p.z * p.z)) / h;
        *d += (du * ru + dv * rv) * (2.0 * weight * slope);
    }
    value
}

/// Each frame's size of the person in the image, pixels, for the robust loss's σ: the diagonal
/// of the box of their keypoints at least `min_confidence`, in frames that see at least 10 of
/// the 17, then the median over the nearest `SIZE_WINDOW` frames either side, so a burst of
/// missed legs or one wild keypoint does not change the scale. Frames with no such frame near
/// take the median of all; a person never seen so well takes the median over frames with two
/// keypoints or more (1 px if none: then nothing is seen and the term has nothing to weigh).
pub fn person_sizes(keypoints: &[[[f32; 3]; 17]], min_confidence: f32) -> Vec<f64> {
    /// Frames either side in the running median: about a second at 10–30 fps.
    const SIZE_WINDOW: usize = 15;
    let boxes: Vec<(usize, f64)> = keypoints
        .iter()
        .map(|frame| {
            let seen: Vec<&[f32; 3]> = frame.iter().filter(|kp| kp[2] >= min_confidence).collect();
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for kp in &seen {
                for a in 0..2 {
                    lo[a] = lo[a].min(f64::from(kp[a]));
                    hi[a] = hi[a].max(f64::from(kp[a]));
                }
            }
            let diagonal = if seen.len() >= 2 { (hi[0] - lo[0]).hypot(hi[1] - lo[1]) } else { 0.0 };
            (seen.len(), diagonal)
        })
        .collect();
    let median = |mut v: Vec<f64>| -> Option<f64> {
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        Some(v[v.len() / 2])
    };
    let well_seen = |&(n, d): &(usize, f64)| n >= 10 && d > 0.0;
    let fallback = median(boxes.iter().filter(|b| well_seen(b)).map(|b| b.1).collect())
        .or_else(|| median(boxes.iter().filter(|b| b.1 > 0.0).map(|b| b.1).collect()))
        .unwrap_or(1.0);
    (0..boxes.len())
        .map(|t| {
            let window = &boxes[t.saturating_sub(SIZE_WINDOW)..(t + SIZE_WINDOW + 1).min(boxes.len())];
            median(window.iter().filter(|b| well_seen(b)).map(|b| b.1).collect()).unwrap_or(fallback)
        })
        .collect()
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
        let mut d_support = vec![DVec3::ZERO; support.len()];
        *value += person_frame(
            &problem.coco,
            &body.joints,
            &support,
            &Observed::of(problem, at.person, at.index),
            weight,
            grad.joints,
            &mut d_support,
        );
        for (&s, d) in subset.support.iter().zip(&d_support) {
            grad.vertices[s] += *d;
        }
    }
}

/// What one person-frame's body is compared with: the tracked keypoints, the lowest confidence
/// that counts, the camera, the image's size in pixels and the robust loss's σ in pixels (`None`:
/// the plain square).
#[derive(Debug, Clone, Copy)]
pub struct Observed<'a> {
    pub keypoints: &'a [[f32; 3]],
    pub min_confidence: f32,
    pub k: &'a Intrinsics,
    pub image_size: (f64, f64),
    pub sigma_px: Option<f64>,
}

impl<'a> Observed<'a> {
    /// Person `person`'s frame `index` of the fit's problem.
    pub fn of(problem: &'a Problem<'_>, person: usize, index: usize) -> Self {
        let p = &problem.people[person];
        Self {
            keypoints: &p.keypoints[index],
            min_confidence: problem.config.min_confidence,
            k: problem.k,
            image_size: problem.image_size,
            sigma_px: problem.config.joints_robust_scale.map(|scale| scale * p.sizes_px[index]),
        }
    }

    /// σ² in the term's normalised units (see the module comment).
    pub fn sigma2(&self) -> Option<f64> {
        let (w, h) = self.image_size;
        self.sigma_px.map(|s| 0.5 * ((s / w).powi(2) + (s / h).powi(2)))
    }
}

/// One person-frame's term from its posed joints and its posed support vertices (`set.support`'s,
/// in that order): the value, and dE/d(joints) and dE/d(support vertices) added. The CPU twin of
/// the GPU's `shaders/joints.wgsl`.
pub fn person_frame(
    set: &JointSet,
    joints: &[DVec3],
    support: &[DVec3],
    observed: &Observed<'_>,
    weight: f64,
    d_joints: &mut [DVec3],
    d_support: &mut [DVec3],
) -> f64 {
    let points = set.evaluate(joints, support);
    let mut d_points = vec![DVec3::ZERO; points.len()];
    let value = energy(
        &points,
        observed.keypoints,
        observed.min_confidence,
        observed.k,
        observed.image_size,
        observed.sigma_px,
        weight,
        &mut d_points,
    );
    set.backward(&d_points, d_joints, d_support);
    value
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
        // The plain square, and σ below and above the residuals (tens of pixels here).
        for sigma in [None, Some(5.0), Some(60.0)] {
            let mut grad = vec![DVec3::ZERO; 17];
            energy(&points, &keypoints, 0.5, &k, (320.0, 180.0), sigma, 1.0, &mut grad);
            for j in 0..17 {
                for a in 0..3 {
                    let h = 1e-6;
                    let at = |d: f64| {
                        let mut p = points.clone();
                        p[j][a] += d;
                        energy(&p, &keypoints, 0.5, &k, (320.0, 180.0), sigma, 1.0, &mut [DVec3::ZERO; 17])
                    };
                    let numeric = (at(h) - at(-h)) / (2.0 * h);
                    assert!(
                        (grad[j][a] - numeric).abs() < 1e-7,
                        "σ {sigma:?}, joint {j} axis {a}: {} vs {numeric}",
                        grad[j][a]
                    );
                }
            }
            assert_eq!(grad[0], DVec3::ZERO, "unconfident keypoints do not count");
        }
    }

    /// The pull of one keypoint `off_px` pixels to the right of its joint, along u, per unit of
    /// the joint's x: with σ = 20 px and with the plain square.
    fn pull(off_px: f64, sigma_px: Option<f64>) -> f64 {
        let k = Intrinsics { fx: 500.0, fy: 500.0, cx: 320.0, cy: 180.0 };
        let point = DVec3::new(0.0, 0.0, 4.0);
        let keypoints = [[(320.0 + off_px) as f32, 180.0, 1.0]];
        let mut grad = [DVec3::ZERO];
        energy(&[point], &keypoints, 0.5, &k, (640.0, 360.0), sigma_px, 1.0, &mut grad);
        -grad[0].x
    }

    #[test]
    fn a_far_keypoint_pulls_less_than_a_near_one_under_the_robust_loss() {
        // Under the square the pull grows with the error; under Geman-McClure it peaks near σ
        // and fades: a keypoint on the wrong limb 6σ off pulls less than a good one 0.3σ off.
        let sigma = Some(20.0);
        assert!(pull(120.0, None) > 10.0 * pull(6.0, None));
        assert!(pull(120.0, sigma) < pull(6.0, sigma), "{} vs {}", pull(120.0, sigma), pull(6.0, sigma));
        assert!(pull(120.0, sigma) < 0.01 * pull(120.0, None));
        // Small errors keep (nearly) the reference's square: within 20 % at 0.3σ.
        let ratio = pull(6.0, sigma) / pull(6.0, None);
        assert!((0.8..=1.0).contains(&ratio), "{ratio}");
    }

    #[test]
    fn a_persons_size_holds_through_missed_legs_and_a_wild_keypoint() {
        // A person 100 px tall, 40 px wide for 60 frames; frames 20–29 lose the legs (only the
        // upper 7 keypoints seen) and frame 40 has one keypoint 300 px off.
        let frame = |t: usize| {
            let mut kps = [[0.0f32; 3]; 17];
            for (j, kp) in kps.iter_mut().enumerate() {
                let (x, y) = (100.0 + 40.0 * (j % 2) as f32, 50.0 + 100.0 * j as f32 / 16.0);
                let seen = !(20..30).contains(&t) || j < 7;
                *kp = [x, y, if seen { 0.9 } else { 0.1 }];
            }
            if t == 40 {
                kps[5][0] += 300.0;
            }
            kps
        };
        let keypoints: Vec<[[f32; 3]; 17]> = (0..60).map(frame).collect();
        let sizes = person_sizes(&keypoints, 0.5);
        let whole = 40.0f64.hypot(100.0);
        for (t, size) in sizes.iter().enumerate() {
            assert!((size - whole).abs() < 1e-3, "frame {t}: {size} vs {whole}");
        }
        // Nobody seen well: the frames with two keypoints or more give it.
        let faint: Vec<[[f32; 3]; 17]> = (0..5)
            .map(|_| {
                let mut kps = [[0.0f32; 3]; 17];
                kps[0] = [10.0, 10.0, 0.9];
                kps[1] = [13.0, 14.0, 0.9];
                kps
            })
            .collect();
        assert_eq!(person_sizes(&faint, 0.5), vec![5.0; 5]);
        assert_eq!(person_sizes(&[[[0.0; 3]; 17]], 0.5), vec![1.0]);
    }

    #[test]
    fn an_off_centre_principal_point_does_not_change_the_normalisation() {
        // A 640 × 360 image whose principal point is off its centre (cx = 250, cy = 200): the
        // residuals are fractions of the image's size, not of 2·(cx, cy).
        let k = Intrinsics { fx: 500.0, fy: 500.0, cx: 250.0, cy: 200.0 };
        let point = DVec3::new(0.2, -0.1, 4.0);
        let (u, v) = (k.fx * 0.2 / 4.0 + k.cx, k.fy * -0.1 / 4.0 + k.cy);
        let keypoints = [[(u + 32.0) as f32, (v - 18.0) as f32, 1.0]];
        let value = energy(&[point], &keypoints, 0.5, &k, (640.0, 360.0), None, 1.0, &mut [DVec3::ZERO]);
        let expected = (32.0f64 / 640.0).powi(2) + (18.0f64 / 360.0).powi(2);
        assert!((value - expected).abs() < 1e-9, "{value} vs {expected}");
    }
}
