//! Regressor bodies ↔ tracked people.
//!
//! Each body is posed with our body model (LBS of its θ; its β only when they are in the model's
//! shape space, else the mean shape), its COCO-17 keypoints are taken from the posed mesh, and
//! its own camera puts them in the image (DESIGN.md §3.1):
//!
//! ```text
//! weak-perspective  u = M/2 · (s·X + tx) + W/2,  v = M/2 · (s·Y + ty) + H/2,  M = max(W, H)
//! crop              the same with the crop's side max(w, h) and centre for M and (W/2, H/2)
//! translation       (X, Y, Z) = P + t,  u = fx·X/Z + cx,  v = fy·Y/Z + cy
//! ```
//!
//! (X, Y) are relative to the posed pelvis joint (origin "pelvis"; crops too) or to the model's
//! origin ("model"). The model is y-up and image v grows downwards; the regressor's global
//! orientation (≈ (π, 0, 0) for an upright person facing the camera) turns one into the other.
//!
//! In each frame a body whose `pose_index` names a tracked person's pose goes to that person;
//! the others are paired with the remaining people by Hungarian assignment on the mean pixel
//! distance over keypoints valid in both (confident in the pose, inside the image in the
//! projection), gated relative to the person's size. Bodies left over are dropped.

use glam::DVec3;

use crate::body::{BodyModel, BodyParams, JointSet, Vertices};
use crate::observe::{
    BodyCamera, BodyEstimate, CameraOrigin, Meta, NUM_KEYPOINTS, NUM_POSE_PARAMS, Observations,
};
use crate::video::Intrinsics;

use super::assign::assign;
use super::poses::{Keypoints, extent_diagonal};
use super::{AssociateConfig, AssociateError};

/// A body's COCO-17 keypoints in the image, `None` where not projectable or outside the image.
pub type ProjectedKeypoints = [Option<[f64; 2]>; NUM_KEYPOINTS];

/// Bodies posed per batch: enough for the LBS to spread over threads, few enough that the posed
/// support vertices stay small.
const PROJECTION_BATCH: usize = 256;

/// How COCO-17 keypoints are read off a posed body.
enum KeypointRows {
    /// The body model's joint set as it is.
    Exact(JointSet),
    /// The model's keypoint regressor without its negligible weights: per keypoint, (index into
    /// `support`, weight).
    Pruned(Vec<Vec<(usize, f64)>>),
}

/// Projects regressor bodies into the image with their own cameras.
pub struct BodyProjector<'m> {
    model: &'m BodyModel,
    betas_in_model_space: bool,
    support: Vec<u32>,
    rows: KeypointRows,
    /// SMPL joint index of the pelvis (the kinematic root).
    pelvis: usize,
}

impl<'m> BodyProjector<'m> {
    /// The projector for `model` and the cache described by `meta` (whose regressor's shape
    /// space says whether its β shape the bodies, unless the config overrides it).
    pub fn new(model: &'m BodyModel, meta: &Meta, config: &AssociateConfig) -> Result<Self, AssociateError> {
        let betas_in_model_space = meta.regressor_betas_usable(model.shape_space(), config.regressor_betas);
        let (support, rows) = match model.keypoint_regressor() {
            Some(regressor)
                if config.projection_min_weight > 0.0 && regressor.num_rows() >= NUM_KEYPOINTS =>
            {
                let mut support: Vec<u32> = Vec::new();
                let mut slot_of = std::collections::HashMap::new();
                let rows = (0..NUM_KEYPOINTS)
                    .map(|k| {
                        let full: f64 = regressor.row(k).map(|(_, w)| w).sum();
                        let kept: Vec<(usize, f64)> = regressor
                            .row(k)
                            .filter(|(_, w)| w.abs() >= config.projection_min_weight)
                            .collect();
                        let kept_sum: f64 = kept.iter().map(|(_, w)| w).sum();
                        // Rescaled to the full row's sum, so moving the body moves the keypoint alike.
                        let rescale = if kept_sum.abs() > 1e-9 { full / kept_sum } else { 1.0 };
                        kept.into_iter()
                            .map(|(v, w)| {
                                let slot = *slot_of.entry(v).or_insert_with(|| {
                                    support.push(v as u32);
                                    support.len() - 1
                                });
                                (slot, w * rescale)
                            })
                            .collect()
                    })
                    .collect();
                (support, KeypointRows::Pruned(rows))
            }
            _ => {
                let set = JointSet::coco17(model)
                    .map_err(|source| AssociateError::BodyModel { model: model.name.clone(), source })?;
                (set.support.clone(), KeypointRows::Exact(set))
            }
        };
        let pelvis = model.parents().iter().position(|&p| p == usize::MAX).unwrap_or(0);
        Ok(Self { model, betas_in_model_space, support, rows, pelvis })
    }

