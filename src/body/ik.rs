//! Inverse kinematics: BlazePose GHUM's 33 metric world landmarks → the body model's 72 pose
//! values.
//!
//! BlazePose's `world_3d` output is 33 points in metres, centred between the hips, with the
//! camera's axes (OpenCV: x right, y down, z away from the camera). The body model is posed at its
//! mean shape (β = 0) and the solution is a root-relative pose whose global orientation is in the
//! camera frame, so an upright person facing the camera has a global orientation near (π, 0, 0).
//!
//! # Correspondences
//!
//! The model's COCO-17 keypoints ([`JointSet::coco17`]) are anatomically the points BlazePose calls
//! nose, eyes, ears, shoulders, elbows, wrists, hips, knees and ankles; its foot keypoints (heel and
//! big toe, from the keypoint regressor or [`foot_vertices`]) stand for BlazePose's heel and
//! foot_index. That is up to 21 of the 33 landmarks. Eye corners, mouth and hand landmarks have no
//! counterpart on the model and are not used, so wrists, hands and toes are not fitted (see
//! [`FITTED_JOINTS`]).
//! SMPL's own hip joints sit inside the pelvis, not where the hip keypoints are annotated: the
//! hips are matched through the keypoints, like everything else.
//!
//! # Keypoints as joint moments (the precomputation)
//!
//! Every keypoint is a fixed combination k = Σ_v w_v·v of posed vertices (or joints). Without pose
//! correctives LBS is linear in the vertex, v = Σ_j s_vj·(R_j·(x_v − J_j) + t_j) (R_j, t_j the
//! global rotation and position of joint j, x_v, J_j rest vertex and joint), so
//!
//! k = Σ_j R_j·o_kj + c_kj·t_j,   c_kj = Σ_v w_v·s_vj,   o_kj = Σ_v w_v·s_vj·(x_v − J_j).
//!
//! The moments (c, o) are computed once in [`IkSolver::new`]; posing a keypoint then costs a few
//! matrix-vector products instead of skinning its hundreds of regressor vertices. The open model
//! has no pose correctives; for a model that has them this is the plain-LBS approximation.
//!
//! # The fit
//!
//! 1. Analytic start ([`IkSolver::solve`] step 1): the global orientation aligns the model's hip
//!    frame (left-right axis from the hips, up axis from the hips' midpoint to the shoulders') with
//!    the observed one; the shoulders' left-right axis gives the spine's twist, split evenly over its
//!    three joints; the face's frame gives the head, split over neck and head; down each limb the
//!    upper joint turns the rest bone onto the observed direction with its twist set by the bend
//!    plane of the middle joint (elbow, knee) or, for a straight leg, by the foot's direction; the
//!    middle joint then takes the minimal rotation onto the lower bone, and the ankle the rotation of
//!    the foot's frame (heel → toe, heel → ankle).
//! 2. Levenberg-Marquardt on the pose values of the [`FITTED_JOINTS`] (54) plus a size factor s,
//!    minimising
//!
//!    E = Σ_k w_k·ρ(|s·(k − h) − (l_k − h_l)|) + ½·Σ_j λ_j·|θ_j|²,
//!
//!    h, h_l the midpoints of the model's and the landmarks' hip keypoints (translation cancels),
//!    w_k the landmark's visibility weight ([`visibility_weight`]), ρ Huber's loss with a
//!    [`HUBER_M`] knee (one bad landmark must not drag the whole body), λ_j the prior of joint j
//!    ([`PRIOR`]: tiny where landmarks constrain the joint, to break exact ties such as a straight
//!    limb's twist; larger for the spine and collars, whose share of a torso bend the landmarks
//!    barely see). The root is updated on the left,
//!    R₀ ← exp(\[δ\]×)·R₀, which has no singularity at π. The Jacobian is analytic: a rotation of
//!    joint a by dθ_a moves every point x of its subtree by (R_parent(a)·ω_a) × (x − t_a), with
//!    \[ω_a,i\]× = ∂R_a/∂θ_i · R_aᵀ.
//!
//! A solve costs about 3.5 million instructions (0.55 to 0.8 ms of CPU time measured on a busy
//! 2 GHz Xeon core, `time_per_solve` in tests/body_ik.rs): 4 to 11 iterations of
//! a 55-unknown dense system, whose normal equations and factorisation are nearly all of it. The
//! hip-centring makes every residual depend on the pelvis, hips and lower spine, so the system has
//! a dense border and sparse elimination would not save much.

use glam::{DMat3, DVec3};
use thiserror::Error;

use super::BodyError;
use super::joints::{JointSet, foot_vertices};
use super::model::{BodyModel, NUM_JOINTS, NUM_POSE_PARAMS};
use super::rotation::{axis_angle, rodrigues, rodrigues_with_jacobian, skew};

/// BlazePose's landmark count.
pub const NUM_LANDMARKS: usize = 33;

/// BlazePose-33 landmark names, in output order ("left" is the person's own left).
pub const BLAZEPOSE33_NAMES: [&str; NUM_LANDMARKS] = [
    "nose",
    "left_eye_inner",
    "left_eye",
    "left_eye_outer",
    "right_eye_inner",
    "right_eye",
    "right_eye_outer",
    "left_ear",
    "right_ear",
    "mouth_left",
    "mouth_right",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_pinky",
    "right_pinky",
    "left_index",
    "right_index",
    "left_thumb",
    "right_thumb",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_heel",
    "right_heel",
    "left_foot_index",
    "right_foot_index",
];

