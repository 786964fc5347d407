//! The `blazepose` regressor family: a 3D start without an SMPL regressor.
//!
//! BlazePose GHUM, run on a person crop, gives 33 landmarks twice: `world_3d` in metres around
//! the hips' midpoint (camera axes: x right, y down, z away) and `ld_3d` in crop pixels with a
//! visibility logit each. The world landmarks become the body model's 72 pose values by inverse
//! kinematics ([`IkSolver`]); the pairs (world landmark, image landmark) then fix where the hips
//! are in the camera frame (a linear least-squares solve for the translation, below), which with
//! the posed body gives the body's model-origin translation — a `translation` camera of the cache.
//! β is the model's mean (zeros): BlazePose says nothing reliable about shape, and the fit's shape
//! prior takes it from there.

use glam::DVec3;

use super::super::model::Outputs;
use super::super::preprocess::Affine;
use super::{PersonBox, f32_box, sigmoid};
use crate::body::ik::{IkSolver, Landmarks, NUM_LANDMARKS};
use crate::body::{BodyModel, BodyParams, JointSet, Vertices};
use crate::observe::{BodyCamera, BodyEstimate, NUM_BETAS};
use crate::perceive::PerceiveError;
use crate::video::Intrinsics;

/// Values per landmark in `ld_3d` (x, y, z, visibility logit, presence logit) and `world_3d` (x, y, z).
const IMAGE_STRIDE: usize = 5;
const WORLD_STRIDE: usize = 3;
/// BlazePose emits 39 points: the 33 of its topology, then 6 auxiliary ROI points.
const EMITTED_POINTS: usize = 39;
/// Landmarks below this visibility do not vote for the translation.
const MIN_VISIBILITY: f64 = 0.5;
/// A body nearer than this to the camera, or a translation solve this ill-posed, is not a start.
const MIN_DEPTH_M: f64 = 0.3;

/// Everything lifting needs besides the network's outputs, built once per run.
pub struct Lifter {
    model: BodyModel,
    solver: IkSolver,
    coco: JointSet,
    intrinsics: Intrinsics,
    min_score: f32,
}

impl Lifter {
    pub fn new(model: BodyModel, intrinsics: Intrinsics, min_score: f32) -> Result<Self, PerceiveError> {
        let body =
            |e: crate::body::BodyError| PerceiveError::InvalidOption(format!("lifting body model: {e}"));
        let solver = IkSolver::new(&model).map_err(body)?;
        // Only the hips' midpoint is read from it, once per person-frame: 32 vertices per
        // keypoint move no keypoint by more than 5 mm (as in the fit) and pose about 500
        // vertices instead of the open model's dense 8 000.
        let coco = JointSet::coco17(&model).map_err(body)?.sparsified(32);
        Ok(Self { model, solver, coco, intrinsics, min_score })
    }

    /// One body per person whose crop BlazePose saw someone in (`presence` ≥ `min_score`).
    /// Item i of the outputs is `people[i]`'s crop, mapped to video pixels by `crops[i]`.
    /// The shape space of the β it writes (its body model's: the mean shape).
    pub fn shape_space(&self) -> &str {
        self.model.shape_space()
    }

    pub fn decode(
        &self,
        outputs: &Outputs,
        people: &[PersonBox],
        crops: &[Affine],
    ) -> Result<Vec<BodyEstimate>, PerceiveError> {
        let n = people.len();
        let world = per_item(outputs, "world", n, EMITTED_POINTS * WORLD_STRIDE)?;
        let image = per_item(outputs, "landmarks", n, EMITTED_POINTS * IMAGE_STRIDE)?;
        let presence = per_item(outputs, "presence", n, 1)?;
        let mut bodies = Vec::new();
        for i in 0..n {
            let score = presence[i][0];
            if score < self.min_score {
                continue;
            }
            let landmarks = Landmarks {
                points_m: std::array::from_fn(|k| {
                    let w = &world[i][k * WORLD_STRIDE..];
                    DVec3::new(f64::from(w[0]), f64::from(w[1]), f64::from(w[2]))
                }),
                visibility: std::array::from_fn(|k| f64::from(sigmoid(image[i][k * IMAGE_STRIDE + 3]))),
            };
            let pixels: [[f64; 2]; NUM_LANDMARKS] = std::array::from_fn(|k| {
                let l = &image[i][k * IMAGE_STRIDE..];
                let (x, y) = crops[i].to_image(f64::from(l[0]), f64::from(l[1]));
                [x, y]
            });
            if let Some(body) = self.lift(&landmarks, &pixels, &people[i], score) {
                bodies.push(body);
            }
        }
        Ok(bodies)
    }