    /// Whether the regressor's β shape the projected body.
    pub fn uses_regressor_betas(&self) -> bool {
        self.betas_in_model_space
    }

    /// Number of mesh vertices posed per body.
    pub fn support_len(&self) -> usize {
        self.support.len()
    }

    /// The bodies' COCO-17 keypoints and pelvis in the camera-oriented model frame (metres, before
    /// any camera), in the order given. Bodies must have 72 pose values (checked by the caller).
    pub fn posed_keypoints(&self, bodies: &[&BodyEstimate]) -> Vec<([DVec3; NUM_KEYPOINTS], DVec3)> {
        let num_betas = if self.betas_in_model_space { self.model.num_betas().min(10) } else { 0 };
        let mut out = Vec::with_capacity(bodies.len());
        for batch in bodies.chunks(PROJECTION_BATCH) {
            let values: Vec<(Vec<f64>, Vec<f64>)> = batch
                .iter()
                .map(|b| {
                    let pose = b.pose.iter().map(|&v| f64::from(v)).collect();
                    let betas = b.betas.iter().take(num_betas).map(|&v| f64::from(v)).collect();
                    (pose, betas)
                })
                .collect();
            let params: Vec<BodyParams<'_>> = values
                .iter()
                .map(|(pose, betas)| BodyParams { betas, pose, scale: 1.0, transl: DVec3::ZERO })
                .collect();
            for posed in self.model.forward_batch(&params, Vertices::Subset(&self.support)) {
                let keypoints: [DVec3; NUM_KEYPOINTS] = match &self.rows {
                    KeypointRows::Exact(set) => {
                        let points = set.evaluate(&posed.joints, &posed.vertices);
                        std::array::from_fn(|k| points[k])
                    }
                    KeypointRows::Pruned(rows) => std::array::from_fn(|k| {
                        rows[k].iter().map(|&(slot, w)| posed.vertices[slot] * w).sum()
                    }),
                };
                out.push((keypoints, posed.joints[self.pelvis]));
            }
        }
        out
    }

