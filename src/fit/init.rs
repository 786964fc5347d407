//! The translation-only start (and the whole of the baseline): each person-frame keeps the
//! regressor's pose and the person's shape at unit scale, and gets the camera-frame translation Γ
//! whose projected COCO-17 joints best match the tracked 2D keypoints.
//!
//! Γ starts from the regressor's own camera (weak-perspective or crop: the depth at which the body
//! appears at that size, Z = 2f / (side·s)); then a damped Gauss-Newton solve on the normalised
//! pixel residuals (π(P_j + Γ) − x_j) ⊘ (W, H) over the confident keypoints, which for three
//! unknowns converges in a few steps (the reference uses 100 Adam steps). Frames without a 2D
//! pose take Γ interpolated from their neighbours.

use glam::{DMat3, DVec3};

use crate::associate::Person;
use crate::body::{BodyModel, BodyParams, JointSet, Vertices};
use crate::observe::{BodyCamera, CameraOrigin};
use crate::video::Intrinsics;

/// A person as the start (or the baseline) places them.
#[derive(Debug, Clone)]
pub struct FittedPerson {
    pub betas: Vec<f64>,
    pub frames: Vec<FittedFrame>,
}

#[derive(Debug, Clone)]
pub struct FittedFrame {
    pub index: usize,
    pub pose: Vec<f64>,
    pub transl: DVec3,
}

const ITERATIONS: usize = 20;
const MIN_KEYPOINTS: usize = 3;

/// Fits the translations of one tracked person; `None` when they never matched a regressor body.
/// `image_size` is the video's (W, H) in pixels (the cache's meta): the regressor's cameras are
/// relative to it, and the principal point need not be its centre.
pub fn fit_person(
    person: &Person,
    model: &BodyModel,
    coco: &JointSet,
    k: &Intrinsics,
    image_size: (u32, u32),
    use_betas: bool,
    min_confidence: f32,
) -> Option<FittedPerson> {
    let betas: Vec<f64> = match (&person.betas, use_betas) {
        (Some(b), true) => b.iter().take(model.num_betas()).map(|&v| f64::from(v)).collect(),
        _ => vec![0.0; model.num_betas()],
    };
    let (width, height) = (f64::from(image_size.0), f64::from(image_size.1));
    let mut frames = Vec::new();
    let mut fitted = Vec::new();
    // Frames association carried past the first and last sightings (`associate::coast`) hold
    // nothing seen: the fit leaves them out, and `fit::carry_to_ends` continues the solved
    // person into them.
    // (A record never seen at all keeps its bodies: its start is the regressor's camera alone.)
    let sightings =
        person.frames.iter().position(|f| f.valid).zip(person.frames.iter().rposition(|f| f.valid));
    let seen = |t: usize| sightings.is_none_or(|(first, last)| (first..=last).contains(&t));
    for (t, frame) in person.frames.iter().enumerate() {
        let Some(body) = &frame.body else { continue };
        if !seen(t) {
            continue;
        }
        let pose: Vec<f64> = body.pose.iter().map(|&v| f64::from(v)).collect();
        let params = BodyParams { betas: &betas, pose: &pose, scale: 1.0, transl: DVec3::ZERO };
        let posed = model.forward(&params, Vertices::Subset(&coco.support));
        let points = coco.evaluate(&posed.joints, &posed.vertices);
        let start = initial_translation(&body.camera, posed.joints[0], k, width, height);
        let targets: Vec<(DVec3, [f64; 2])> = points
            .iter()
            .zip(frame.keypoints.iter())
            .filter(|(_, kp)| frame.valid && kp[2] >= min_confidence)
            .map(|(p, kp)| (*p, [f64::from(kp[0]), f64::from(kp[1])]))
            .collect();
        let transl = if targets.len() >= MIN_KEYPOINTS {
            Some(gauss_newton(start, &targets, k, width, height))
        } else {
            None
        };
        fitted.push(transl);
        frames.push(FittedFrame { index: t, pose, transl: transl.unwrap_or(start) });
    }
    if frames.is_empty() {
        return None;
    }
    interpolate_gaps(&mut frames, &fitted);
    Some(FittedPerson { betas, frames })
}