/// The BlazePose landmark of each COCO-17 keypoint.
const COCO_TO_BLAZEPOSE: [usize; 17] = [0, 2, 5, 7, 8, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28];
/// Foot correspondences: the model's keypoint name, its slot in [`foot_vertices`], the landmark.
/// BlazePose's foot_index is the tip of the second toe; the big toe is the model's nearest point.
const FEET: [(&str, usize, usize); 4] =
    [("left_heel", 2, 29), ("right_heel", 5, 30), ("left_big_toe", 0, 31), ("right_big_toe", 3, 32)];

// Correspondence slots (COCO-17 order first, then FEET).
const NOSE: usize = 0;
const L_EYE: usize = 1;
const R_EYE: usize = 2;
const L_EAR: usize = 3;
const R_EAR: usize = 4;
const L_SHOULDER: usize = 5;
const R_SHOULDER: usize = 6;
const L_HIP: usize = 11;
const R_HIP: usize = 12;

// SMPL joints the analytic start sets.
const PELVIS: usize = 0;
const SPINE: [usize; 3] = [3, 6, 9];
const NECK: usize = 12;
const HEAD: usize = 15;

/// One limb for the analytic start: SMPL joints (upper, middle, lower), correspondence slots of the
/// upper, middle and lower keypoints, the middle joint's flexion axis in the rest frame (a positive
/// rotation about it bends the limb the way it bends), and the foot's (heel, toe) slots for legs.
struct Limb {
    joints: [usize; 3],
    points: [usize; 3],
    hinge: DVec3,
    foot: Option<(usize, usize)>,
}

const LIMBS: [Limb; 4] = [
    // Left arm along +x at rest: the elbow flexes the forearm forward (+z), a rotation about −y.
    Limb { joints: [16, 18, 20], points: [5, 7, 9], hinge: DVec3::NEG_Y, foot: None },
    Limb { joints: [17, 19, 21], points: [6, 8, 10], hinge: DVec3::Y, foot: None },
    // Legs along −y: the knee flexes the shin backwards (−z), a rotation about +x.
    Limb { joints: [1, 4, 7], points: [11, 13, 15], hinge: DVec3::X, foot: Some((17, 19)) },
    Limb { joints: [2, 5, 8], points: [12, 14, 16], hinge: DVec3::X, foot: Some((18, 20)) },
];

/// The joints the fit moves, root first. Toes, wrists and hands are not fitted and stay at rest
/// (their pose values are 0): no landmark the model can match sees them (BlazePose's hand
/// landmarks have no counterpart on the model; its foot_index is matched rigidly to the foot),
/// and dropping their 18 unknowns makes each Levenberg-Marquardt step about twice as fast.
pub const FITTED_JOINTS: [usize; 18] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 12, 13, 14, 15, 16, 17, 18, 19];

/// Per SMPL joint, the prior weight λ_j (m² per rad²) pulling its axis-angle towards zero. 1e-4
/// means 0.1 rad costs as much as a 1 mm residual: enough to pick one answer where the landmarks
/// leave a tie (a straight limb's twist), too little to bend a pose they do constrain. The spine
/// and collars get [`SPINE_PRIOR`]: only the hips and shoulders bound the torso, so how a bend
/// splits between the pelvis, the three spine joints and the collars is nearly free, and a weak
/// prior lets centimetre noise buy centimetres of spine curl. Neck and head split the face's
/// turn. The root (orientation) has none; joints not in [`FITTED_JOINTS`] are not fitted.
pub const PRIOR: [f64; NUM_JOINTS] = [
    0.0,
    1e-4,
    1e-4,
    SPINE_PRIOR,
    1e-4,
    1e-4,
    SPINE_PRIOR,
    1e-4,
    1e-4,
    SPINE_PRIOR,
    0.0,
    0.0,
    1e-3,
    SPINE_PRIOR,
    SPINE_PRIOR,
    1e-3,
    1e-4,
    1e-4,
    1e-4,
    1e-4,
    0.0,
    0.0,
    0.0,
    0.0,
];
/// The spine's and collars' prior weight (m² per rad²; 0.1 rad ≈ a 4.5 mm residual).
pub const SPINE_PRIOR: f64 = 2e-3;
/// Huber's knee, metres: residuals beyond it count linearly. BlazePose's metric landmarks are good
/// to a few centimetres; a landmark 5 cm or more off is more likely wrong than informative.
pub const HUBER_M: f64 = 0.05;
/// Levenberg-Marquardt iterations at most (each: FK, Jacobian, normal equations, one N×N
/// Cholesky per trial step). Typical fits stop after 4 to 11.
pub const MAX_ITERATIONS: usize = 30;
/// An iteration gaining less than this fraction of the cost ends the fit.
const STOP_GAIN: f64 = 1e-4;
/// Visibility at or above which a landmark counts as `used` and enters the analytic start.
pub const VISIBLE: f64 = 0.5;
/// Size factors outside this range are clamped: no person is a quarter or four times the mean.
const SIZE_RANGE: (f64, f64) = (0.25, 4.0);
/// Landmarks farther than this from the hips (metres) are treated as missing.
const MAX_COORD_M: f64 = 10.0;
/// Regressor crumbs whose worst-case displacement is below this (metres) are folded (see `new`).
const FOLD_BELOW_M: f64 = 5e-4;
/// Unknowns: root increment (3), the other fitted joints' axis-angle (51), size factor (1).
const N: usize = 3 * FITTED_JOINTS.len() + 1;
/// The size factor's unknown.
const SIZE: usize = N - 1;
/// Where each correspondence's three residual rows go in the Jacobian's columns: grouped by limb
/// (face, left arm, right arm, hips, left leg, right leg), so that a limb joint's column is
/// non-zero over one short run of rows.
const ROW_ORDER: [usize; 21] = [0, 1, 2, 3, 4, 5, 8, 6, 9, 7, 10, 11, 12, 13, 17, 14, 18, 15, 19, 16, 20];
/// Residual rows at most: 3 per correspondence.
const MAX_ROWS: usize = 3 * (COCO_TO_BLAZEPOSE.len() + FEET.len());