    /// Image positions (original pixels) of posed keypoints under a body's camera.
    pub fn to_image(
        keypoints: &[DVec3; NUM_KEYPOINTS],
        pelvis: DVec3,
        camera: &BodyCamera,
        meta: &Meta,
    ) -> ProjectedKeypoints {
        let (w, h) = (f64::from(meta.width), f64::from(meta.height));
        let weak = |p: DVec3, origin: DVec3, s: f32, tx: f32, ty: f32, side: f64, centre: [f64; 2]| {
            let rel = p - origin;
            [
                0.5 * side * (f64::from(s) * rel.x + f64::from(tx)) + centre[0],
                0.5 * side * (f64::from(s) * rel.y + f64::from(ty)) + centre[1],
            ]
        };
        let project = |p: DVec3| -> Option<[f64; 2]> {
            match camera {
                BodyCamera::WeakPerspective { s, tx, ty, origin } => {
                    let origin = match origin {
                        CameraOrigin::Pelvis => pelvis,
                        CameraOrigin::Model => DVec3::ZERO,
                    };
                    Some(weak(p, origin, *s, *tx, *ty, w.max(h), [0.5 * w, 0.5 * h]))
                }
                BodyCamera::Crop { s, tx, ty, bbox } => {
                    let side = f64::from((bbox[2] - bbox[0]).max(bbox[3] - bbox[1]));
                    let centre = [0.5 * f64::from(bbox[0] + bbox[2]), 0.5 * f64::from(bbox[1] + bbox[3])];
                    Some(weak(p, pelvis, *s, *tx, *ty, side, centre))
                }
                BodyCamera::Translation { t } => {
                    let k =
                        meta.intrinsics.unwrap_or_else(|| Intrinsics::default_for(meta.width, meta.height));
                    let q = p + DVec3::new(f64::from(t[0]), f64::from(t[1]), f64::from(t[2]));
                    // In front of the camera (1 cm at least), else no image position.
                    (q.z > 0.01).then(|| [k.fx * q.x / q.z + k.cx, k.fy * q.y / q.z + k.cy])
                }
            }
        };
        keypoints.map(|p| {
            project(p).filter(|&[u, v]| {
                u.is_finite() && v.is_finite() && (0.0..w).contains(&u) && (0.0..h).contains(&v)
            })
        })
    }
}

/// A body given to a person in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BodyMatch {
    /// Index into the frame's `bodies`.
    pub body: usize,
    /// Mean keypoint distance, pixels; `None` when too few keypoints were valid in both (only
    /// possible for a `pose_index` match).
    pub distance_px: Option<f64>,
    /// Close enough for the body's β to enter the person's β̂.
    pub confident: bool,
}

/// One person's observed poses: per frame, the pose index and its cleaned keypoints.
pub(crate) type Observed = Vec<Option<(usize, Keypoints)>>;

/// `[person][frame]`: the body matched to the person in the frame.
pub(crate) type PersonFrameBodies = Vec<Vec<Option<BodyMatch>>>;

/// Per person and frame, the matched body; also the number of bodies dropped.
pub(crate) fn match_bodies(
    obs: &Observations,
    projector: &BodyProjector<'_>,
    people: &[Observed],
    config: &AssociateConfig,
) -> Result<(PersonFrameBodies, usize), AssociateError> {
    let mut all: Vec<&BodyEstimate> = Vec::new();
    for (frame, detections) in obs.detections.iter().enumerate() {
        for (body, estimate) in detections.bodies.iter().enumerate() {
            check_body(estimate).map_err(|reason| AssociateError::BadBody { frame, body, reason })?;
            all.push(estimate);
        }
    }
    let posed = projector.posed_keypoints(&all);

    let mut matches = vec![vec![None; obs.detections.len()]; people.len()];
    let mut dropped = 0;
    let mut next = 0;
    for (frame, detections) in obs.detections.iter().enumerate() {
        let bodies = &detections.bodies;
        let projected: Vec<ProjectedKeypoints> = bodies
            .iter()
            .zip(&posed[next..next + bodies.len()])
            .map(|(b, (keypoints, pelvis))| BodyProjector::to_image(keypoints, *pelvis, &b.camera, &obs.meta))
            .collect();
        next += bodies.len();
        let present: Vec<(usize, usize, &Keypoints)> = people
            .iter()
            .enumerate()
            .filter_map(|(p, observed)| observed[frame].as_ref().map(|(pose, k)| (p, *pose, k)))
            .collect();
        let gate = |k: &Keypoints| config.max_body_distance * extent_diagonal(k, config.joint_confidence);
        let confident = |d: Option<f64>, k: &Keypoints| {
            d.is_some_and(|d| d <= config.betas_max_distance * extent_diagonal(k, config.joint_confidence))
        };

        // The regressor ran on a tracked pose's crop: take its word.
        let mut person_taken = vec![false; present.len()];
        let mut body_taken = vec![false; bodies.len()];
        for (b, body) in bodies.iter().enumerate() {
            let Some(pose_index) = body.pose_index else { continue };
            body_taken[b] = true;
            match present.iter().position(|&(_, pose, _)| pose == pose_index) {
                Some(slot) if !person_taken[slot] => {
                    person_taken[slot] = true;
                    let (person, _, keypoints) = present[slot];
                    let distance_px = mean_distance(keypoints, &projected[b], config);
                    matches[person][frame] = Some(BodyMatch {
                        body: b,
                        distance_px,
                        confident: confident(distance_px, keypoints),
                    });
                }
                // Its pose is not a tracked person, or another body already claimed that pose.
                _ => dropped += 1,
            }
        }

        // The rest by Hungarian assignment on the gated, size-normalised distance.
        let free_bodies: Vec<usize> = (0..bodies.len()).filter(|&b| !body_taken[b]).collect();
        let free_people: Vec<usize> = (0..present.len()).filter(|&s| !person_taken[s]).collect();
        let distances: Vec<Vec<Option<f64>>> = free_bodies
            .iter()
            .map(|&b| {
                free_people.iter().map(|&s| mean_distance(present[s].2, &projected[b], config)).collect()
            })
            .collect();
        let weights: Vec<Vec<f64>> = distances
            .iter()
            .map(|row| {
                row.iter()
                    .zip(&free_people)
                    .map(|(d, &s)| match d {
                        Some(d) if *d < gate(present[s].2) => 1.0 - d / gate(present[s].2),
                        _ => 0.0,
                    })
                    .collect()
            })
            .collect();
        for (row, column) in assign(&weights).into_iter().enumerate() {
            match column {
                Some(column) => {
                    let (person, _, keypoints) = present[free_people[column]];
                    let distance_px = distances[row][column];
                    matches[person][frame] = Some(BodyMatch {
                        body: free_bodies[row],
                        distance_px,
                        confident: confident(distance_px, keypoints),
                    });
                }
                None => dropped += 1,
            }
        }
    }
    Ok((matches, dropped))
}