/// Γ such that the regressor's camera holds: the pelvis (or model origin) at the depth where the
/// body has the size the camera says, on the ray through its image position.
fn initial_translation(camera: &BodyCamera, pelvis: DVec3, k: &Intrinsics, width: f64, height: f64) -> DVec3 {
    let (side, centre, s, tx, ty, origin) = match *camera {
        BodyCamera::WeakPerspective { s, tx, ty, origin } => {
            (width.max(height), [width / 2.0, height / 2.0], s, tx, ty, origin)
        }
        BodyCamera::Crop { s, tx, ty, bbox } => {
            let side = f64::from((bbox[2] - bbox[0]).max(bbox[3] - bbox[1])).max(1.0);
            let centre = [f64::from(bbox[0] + bbox[2]) / 2.0, f64::from(bbox[1] + bbox[3]) / 2.0];
            (side, centre, s, tx, ty, CameraOrigin::Pelvis)
        }
        BodyCamera::Translation { t } => {
            return DVec3::new(f64::from(t[0]), f64::from(t[1]), f64::from(t[2]));
        }
    };
    let z = (2.0 * k.fx / (side * f64::from(s))).clamp(0.3, 100.0);
    let u = side / 2.0 * f64::from(tx) + centre[0];
    let v = side / 2.0 * f64::from(ty) + centre[1];
    let anchor = DVec3::new((u - k.cx) * z / k.fx, (v - k.cy) * z / k.fy, z);
    match origin {
        // The pelvis sits at the anchor; with Γ = 0 it is at its rest position.
        CameraOrigin::Pelvis => anchor - pelvis,
        CameraOrigin::Model => anchor,
    }
}

/// Minimises Σ ‖(π(P_j + Γ) − x_j) ⊘ (W, H)‖² over Γ (Levenberg-damped Gauss-Newton).
fn gauss_newton(
    start: DVec3,
    targets: &[(DVec3, [f64; 2])],
    k: &Intrinsics,
    width: f64,
    height: f64,
) -> DVec3 {
    let cost = |g: DVec3| -> f64 {
        targets
            .iter()
            .map(|(p, x)| {
                let q = *p + g;
                if q.z <= 0.05 {
                    return 1e6;
                }
                let du = (k.fx * q.x / q.z + k.cx - x[0]) / width;
                let dv = (k.fy * q.y / q.z + k.cy - x[1]) / height;
                du * du + dv * dv
            })
            .sum()
    };
    let mut g = start;
    let mut current = cost(g);
    let mut damping = 1e-3;
    for _ in 0..ITERATIONS {
        let mut jtj = DMat3::ZERO;
        let mut jtr = DVec3::ZERO;
        for (p, x) in targets {
            let q = *p + g;
            let z = q.z.max(0.05);
            let ru = (k.fx * q.x / z + k.cx - x[0]) / width;
            let rv = (k.fy * q.y / z + k.cy - x[1]) / height;
            let ju = DVec3::new(k.fx / z, 0.0, -k.fx * q.x / (z * z)) / width;
            let jv = DVec3::new(0.0, k.fy / z, -k.fy * q.y / (z * z)) / height;
            jtj += crate::body::rotation::outer(ju, ju) + crate::body::rotation::outer(jv, jv);
            jtr += ju * ru + jv * rv;
        }
        let diagonal = DMat3::from_diagonal(DVec3::new(jtj.x_axis.x, jtj.y_axis.y, jtj.z_axis.z));
        let step = (jtj + diagonal * damping).inverse() * -jtr;
        if !step.is_finite() {
            break;
        }
        let candidate = g + step;
        let next = cost(candidate);
        if next < current {
            g = candidate;
            current = next;
            damping = (damping * 0.3).max(1e-9);
            if step.length() < 1e-6 {
                break;
            }
        } else {
            damping *= 10.0;
        }
    }
    g
}