/// The pose column (0..72) of unknown u < SIZE.
const fn column(u: usize) -> usize {
    3 * FITTED_JOINTS[u / 3] + u % 3
}
/// A whisper of a prior on the size factor (towards 1), so that it stays determined when every
/// landmark's weight is near zero.
const SIZE_PRIOR: f64 = 1e-6;

/// BlazePose's world landmarks of one person.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Landmarks {
    /// The 33 positions in metres, hip-centred (BlazePose's origin between the hips), camera axes
    /// (x right, y down, z away from the camera).
    pub points_m: [DVec3; NUM_LANDMARKS],
    /// The 33 visibilities in [0, 1] (the sigmoid of BlazePose's logit).
    pub visibility: [f64; NUM_LANDMARKS],
}

/// The fitted pose of one person.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSolution {
    /// 72 axis-angle values at β = 0: global orientation (camera frame) first, each angle in [0, π].
    pub pose: [f64; NUM_POSE_PARAMS],
    /// The landmarks' size relative to the mean model (hip-centred keypoints scaled by it match the
    /// landmarks). BlazePose's metric scale is approximate: treat this as a hint, not a height.
    pub size_ratio: f64,
    /// Root mean square of |s·(k − h) − (l − h_l)|, metres, over the `used` correspondences; 0 when
    /// none was used.
    pub rms_error_m: f64,
    /// Correspondences with a finite landmark of visibility ≥ [`VISIBLE`] (at most 21).
    pub used: usize,
    /// Levenberg-Marquardt iterations run.
    pub iterations: usize,
}