/// Mean pixel distance over keypoints confident in the pose and projected inside the image;
/// `None` with fewer than `min_shared_joints` of them.
pub(crate) fn mean_distance(
    keypoints: &Keypoints,
    projected: &ProjectedKeypoints,
    config: &AssociateConfig,
) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for (k, p) in keypoints.iter().zip(projected) {
        if let (true, Some([u, v])) = (k[2] > config.joint_confidence, p) {
            sum += (f64::from(k[0]) - u).hypot(f64::from(k[1]) - v);
            n += 1;
        }
    }
    (n >= config.min_shared_joints.max(1)).then(|| sum / n as f64)
}

fn check_body(body: &BodyEstimate) -> Result<(), String> {
    if body.pose.len() != NUM_POSE_PARAMS {
        return Err(format!("pose has {} values, expected {NUM_POSE_PARAMS}", body.pose.len()));
    }
    if body.pose.iter().chain(&body.betas).any(|v| !v.is_finite()) {
        return Err("pose or betas are not finite".into());
    }
    // Finite but no body: posed, such β put keypoints light-years away and match nobody.
    let limit = crate::limits::MAX_ABS_BETA;
    if let Some(b) = body.betas.iter().find(|b| f64::from(b.abs()) > limit) {
        return Err(format!("a shape coefficient of {b:?} is beyond ±{limit} standard deviations"));
    }
    let camera_ok = match &body.camera {
        BodyCamera::WeakPerspective { s, tx, ty, .. } => {
            [*s, *tx, *ty].iter().all(|v| v.is_finite()) && *s > 0.0
        }
        BodyCamera::Crop { s, tx, ty, bbox } => {
            let side = (bbox[2] - bbox[0]).max(bbox[3] - bbox[1]);
            [*s, *tx, *ty].iter().chain(bbox).all(|v| v.is_finite()) && *s > 0.0 && side > 0.0
        }
        BodyCamera::Translation { t } => t.iter().all(|v| v.is_finite()),
    };
    if camera_ok { Ok(()) } else { Err(format!("camera {:?} is not usable", body.camera)) }
}