/// Frames whose fit had too few keypoints take Γ linearly interpolated between the nearest fitted
/// frames (or the nearest one at the ends); with none fitted, the cameras' starts stay.
fn interpolate_gaps(frames: &mut [FittedFrame], fitted: &[Option<DVec3>]) {
    let known: Vec<(usize, DVec3)> =
        fitted.iter().enumerate().filter_map(|(i, g)| g.map(|g| (i, g))).collect();
    if known.is_empty() {
        return;
    }
    for (i, frame) in frames.iter_mut().enumerate() {
        if fitted[i].is_some() {
            continue;
        }
        let after = known.iter().position(|(j, _)| *j > i);
        frame.transl = match after {
            Some(0) => known[0].1,
            None => known[known.len() - 1].1,
            Some(a) => {
                let ((i0, g0), (i1, g1)) = (known[a - 1], known[a]);
                g0.lerp(g1, (i - i0) as f64 / (i1 - i0) as f64)
            }
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::associate::{PersonCounts, PersonFrame};
    use crate::observe::BodyEstimate;

    /// The start took the image size as 2·(cx, cy): with the principal point off the centre, the
    /// regressor's weak-perspective camera (relative to the image's centre and longer side) put
    /// the person at the wrong place and depth.
    #[test]
    fn the_start_reads_the_image_size_not_twice_the_principal_point() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz");
        let model = BodyModel::load(&path).unwrap();
        let coco = JointSet::coco17(&model).unwrap();
        let (w, h) = (640u32, 360u32);
        let k = Intrinsics { fx: 500.0, fy: 500.0, cx: 200.0, cy: 100.0 };
        let (s, tx, ty) = (0.5f32, 0.1f32, 0.2f32);
        let mut pose = vec![0.0f32; 72];
        pose[0] = std::f32::consts::PI;
        let body = BodyEstimate {
            pose,
            betas: vec![0.0; 10],
            camera: BodyCamera::WeakPerspective { s, tx, ty, origin: CameraOrigin::Pelvis },
            bbox: [0.0, 0.0, 10.0, 10.0],
            score: 0.9,
            pose_index: None,
        };
        // No confident keypoint: the start is the camera's alone.
        let person = Person {
            id: 0,
            source_tracks: Vec::new(),
            betas: None,
            frames: vec![PersonFrame {
                valid: false,
                detection: None,
                keypoints: [[0.0; 3]; 17],
                bbox: [0.0; 4],
                body: Some(body.clone()),
                body_filled: false,
                body_frame: Some(0),
                body_distance_px: None,
                instances: Vec::new(),
            }],
            counts: PersonCounts::default(),
        };
        let fitted = fit_person(&person, &model, &coco, &k, (w, h), false, 0.5).unwrap();
        let pose: Vec<f64> = body.pose.iter().map(|&v| f64::from(v)).collect();
        let params =
            BodyParams { betas: &[0.0; 10], pose: &pose, scale: 1.0, transl: fitted.frames[0].transl };
        let pelvis = model.forward(&params, Vertices::Subset(&coco.support)).joints[0];
        let (u, v) = (k.fx * pelvis.x / pelvis.z + k.cx, k.fy * pelvis.y / pelvis.z + k.cy);
        // u = M/2·tx + W/2, v = M/2·ty + H/2, M = max(W, H); depth 2f / (M·s).
        let half = f64::from(w.max(h)) / 2.0;
        let expected = (half * f64::from(tx) + f64::from(w) / 2.0, half * f64::from(ty) + f64::from(h) / 2.0);
        assert!(
            (u - expected.0).abs() < 1e-3 && (v - expected.1).abs() < 1e-3,
            "pelvis at ({u}, {v}), expected {expected:?}"
        );
        let depth = 2.0 * k.fx / (2.0 * half * f64::from(s));
        assert!((pelvis.z - depth).abs() < 1e-6, "depth {} m, expected {depth} m", pelvis.z);
    }
}