/// Why a person's landmarks cannot be fitted.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum IkError {
    /// The torso (both hips and both shoulders) anchors the analytic start.
    #[error("landmark {index} ({name}) is not a finite position within 10 m of the hips")]
    MissingAnchor { index: usize, name: &'static str },
    #[error("degenerate landmarks: {reason}")]
    Degenerate { reason: &'static str },
}

/// The weight of a landmark of visibility v: v·σ((v − 0.5)·20), which keeps confident landmarks
/// at about their visibility and fades those below [`VISIBLE`] smoothly towards zero (0.25 at 0.5,
/// 0.005 at 0.3). Non-finite visibility counts as zero.
pub fn visibility_weight(v: f64) -> f64 {
    if !v.is_finite() {
        return 0.0;
    }
    let v = v.clamp(0.0, 1.0);
    v / (1.0 + (-(v - VISIBLE) * 20.0).exp())
}

/// One keypoint's moment on one joint: k += R_j·o + c·t_j.
#[derive(Debug, Clone, Copy)]
struct Moment {
    joint: usize,
    c: f64,
    o: DVec3,
}

/// Precomputed correspondences of one body model; [`IkSolver::solve`] fits one person.
#[derive(Debug, Clone)]
pub struct IkSolver {
    /// Per correspondence: the BlazePose landmark it matches.
    landmark: Vec<usize>,
    /// Per correspondence: its moments (module doc).
    moments: Vec<Vec<Moment>>,
    parents: [usize; NUM_JOINTS],
    /// [24] rest joints at β = 0, canonical frame, metres.
    rest_joints: [DVec3; NUM_JOINTS],
    /// Per correspondence: the rest-pose keypoint, canonical frame, metres.
    rest_points: Vec<DVec3>,
}

/// A keypoint as weighted sources.
enum Source {
    Joint(usize),
    Vertex(usize),
}

impl IkSolver {
    /// Builds the correspondences for `model` at its mean shape. Fails when the model cannot place
    /// COCO-17 keypoints; a model without foot keypoints is used without the four foot landmarks.
    pub fn new(model: &BodyModel) -> Result<Self, BodyError> {
        let coco = JointSet::coco17(model)?;
        let mut rows: Vec<Vec<(Source, f64)>> = coco_rows(&coco);
        let mut landmark = COCO_TO_BLAZEPOSE.to_vec();
        let named = |name: &str| model.keypoint_names.iter().position(|n| n == name);
        let feet_vertices = foot_vertices(model);
        for (name, slot, lm) in FEET {
            let row = match (model.keypoint_regressor(), named(name)) {
                (Some(reg), Some(r)) if r < reg.num_rows() => {
                    reg.row(r).map(|(v, w)| (Source::Vertex(v), w)).collect()
                }
                _ => match &feet_vertices {
                    Some(ids) => vec![(Source::Vertex(ids[slot] as usize), 1.0)],
                    None => break,
                },
            };
            rows.push(row);
            landmark.push(lm);
        }
        if landmark.len() != COCO_TO_BLAZEPOSE.len() + FEET.len() {
            // All four feet or none: the analytic start reads them as pairs.
            rows.truncate(COCO_TO_BLAZEPOSE.len());
            landmark.truncate(COCO_TO_BLAZEPOSE.len());
        }

        let rest_joints: [DVec3; NUM_JOINTS] = model.rest_joints(&[]).try_into().map_err(|_| {
            BodyError::Unsupported { what: format!("body model {:?} does not have 24 joints", model.name) }
        })?;
        let mut parents = [usize::MAX; NUM_JOINTS];
        parents.copy_from_slice(&model.parents()[..NUM_JOINTS]);
        let mut moments = Vec::with_capacity(rows.len());
        let mut rest_points = Vec::with_capacity(rows.len());
        for row in &rows {
            let mut c = [0.0; NUM_JOINTS];
            let mut o = [DVec3::ZERO; NUM_JOINTS];
            for &(ref source, w) in row {
                match *source {
                    Source::Joint(j) => c[j] += w,
                    Source::Vertex(v) => {
                        let x = model.shaped_vertex(v, &[]);
                        for (j, s) in model.skinning().row(v) {
                            c[j] += w * s;
                            o[j] += (x - rest_joints[j]) * (w * s);
                        }
                    }
                }
            }
            // A learned regressor leaves crumbs of weight on joints across the body, each of which
            // would add three columns to the keypoint's Jacobian row. A crumb of weight c moves with
            // its joint instead of the keypoint's main joint, an error of at most c × 2 m (twice
            // the body's span): crumbs below FOLD_BELOW_M (0.5 mm) move to the main joint, keeping
            // the rest-pose point exact.
            let main = (0..NUM_JOINTS).max_by(|&a, &b| c[a].abs().total_cmp(&c[b].abs())).unwrap_or(PELVIS);
            for j in 0..NUM_JOINTS {
                if j != main && c[j].abs() * 2.0 < FOLD_BELOW_M && o[j].length() * 2.0 < FOLD_BELOW_M {
                    let (cj, oj) = (c[j], o[j]);
                    o[main] += oj + (rest_joints[j] - rest_joints[main]) * cj;
                    c[main] += cj;
                    (c[j], o[j]) = (0.0, DVec3::ZERO);
                }
            }
            let m: Vec<Moment> = (0..NUM_JOINTS)
                .filter(|&j| c[j] != 0.0 || o[j] != DVec3::ZERO)
                .map(|j| Moment { joint: j, c: c[j], o: o[j] })
                .collect();
            rest_points.push(m.iter().map(|m| m.o + rest_joints[m.joint] * m.c).sum());
            moments.push(m);
        }
        Ok(Self { landmark, moments, parents, rest_joints, rest_points })
    }

    /// Number of correspondences (21 with feet, 17 without).
    pub fn num_correspondences(&self) -> usize {
        self.landmark.len()
    }

    /// Fits one person's landmarks (module doc: analytic start, then Levenberg-Marquardt).
    /// Non-finite landmarks are ignored; the hips and shoulders must be finite and span a torso.
    pub fn solve(&self, landmarks: &Landmarks) -> Result<IkSolution, IkError> {
        let n = self.landmark.len();
        // Observed points, hip-centred on their own hip keypoints, and weights.
        let mut obs = vec![DVec3::ZERO; n];
        let mut weight = vec![0.0; n];
        let mut visible = vec![false; n];
        for (k, &lm) in self.landmark.iter().enumerate() {
            let p = landmarks.points_m[lm];
            if p.is_finite() && p.abs().max_element() <= MAX_COORD_M {
                obs[k] = p;
                weight[k] = visibility_weight(landmarks.visibility[lm]);
                visible[k] = landmarks.visibility[lm] >= VISIBLE;
            }
        }
        for k in [L_HIP, R_HIP, L_SHOULDER, R_SHOULDER] {
            let lm = self.landmark[k];
            let p = landmarks.points_m[lm];
            if !(p.is_finite() && p.abs().max_element() <= MAX_COORD_M) {
                return Err(IkError::MissingAnchor { index: lm, name: BLAZEPOSE33_NAMES[lm] });
            }
        }
        let hips_obs = (obs[L_HIP] + obs[R_HIP]) * 0.5;
        for p in &mut obs {
            *p -= hips_obs;
        }

        // 1. Analytic start (the anchors whatever their visibility, the rest where visible).
        let (root, pose) = self.analytic_start(&obs, &visible)?;
        let mut state = State { root, pose, size: 1.0 };
        state.size = self.best_size(&state, &obs, &weight);

        // 2. Levenberg-Marquardt.
        let mut cost = self.cost(&state, &self.pose_points(&state), &obs, &weight);
        let mut mu = 1e-4;
        let mut iterations = 0;
        let mut jac = vec![[DVec3::ZERO; NUM_POSE_PARAMS]; n];
        let mut h = vec![0.0; N * N];
        let mut a = vec![0.0; N * N];
        let mut g = [0.0; N];
        let mut columns = Box::new([[0.0; MAX_ROWS]; N]);
        while iterations < MAX_ITERATIONS {
            iterations += 1;
            let points = self.linearise(&state, &mut jac);
            self.normal_equations(&state, &points, &jac, &obs, &weight, &mut columns, &mut h, &mut g);
            let mut accepted = false;
            while mu < 1e6 {
                a.copy_from_slice(&h);
                for i in 0..N {
                    a[i * N + i] += mu * (1.0 + h[i * N + i]);
                }
                let Some(step) = cholesky_solve(&mut a, &g) else {
                    mu *= 8.0;
                    continue;
                };
                let trial = state.stepped(&step);
                let trial_cost = self.cost(&trial, &self.pose_points(&trial), &obs, &weight);
                if trial_cost < cost {
                    let gain = cost - trial_cost;
                    state = trial;
                    cost = trial_cost;
                    mu = (mu / 3.0).max(1e-9);
                    // Stop once an iteration gains less than 0.01 % of the cost: the joints then
                    // move by well under a millimetre (a 100 times tighter stop changes the
                    // tests' joint errors by at most 0.1 mm and costs twice the iterations).
                    accepted = gain > STOP_GAIN * cost && gain > 1e-14;
                    break;
                }
                mu *= 8.0;
            }
            if !accepted {
                break;
            }
        }

        let residuals = self.residuals(&state, &self.pose_points(&state), &obs);
        let (mut sum, mut used) = (0.0, 0);
        for (r, _) in residuals.iter().zip(&visible).filter(|(_, v)| **v) {
            sum += r.length_squared();
            used += 1;
        }
        let mut out = [0.0; NUM_POSE_PARAMS];
        out[..3].copy_from_slice(&axis_angle(&state.root).to_array());
        for j in 1..NUM_JOINTS {
            let r = DVec3::from_slice(&state.pose[3 * j..3 * j + 3]);
            let r = if r.length() > std::f64::consts::PI { axis_angle(&rodrigues(r)) } else { r };
            out[3 * j..3 * j + 3].copy_from_slice(&r.to_array());
        }
        let rms_error_m = if used > 0 { (sum / used as f64).sqrt() } else { 0.0 };
        if !(out.iter().all(|v| v.is_finite()) && state.size.is_finite() && rms_error_m.is_finite()) {
            return Err(IkError::Degenerate { reason: "the fit did not stay finite" });
        }
        Ok(IkSolution { pose: out, size_ratio: state.size, rms_error_m, used, iterations })
    }

    /// Step 1: global rotation (rest → camera) and the 72 local values (root slot unused), from
    /// hip-centred observations; `usable` says which of the non-anchor ones to read.
    fn analytic_start(
        &self,
        obs: &[DVec3],
        usable: &[bool],
    ) -> Result<(DMat3, [f64; NUM_POSE_PARAMS]), IkError> {
        let rest = &self.rest_points;
        let mid = |p: &[DVec3], a: usize, b: usize| (p[a] + p[b]) * 0.5;
        let hip_lr = obs[L_HIP] - obs[R_HIP];
        let up = mid(obs, L_SHOULDER, R_SHOULDER) - mid(obs, L_HIP, R_HIP);
        if hip_lr.length() < 0.01 || up.length() < 0.05 {
            return Err(IkError::Degenerate { reason: "the hips or the torso collapse to a point" });
        }
        let rest_up = mid(rest, L_SHOULDER, R_SHOULDER) - mid(rest, L_HIP, R_HIP);
        let pelvis_obs = frame(hip_lr, up)
            .ok_or(IkError::Degenerate { reason: "the hips' axis is parallel to the torso" })?;
        let pelvis_rest = frame(rest[L_HIP] - rest[R_HIP], rest_up).unwrap_or(DMat3::IDENTITY);
        let root = pelvis_obs * pelvis_rest.transpose();

        let mut local = [DMat3::IDENTITY; NUM_JOINTS];
        // The spine: the shoulders' frame relative to the pelvis, a third per joint.
        let shoulders_obs = frame(obs[L_SHOULDER] - obs[R_SHOULDER], up)
            .ok_or(IkError::Degenerate { reason: "the shoulders' axis is parallel to the torso" })?;
        let shoulders_rest = frame(rest[L_SHOULDER] - rest[R_SHOULDER], rest_up).unwrap_or(DMat3::IDENTITY);
        let torso = root.transpose() * shoulders_obs * shoulders_rest.transpose();
        let third = rodrigues(axis_angle(&torso) / 3.0);
        for j in SPINE {
            local[j] = third;
        }
        let spine3 = root * torso;

        // The head: the face's frame (left-right from the ears or eyes, forward to the nose).
        let pair = [(L_EAR, R_EAR), (L_EYE, R_EYE)].into_iter().find(|&(l, r)| usable[l] && usable[r]);
        if let (Some((l, r)), true) = (pair, usable[NOSE]) {
            let face = |p: &[DVec3]| frame(p[l] - p[r], p[NOSE] - mid(p, l, r));
            if let (Some(f_obs), Some(f_rest)) = (face(obs), face(rest)) {
                let head = spine3.transpose() * f_obs * f_rest.transpose();
                let half = rodrigues(axis_angle(&head) * 0.5);
                local[NECK] = half;
                local[HEAD] = half;
            }
        }

        // Limbs: the parent's global rotation is the root (legs) or spine3 (arms, collars at rest).
        for limb in &LIMBS {
            // The upper point (a shoulder or a hip) is an anchor, always read.
            let [upper, middle, lower] = limb.points;
            if !usable[middle] {
                continue;
            }
            let parent = if limb.foot.is_some() { root } else { spine3 };
            let to_local = parent.transpose();
            let u_rest = (rest[middle] - rest[upper]).normalize_or_zero();
            let f_rest = (rest[lower] - rest[middle]).normalize_or_zero();
            let Some(u_obs) = (to_local * (obs[middle] - obs[upper])).try_normalize() else {
                continue;
            };
            let f_obs =
                usable[lower].then(|| (to_local * (obs[lower] - obs[middle])).try_normalize()).flatten();
            // Twist-free default, then the foot's direction, then the bend plane, each taking over
            // where the previous one is ill-defined.
            let swing = rotation_between(u_rest, u_obs);
            let mut hinge = swing * limb.hinge;
            if let Some((heel, toe)) = limb.foot.filter(|&(h, t)| usable[h] && usable[t]) {
                let forward = to_local * (obs[toe] - obs[heel]);
                let h_foot = forward.normalize_or_zero().cross(u_obs);
                hinge = blend(hinge, h_foot, h_foot.length());
            }
            if let Some(f_obs) = f_obs {
                let h_bend = u_obs.cross(f_obs);
                hinge = blend(hinge, h_bend, h_bend.length());
            }
            let upper_r = match (frame(u_obs, hinge), frame(u_rest, limb.hinge)) {
                (Some(to), Some(from)) => to * from.transpose(),
                _ => swing,
            };
            local[limb.joints[0]] = upper_r;
            let Some(f_obs) = f_obs else { continue };
            let middle_r = rotation_between(f_rest, upper_r.transpose() * f_obs);
            local[limb.joints[1]] = middle_r;
            if let Some((heel, toe)) = limb.foot.filter(|&(h, t)| usable[h] && usable[t] && usable[lower]) {
                let foot = |p: &[DVec3]| frame(p[toe] - p[heel], p[lower] - p[heel]);
                if let (Some(f_obs), Some(f_rest)) = (foot(obs), foot(rest)) {
                    let shin = parent * upper_r * middle_r;
                    local[limb.joints[2]] = shin.transpose() * f_obs * f_rest.transpose();
                }
            }
        }
        let mut pose = [0.0; NUM_POSE_PARAMS];
        for &j in &FITTED_JOINTS[1..] {
            pose[3 * j..3 * j + 3].copy_from_slice(&axis_angle(&local[j]).to_array());
        }
        Ok((root, pose))
    }

    /// The posed keypoints (canonical origin: translation is irrelevant once hip-centred).
    fn pose_points(&self, state: &State) -> Vec<DVec3> {
        let (global_r, global_t) = self.chain(state, None);
        self.moments
            .iter()
            .map(|m| m.iter().map(|m| global_r[m.joint] * m.o + global_t[m.joint] * m.c).sum())
            .collect()
    }

    /// The posed keypoints and their Jacobian `jac[k][c]` = ∂k/∂(unknown c) for the 72 pose
    /// unknowns (0..3 the root's left increment): (R_parent(a)·ω_a,i) × (Σ_sub(a) q − c_sub(a)·t_a),
    /// the sums running over the moments of joint a's subtree (q = R_j·o + c·t_j).
    fn linearise(&self, state: &State, jac: &mut [[DVec3; NUM_POSE_PARAMS]]) -> Vec<DVec3> {
        let mut axes = [[DVec3::ZERO; 3]; NUM_JOINTS];
        let (global_r, global_t) = self.chain(state, Some(&mut axes));
        let mut points = Vec::with_capacity(self.moments.len());
        for (moments, row) in self.moments.iter().zip(jac.iter_mut()) {
            let mut q = [DVec3::ZERO; NUM_JOINTS];
            let mut c = [0.0; NUM_JOINTS];
            for m in moments {
                q[m.joint] += global_r[m.joint] * m.o + global_t[m.joint] * m.c;
                c[m.joint] += m.c;
            }
            // Parents come before children (a model invariant): one backward sweep sums subtrees.
            for j in (1..NUM_JOINTS).rev() {
                let p = self.parents[j];
                q[p] += q[j];
                c[p] += c[j];
            }
            points.push(q[PELVIS]);
            for a in 0..NUM_JOINTS {
                let arm = q[a] - global_t[a] * c[a];
                for i in 0..3 {
                    row[3 * a + i] = axes[a][i].cross(arm);
                }
            }
        }
        points
    }

    /// Global rotations and positions of the 24 joints; with `axes`, each joint's rotation axes
    /// in the camera frame, axes[a][i] = R_parent(a)·vee(∂R_a/∂θ_i · R_aᵀ) (the root's are the
    /// camera axes: it is updated on the left).
    fn chain(
        &self,
        state: &State,
        mut axes: Option<&mut [[DVec3; 3]; NUM_JOINTS]>,
    ) -> ([DMat3; NUM_JOINTS], [DVec3; NUM_JOINTS]) {
        let mut global_r = [DMat3::IDENTITY; NUM_JOINTS];
        let mut global_t = [DVec3::ZERO; NUM_JOINTS];
        global_r[PELVIS] = state.root;
        global_t[PELVIS] = self.rest_joints[PELVIS];
        if let Some(axes) = axes.as_deref_mut() {
            axes[PELVIS] = [DVec3::X, DVec3::Y, DVec3::Z];
        }
        for j in 1..NUM_JOINTS {
            let p = self.parents[j];
            let r = DVec3::from_slice(&state.pose[3 * j..3 * j + 3]);
            let local = if let Some(axes) = axes.as_deref_mut() {
                let (local, d) = rodrigues_with_jacobian(r);
                let lt = local.transpose();
                axes[j] = std::array::from_fn(|i| global_r[p] * vee(&(d[i] * lt)));
                local
            } else {
                rodrigues(r)
            };
            global_r[j] = global_r[p] * local;
            global_t[j] = global_r[p] * (self.rest_joints[j] - self.rest_joints[p]) + global_t[p];
        }
        (global_r, global_t)
    }

    /// Residuals s·(k − h) − l (hip-centred), metres.
    fn residuals(&self, state: &State, points: &[DVec3], obs: &[DVec3]) -> Vec<DVec3> {
        let hips = (points[L_HIP] + points[R_HIP]) * 0.5;
        points.iter().zip(obs).map(|(&p, &l)| (p - hips) * state.size - l).collect()
    }

    /// E (module doc) at `state`.
    fn cost(&self, state: &State, points: &[DVec3], obs: &[DVec3], weight: &[f64]) -> f64 {
        let data: f64 = self
            .residuals(state, points, obs)
            .iter()
            .zip(weight)
            .map(|(r, &w)| if w > 0.0 { w * huber(r.length()) } else { 0.0 })
            .sum();
        data + prior_cost(state)
    }

    /// The Gauss-Newton system of E with iteratively reweighted Huber weights: H (row-major N×N,
    /// lower triangle only) and the gradient g, over the unknowns (root increment, the fitted
    /// joints in [`FITTED_JOINTS`] order, size). The Jacobian is laid out by unknown (`columns`,
    /// rows scaled by √w) so that every entry of H is one contiguous dot product.
    #[allow(clippy::too_many_arguments)]
    fn normal_equations(
        &self,
        state: &State,
        points: &[DVec3],
        jac: &[[DVec3; NUM_POSE_PARAMS]],
        obs: &[DVec3],
        weight: &[f64],
        columns: &mut [[f64; MAX_ROWS]; N],
        h: &mut [f64],
        g: &mut [f64; N],
    ) {
        let hips = (points[L_HIP] + points[R_HIP]) * 0.5;
        let residuals = self.residuals(state, points, obs);
        let root_weight: Vec<f64> = residuals
            .iter()
            .zip(weight)
            .map(|(r, &w)| {
                let e = r.length();
                (w * if e > HUBER_M { HUBER_M / e } else { 1.0 }).max(0.0).sqrt()
            })
            .collect();
        let mut scaled = [0.0; MAX_ROWS];
        let mut range = [(0, 0); N];
        for (u, col) in columns.iter_mut().enumerate() {
            col.fill(0.0);
            let c = if u < SIZE { column(u) } else { 0 };
            let (mut first, mut last) = (MAX_ROWS, 0);
            for k in 0..points.len() {
                let sw = root_weight[k];
                if sw <= 0.0 {
                    continue;
                }
                let d = if u < SIZE {
                    (jac[k][c] - (jac[L_HIP][c] + jac[R_HIP][c]) * 0.5) * state.size
                } else {
                    points[k] - hips
                };
                let r = 3 * ROW_ORDER[k];
                if d != DVec3::ZERO {
                    col[r..r + 3].copy_from_slice(&(d * sw).to_array());
                    first = first.min(r);
                    last = last.max(r + 3);
                }
                if u == 0 {
                    scaled[r..r + 3].copy_from_slice(&(residuals[k] * sw).to_array());
                }
            }
            range[u] = (first, last.max(first));
        }
        // Limb columns are zero outside their limb's rows (ROW_ORDER keeps those together), so
        // each product runs over the overlap of the two columns' non-zero ranges only.
        for u in 0..N {
            let (fu, lu) = range[u];
            g[u] = dot(&columns[u][fu..lu], &scaled[fu..lu]);
            for v in 0..=u {
                let (from, to) = (fu.max(range[v].0), lu.min(range[v].1));
                h[u * N + v] =
                    if from < to { dot(&columns[u][from..to], &columns[v][from..to]) } else { 0.0 };
            }
        }
        for u in 3..SIZE {
            let lambda = PRIOR[FITTED_JOINTS[u / 3]];
            h[u * N + u] += lambda;
            g[u] += lambda * state.pose[column(u)];
        }
        h[SIZE * N + SIZE] += SIZE_PRIOR;
        g[SIZE] += SIZE_PRIOR * (state.size - 1.0);
    }

    /// The size factor minimising the weighted squared residuals of `state`'s pose (closed form),
    /// clamped to [`SIZE_RANGE`].
    fn best_size(&self, state: &State, obs: &[DVec3], weight: &[f64]) -> f64 {
        let points = self.pose_points(state);
        let hips = (points[L_HIP] + points[R_HIP]) * 0.5;
        let (mut num, mut den) = (0.0, 0.0);
        for ((&p, &l), &w) in points.iter().zip(obs).zip(weight) {
            num += w * (p - hips).dot(l);
            den += w * (p - hips).length_squared();
        }
        let s = num / den;
        if s.is_finite() { s.clamp(SIZE_RANGE.0, SIZE_RANGE.1) } else { 1.0 }
    }
}

/// Huber's ρ: e²/2 within [`HUBER_M`], linear beyond.
fn huber(e: f64) -> f64 {
    if e <= HUBER_M { 0.5 * e * e } else { HUBER_M * (e - 0.5 * HUBER_M) }
}

/// ½·Σ_j λ_j·|θ_j|² + ½·λ_s·(s − 1)².
fn prior_cost(state: &State) -> f64 {
    let joints: f64 = (1..NUM_JOINTS)
        .map(|j| PRIOR[j] * DVec3::from_slice(&state.pose[3 * j..3 * j + 3]).length_squared())
        .sum();
    0.5 * joints + 0.5 * SIZE_PRIOR * (state.size - 1.0).powi(2)
}

/// The fit's unknowns.
#[derive(Debug, Clone, Copy)]
struct State {
    /// Global rotation, rest → camera.
    root: DMat3,
    /// 72 axis-angle values; the root's three are unused (`root` holds it).
    pose: [f64; NUM_POSE_PARAMS],
    size: f64,
}

impl State {
    /// Applies a step of the N unknowns (the root's on the left).
    fn stepped(&self, step: &[f64; N]) -> Self {
        let mut out = *self;
        out.root = rodrigues(DVec3::from_slice(&step[..3])) * self.root;
        for (u, d) in step.iter().enumerate().take(SIZE).skip(3) {
            out.pose[column(u)] += d;
        }
        out.size = (self.size + step[SIZE]).clamp(SIZE_RANGE.0, SIZE_RANGE.1);
        out
    }
}

/// COCO-17 rows as (source, weight) lists, read back from the joint set by probing: the set is
/// linear in its joints and support vertices, so evaluating it with unit vectors in three support
/// slots at a time (x, y, z) yields three columns of its weights per call.
fn coco_rows(set: &JointSet) -> Vec<Vec<(Source, f64)>> {
    let mut rows: Vec<Vec<(Source, f64)>> = (0..set.len()).map(|_| Vec::new()).collect();
    let mut joints = vec![DVec3::ZERO; NUM_JOINTS];
    let mut support = vec![DVec3::ZERO; set.support.len()];
    for j in 0..NUM_JOINTS {
        joints[j] = DVec3::X;
        for (row, p) in rows.iter_mut().zip(set.evaluate(&joints, &support)) {
            if p.x != 0.0 {
                row.push((Source::Joint(j), p.x));
            }
        }
        joints[j] = DVec3::ZERO;
    }
    for start in (0..support.len()).step_by(3) {
        let end = (start + 3).min(support.len());
        for (i, s) in support[start..end].iter_mut().enumerate() {
            *s = DVec3::AXES[i];
        }
        for (row, p) in rows.iter_mut().zip(set.evaluate(&joints, &support)) {
            for i in 0..end - start {
                if p[i] != 0.0 {
                    row.push((Source::Vertex(set.support[start + i] as usize), p[i]));
                }
            }
        }
        for s in &mut support[start..end] {
            *s = DVec3::ZERO;
        }
    }
    rows
}

/// The orthonormal frame [x, y, z] with x along `a`, y in the plane of `a` and `b`, z = x × y;
/// `None` when the two are (nearly) parallel or zero.
fn frame(a: DVec3, b: DVec3) -> Option<DMat3> {
    let x = a.try_normalize()?;
    let y = (b - x * b.dot(x)).try_normalize()?;
    if (b - x * b.dot(x)).length() < 1e-6 * b.length().max(1e-12) {
        return None;
    }
    Some(DMat3::from_cols(x, y, x.cross(y)))
}

/// The smallest rotation taking unit `a` to unit `b` (half a turn about a perpendicular axis when
/// they are opposite).
fn rotation_between(a: DVec3, b: DVec3) -> DMat3 {
    let c = a.dot(b);
    if c < -1.0 + 1e-9 {
        return DMat3::from_axis_angle(a.any_orthonormal_vector(), std::f64::consts::PI);
    }
    let k = skew(a.cross(b));
    DMat3::IDENTITY + k + k * k * (1.0 / (1.0 + c))
}

/// `base` replaced by the direction of `other` as `strength` (a sine: |u × f|) grows from 0.1 to
/// 0.3; below 0.1 `other` is too ill-defined to trust.
fn blend(base: DVec3, other: DVec3, strength: f64) -> DVec3 {
    let t = ((strength - 0.1) / 0.2).clamp(0.0, 1.0);
    let t = t * t * (3.0 - 2.0 * t);
    (base * (1.0 - t) + other.normalize_or_zero() * t).normalize_or(base)
}

/// v with [v]× = the antisymmetric part of m.
fn vee(m: &DMat3) -> DVec3 {
    DVec3::new(m.y_axis.z - m.z_axis.y, m.z_axis.x - m.x_axis.z, m.x_axis.y - m.y_axis.x) * 0.5
}

/// Solves A·x = −g in place for a symmetric positive definite A (row-major N×N, lower triangle
/// read); `None` when A is not numerically positive definite.
fn cholesky_solve(a: &mut [f64], g: &[f64; N]) -> Option<[f64; N]> {
    // Row-oriented (Cholesky-Crout): every inner product runs over two contiguous row prefixes.
    for i in 0..N {
        for j in 0..=i {
            let (upper, lower) = a.split_at_mut(i * N);
            let row_i = &mut lower[..N];
            let row_j = if j == i { &row_i[..j] } else { &upper[j * N..j * N + j] };
            let s = row_i[j] - dot(&row_i[..j], row_j);
            if j == i {
                if s.is_nan() || s <= 1e-300 {
                    return None;
                }
                row_i[i] = s.sqrt();
            } else {
                row_i[j] = s / upper[j * N + j];
            }
        }
    }
    let mut x = [0.0; N];
    for i in 0..N {
        x[i] = (-g[i] - dot(&a[i * N..i * N + i], &x[..i])) / a[i * N + i];
    }
    for i in (0..N).rev() {
        let mut s = x[i];
        for k in i + 1..N {
            s -= a[k * N + i] * x[k];
        }
        x[i] = s / a[i * N + i];
    }
    Some(x)
}

/// Σ a_i·b_i with four independent sums over fixed-size chunks, so the additions pipeline (and
/// pair up into SIMD lanes) instead of waiting on each other: the inner loop of the normal
/// equations and the factorisation.
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (ca, ra) = a[..n].as_chunks::<4>();
    let (cb, rb) = b[..n].as_chunks::<4>();
    let mut acc = [0.0; 4];
    for (x, y) in ca.iter().zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    for (x, y) in ra.iter().zip(rb) {
        acc[0] += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solver() -> IkSolver {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz");
        IkSolver::new(&BodyModel::load(&path).unwrap()).unwrap()
    }

    #[test]
    fn keypoint_jacobian_matches_finite_differences() {
        let solver = solver();
        let mut pose = [0.0; NUM_POSE_PARAMS];
        for (i, p) in pose.iter_mut().enumerate() {
            *p = 0.4 * (2.0 * crate::body::synthetic::uniform(77, i as u64) - 1.0);
        }
        let state = State { root: rodrigues(DVec3::new(2.8, 0.3, -0.2)), pose, size: 1.0 };
        let mut jac = vec![[DVec3::ZERO; NUM_POSE_PARAMS]; solver.num_correspondences()];
        let points = solver.linearise(&state, &mut jac);
        for (a, b) in points.iter().zip(solver.pose_points(&state)) {
            assert!(a.distance(b) < 1e-12, "{a} vs {b}");
        }
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for u in 0..SIZE {
            let c = column(u);
            let mut step = [0.0; N];
            step[u] = h;
            let plus = solver.pose_points(&state.stepped(&step));
            step[u] = -h;
            let minus = solver.pose_points(&state.stepped(&step));
            for k in 0..points.len() {
                let fd = (plus[k] - minus[k]) / (2.0 * h);
                let err = (fd - jac[k][c]).length();
                assert!(err < 1e-7, "keypoint {k}, unknown {c}: {fd} vs {}", jac[k][c]);
                worst = worst.max(err);
            }
        }
    }
}