    fn lift(
        &self,
        landmarks: &Landmarks,
        pixels: &[[f64; 2]; NUM_LANDMARKS],
        person: &PersonBox,
        score: f32,
    ) -> Option<BodyEstimate> {
        let hips = hips_in_camera(landmarks, pixels, &self.intrinsics)?;
        // A degenerate landmark set (all at one point, non-finite) is no start for this person-frame.
        let solution = self.solver.solve(landmarks).ok()?;
        if solution.pose.iter().any(|v| !v.is_finite()) {
            return None;
        }
        // Where the posed model's hip midpoint sits relative to its origin: the translation moves
        // that point onto the hips found above.
        let betas = vec![0.0; self.model.num_betas()];
        let params = BodyParams { betas: &betas, pose: &solution.pose, scale: 1.0, transl: DVec3::ZERO };
        let posed = self.model.forward(&params, Vertices::Subset(&self.coco.support));
        let keypoints = self.coco.evaluate(&posed.joints, &posed.vertices);
        let model_hips = (keypoints[COCO_LEFT_HIP] + keypoints[COCO_RIGHT_HIP]) / 2.0;
        let t = hips - model_hips;
        Some(BodyEstimate {
            pose: solution.pose.iter().map(|&v| v as f32).collect(),
            betas: vec![0.0; NUM_BETAS],
            camera: BodyCamera::Translation { t: [t.x as f32, t.y as f32, t.z as f32] },
            bbox: f32_box(person.bbox),
            score,
            pose_index: person.pose_index,
        })
    }
}

const COCO_LEFT_HIP: usize = 11;
const COCO_RIGHT_HIP: usize = 12;

/// The camera-frame position H of the landmarks' origin (the hips' midpoint) such that the world
/// landmarks X_k placed at H + X_k project onto their image positions (u_k, v_k):
/// fx·(X + Hx) = (u − cx)·(Z + Hz) and fy·(Y + Hy) = (v − cy)·(Z + Hz), two linear equations in H
/// per visible landmark, solved by weighted least squares. `None` when fewer than four landmarks
/// are visible, the system is singular, or H is behind or at the camera.
pub fn hips_in_camera(
    landmarks: &Landmarks,
    pixels: &[[f64; 2]; NUM_LANDMARKS],
    k: &Intrinsics,
) -> Option<DVec3> {
    let mut ata = glam::DMat3::ZERO;
    let mut atb = DVec3::ZERO;
    let mut used = 0;
    for ((x, px), &w) in landmarks.points_m.iter().zip(pixels).zip(&landmarks.visibility) {
        if w < MIN_VISIBILITY || !x.is_finite() || !px.iter().all(|v| v.is_finite()) {
            continue;
        }
        used += 1;
        let (du, dv) = (px[0] - k.cx, px[1] - k.cy);
        // Rows a·H = b: (fx, 0, −du)·H = du·Z − fx·X and (0, fy, −dv)·H = dv·Z − fy·Y.
        for (a, b) in [
            (DVec3::new(k.fx, 0.0, -du), du * x.z - k.fx * x.x),
            (DVec3::new(0.0, k.fy, -dv), dv * x.z - k.fy * x.y),
        ] {
            // Rows scaled to pixels per metre of focal length, so both axes weigh alike.
            let (a, b) = (a / k.fx, b / k.fx);
            ata += glam::DMat3::from_cols(a * a.x, a * a.y, a * a.z) * w;
            atb += a * (b * w);
        }
    }
    if used < 4 || ata.determinant().abs() < 1e-12 {
        return None;
    }
    let h = ata.inverse() * atb;
    (h.is_finite() && h.z > MIN_DEPTH_M).then_some(h)
}

/// Per-item rows of a `[N, width]` output.
fn per_item<'a>(
    outputs: &'a Outputs,
    role: &str,
    n: usize,
    width: usize,
) -> Result<Vec<&'a [f32]>, PerceiveError> {
    let (_, t) = outputs.get(role)?;
    if t.shape.len() != 2 || t.shape[0] < n || t.shape[1] < width {
        return Err(outputs.error(role, format!("has shape {:?}; expected [{n}, {width}]", t.shape)));
    }
    Ok(t.data.chunks_exact(t.shape[1]).take(n).map(|row| &row[..width]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hips_are_found_where_the_landmarks_project() {
        let k = Intrinsics { fx: 600.0, fy: 600.0, cx: 320.0, cy: 240.0 };
        let truth = DVec3::new(0.4, 0.2, 5.0);
        let points_m: [DVec3; NUM_LANDMARKS] = std::array::from_fn(|i| {
            let a = i as f64 * 0.7;
            DVec3::new(0.3 * a.cos(), -0.8 + 0.05 * i as f64, 0.1 * a.sin())
        });
        let pixels = std::array::from_fn(|i| {
            let q = points_m[i] + truth;
            [k.fx * q.x / q.z + k.cx, k.fy * q.y / q.z + k.cy]
        });
        let landmarks = Landmarks { points_m, visibility: [1.0; NUM_LANDMARKS] };
        let h = hips_in_camera(&landmarks, &pixels, &k).expect("well posed");
        assert!((h - truth).length() < 1e-6, "{h:?}");
        // Nothing visible: no answer rather than a made-up one.
        let hidden = Landmarks { points_m, visibility: [0.1; NUM_LANDMARKS] };
        assert!(hips_in_camera(&hidden, &pixels, &k).is_none());
    }
}
