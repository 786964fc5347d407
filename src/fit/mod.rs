//! The fit: from an observation cache and its tracks to each person's shape, size, pose and
//! position over the whole video (DESIGN §1).
//!
//! Two methods:
//! * the **baseline** of the paper's comparisons ("ROMP + 2D fitting"): the regressor's pose and
//!   shape, unit scale, and per person-frame translations fitted to the 2D keypoints ([`init`]);
//! * the **full** method, from that start: energy I (joints, depth, silhouette, SMPL prior, scale,
//!   speed) over the whole video with per-person scale and a per-frame depth range, and energy II
//!   (contact, slip, temporal) against the static scene ([`scene`]) once it exists ([`optimize`]).

pub mod energy;
pub mod floor;
pub mod init;
pub mod optimize;
pub mod range_smoothing;
pub mod scene;
pub mod soles;

use std::path::Path;

use thiserror::Error;

use crate::associate::Tracks;
use crate::body::{BodyError, BodyModel, BodyParams, JointSet, Vertices};
use crate::export::{CaptureResult, FrameRange, PersonResult};
use crate::gpu::{DeviceChoice, GpuError, Skinning};
use crate::observe::Observations;
use crate::video::Intrinsics;

fn no_bodies_reason(bodies: usize, people: usize) -> String {
    match (bodies, people) {
        (0, _) => "the cache has no SMPL-regressor bodies (the manifest needs a [regressor])".into(),
        (_, 0) => format!("nobody was tracked, so none of the cache's {bodies} regressor bodies was used"),
        _ => format!(
            "none of the cache's {bodies} regressor bodies matched the 2D poses of the {people} people tracked"
        ),
    }
}

#[derive(Debug, Error)]
pub enum FitError {
    #[error("no person has a regressor body to start from: {}", no_bodies_reason(*.bodies, *.people))]
    NoBodies {
        /// Regressor bodies in the cache, and people tracked.
        bodies: usize,
        people: usize,
    },
    #[error("the floor from the scene cloud needs depth, and the cache has none (use the people's floor)")]
    SceneFloorWithoutDepth,
    #[error(transparent)]
    Body(#[from] BodyError),
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    Result(#[from] crate::export::ResultError),
    #[error(transparent)]
    Ply(#[from] crate::export::ply::PlyError),
    #[error("{}: cannot write the energy log", path.display())]
    Log {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// Where the fit knowingly departs from the authors' code (research/reference-implementation.md)
/// beyond its terms' own departures (`energy::Term::deviations`); both are recorded in every
/// result's provenance.
pub const DEVIATIONS: &[&str] = &[
    "z_far's gradient reaches z_near",
    "bodies posed and rendered over a decimated mesh (about 1 600 vertices)",
];

/// Every departure from the authors' code: the optimiser's, then each term's in registry order.
pub fn deviations() -> Vec<&'static str> {
    let terms = energy::TERMS.iter().flat_map(|t| t.deviations().iter().copied());
    DEVIATIONS.iter().copied().chain(terms).collect()
}

/// A `--camera-height` further than this (relative) from what the stature prior implies is
/// reported: the user's number is used, but one of the two is wrong.
pub const CAMERA_HEIGHT_MARGIN: f64 = 0.15;

/// Which method to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// The paper's full method.
    #[default]
    Full,
    /// "ROMP + 2D fitting": unit scale, only translations fitted to the 2D joints.
    Baseline,
}

/// Whether the regressor's β can be used with this body model: decided by the cache's facts
/// ([`crate::observe::Meta::regressor_betas_usable`]), the same decision association takes.
pub use crate::observe::RegressorBetas;
pub use optimize::FloorFrom;

#[derive(Debug, Clone, PartialEq)]
pub struct FitConfig {
    pub method: Method,
    pub optimize: optimize::OptimizeConfig,
    pub regressor_betas: RegressorBetas,
    /// Write every term's value per iteration to this CSV file (full method).
    pub energy_log: Option<std::path::PathBuf>,
    /// Where the full method's optimisation runs (`--device`).
    pub device: DeviceChoice,
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            method: Method::Full,
            optimize: optimize::OptimizeConfig::default(),
            regressor_betas: RegressorBetas::Auto,
            energy_log: None,
            device: DeviceChoice::default(),
        }
    }
}

/// The camera the fit uses: the cache's intrinsics, else the default 60° over the shorter side.
pub fn camera(obs: &Observations) -> Intrinsics {
    obs.meta.intrinsics.unwrap_or_else(|| Intrinsics::default_for(obs.meta.width, obs.meta.height))
}

/// What a fit produces: the result (SMPL-24 joints posed per person-frame) and, for the full
/// method on a cache with depth, the static scene under the final depth ranges.
pub struct Fitted {
    pub result: CaptureResult,
    pub scene: Option<scene::SceneCloud>,
}

/// Runs the fit and assembles the result.
pub fn fit(
    obs: &Observations,
    tracks: &Tracks,
    model: &BodyModel,
    config: &FitConfig,
) -> Result<Fitted, FitError> {
    fit_with_progress(obs, tracks, model, config, None)
}

/// [`fit`], reporting every iteration of the full method to `progress`.
pub fn fit_with_progress(
    obs: &Observations,
    tracks: &Tracks,
    model: &BodyModel,
    config: &FitConfig,
    progress: Option<optimize::Progress<'_>>,
) -> Result<Fitted, FitError> {
    let calibrated;
    let config = match obs.meta.pose_calibration().ok().flatten() {
        // The cache's 2D pose model says what a confident keypoint is (its confidences are not
        // AlphaPose's); that replaces the reference's 0.5 in the start and in E_joints.
        Some(calibration) => {
            calibrated = FitConfig {
                optimize: optimize::OptimizeConfig {
                    min_confidence: calibration.joint_confidence,
                    ..config.optimize.clone()
                },
                ..config.clone()
            };
            &calibrated
        }
        None => config,
    };
    let k = camera(obs);
    let coco = JointSet::coco17(model)?;
    let use_betas = obs.meta.regressor_betas_usable(model.shape_space(), config.regressor_betas);
    let start: Vec<(usize, init::FittedPerson)> = tracks
        .people
        .iter()
        .enumerate()
        .filter_map(|(n, person)| {
            let size = (obs.meta.width, obs.meta.height);
            init::fit_person(person, model, &coco, &k, size, use_betas, config.optimize.min_confidence)
                .map(|f| (n, f))
        })
        .collect();
    if start.is_empty() {
        return Err(FitError::NoBodies { bodies: tracks.counts.bodies, people: tracks.people.len() });
    }
    let mut result = CaptureResult::new(obs.meta.fps, k, &model.name, &model.sha256);
    result.image_size = Some([obs.meta.width, obs.meta.height]);
    result.source_frames = source_frames(obs);
    result.provenance.insert("regressor_betas_used".into(), serde_json::json!(use_betas));
    let mut solved: Vec<optimize::SolvedPerson> = Vec::new();
    let mut ranges: Option<Vec<(f64, f64)>> = None;
    let mut scene = None;
    match config.method {
        Method::Baseline => {
            result.provenance.insert(
                "method".into(),
                serde_json::json!(
                    "baseline: regressor pose and shape, unit scale, translations fitted to the 2D keypoints"
                ),
            );
            for (n, f) in &start {
                solved.push(optimize::SolvedPerson {
                    id: tracks.people[*n].id,
                    betas: f.betas.clone(),
                    scale: 1.0,
                    frames: f.frames.iter().map(|x| x.index).collect(),
                    pose: f.frames.iter().map(|x| x.pose.clone()).collect(),
                    transl: f.frames.iter().map(|x| x.transl).collect(),
                });
            }
        }
        Method::Full => {
            result.provenance.insert(
                "method".into(),
                serde_json::json!(
                    "energy I (joints, depth, silhouette, smpl prior, scale, speed) and, once the scene exists, \
                     energy II (contact, slip, temporal)"
                ),
            );
            result.provenance.insert("deviations_from_reference".into(), serde_json::json!(deviations()));
            result.provenance.insert("iterations".into(), serde_json::json!(config.optimize.iterations));
            let joints_loss = match config.optimize.joints_robust_scale {
                None => "squared (the reference's)".to_string(),
                Some(scale) => format!("Geman-McClure, sigma {scale} of the person's size in the image"),
            };
            result.provenance.insert("joints_loss".into(), serde_json::json!(joints_loss));
            if obs.depth.is_none() && config.optimize.floor_from == optimize::FloorFrom::Scene {
                return Err(FitError::SceneFloorWithoutDepth);
            }
            if obs.depth.is_none() {
                let silhouette =
                    if obs.masks.is_some() { "the silhouette on the masks' grid" } else { "no silhouette" };
                log::warn!(
                    "the cache has no depth: the floor and everyone's size come from the people's planted feet, the scale from the adults' stature (no depth or scene-contact term; {silhouette})"
                );
            } else if obs.masks.is_none() {
                log::warn!(
                    "the cache has no masks: the full method runs without its depth and silhouette terms"
                );
            }
            let gpu = crate::gpu::shared(config.device)?;
            let skinning = gpu.map(|g| Skinning::new(g, model)).transpose()?;
            let device = skinning
                .as_ref()
                .map_or_else(|| "cpu".to_string(), |s| format!("{}, {}", s.adapter(), s.precision().name()));
            result.provenance.insert("device".into(), serde_json::json!(device));
            let solution = optimize::optimize(
                obs,
                tracks,
                &start,
                model,
                &k,
                use_betas,
                &config.optimize,
                skinning.as_ref(),
                progress,
            )?;
            // The weights as used: the depth's is lowered where the people's floor held the feet.
            let weights: serde_json::Map<String, serde_json::Value> = solution
                .weights
                .iter()
                .map(|(name, weight)| (name.to_owned(), serde_json::json!(weight)))
                .collect();
            result.provenance.insert("weights".into(), serde_json::Value::Object(weights));
            result.timings.insert("iterations_s".into(), serde_json::json!(solution.seconds));
            for (name, value) in solution.times.named() {
                result.timings.insert(name, serde_json::json!(value));
            }
            for (name, value) in &solution.energy {
                result.energy.insert((*name).into(), serde_json::json!(value));
            }
            if let Some(path) = &config.energy_log {
                write_energy_log(path, &solution)
                    .map_err(|source| FitError::Log { path: path.clone(), source })?;
            }
            // Without depth the ranges were never fitted: report the people's span, as the baseline.
            ranges = obs.depth.is_some().then_some(solution.z_range);
            // The people's floor where the fit used it, else the scene cloud's.
            if let (Some(_), Some(cloud)) =
                (solution.people_floor, solution.scene.as_ref().and_then(|s| s.floor_plane()))
            {
                log::info!("the scene cloud's own floor: {}", floor::CameraPose::from_floor(&cloud));
            }
            let floor = match solution.people_floor {
                Some(plane) => Some((plane, "the people's planted feet")),
                None => solution
                    .scene
                    .as_ref()
                    .and_then(|s| s.floor_plane())
                    .map(|plane| (plane, "the scene cloud (RANSAC)")),
            };
            if let Some((plane, source)) = floor {
                result.floor =
                    Some(crate::export::Floor { normal: plane.normal.to_array(), offset: plane.offset });
                let pose = floor::CameraPose::from_floor(&plane);
                result.provenance.insert("camera".into(), serde_json::json!(pose));
                result.provenance.insert("floor_from".into(), serde_json::json!(source));
            }
            let stature_on = config.optimize.weights.get("stature").unwrap_or(0.0) > 0.0;
            let gauge = match (config.optimize.camera_height_m, solution.people_floor.is_some()) {
                (Some(h), true) => Some(format!("the camera height given, {h:.2} m")),
                (None, _) if stature_on => Some(format!(
                    "the stature prior: the adults in view at their likeliest size, each a woman ({:.2} m) or a man ({:.2} m)",
                    floor::ADULT_STATURES_BY_SEX_M[0],
                    floor::ADULT_STATURES_BY_SEX_M[1]
                )),
                _ => None,
            };
            if let Some(gauge) = gauge {
                result.provenance.insert("scale_from".into(), serde_json::json!(gauge));
            }
            if let (Some(given), Some(implied)) =
                (config.optimize.camera_height_m, solution.stature_camera_height_m)
                && (given / implied - 1.0).abs() > CAMERA_HEIGHT_MARGIN
            {
                log::warn!(
                    "--camera-height {given:.2} m disagrees with the people: adults of average stature put the camera \
                     {implied:.2} m above the floor ({:+.0} %); the fit uses {given:.2} m",
                    100.0 * (given / implied - 1.0)
                );
                result.provenance.insert(
                    "camera_height_disagreement".into(),
                    serde_json::json!({"given_m": given, "stature_implies_m": implied}),
                );
            }
            scene = solution.scene;
            solved = solution.people;
        }
    }
    for mut p in solved {
        let track = &tracks.people[p.id].frames;
        carry_to_ends(&mut p, track);
        let observed: Vec<bool> = p.frames.iter().map(|&t| track[t].valid).collect();
        let mut out = PersonResult {
            id: p.id,
            scale: p.scale,
            betas: p.betas.clone(),
            frames: p.frames.clone(),
            pose: p.pose.clone(),
            transl: p.transl.iter().map(|t| t.to_array()).collect(),
            joints: Vec::new(),
            scores: Vec::new(),
            observed,
        };
        for (pose, transl) in p.pose.iter().zip(&p.transl) {
            let params = BodyParams { betas: &p.betas, pose, scale: p.scale, transl: *transl };
            out.joints
                .push(model.forward(&params, Vertices::None).joints.iter().map(|j| j.to_array()).collect());
        }
        out.scores = p
            .frames
            .iter()
            .zip(&out.joints)
            .map(|(&t, joints)| frame_score(&track[t], glam::DVec3::from_array(joints[0])))
            .collect();
        result.people.push(out);
    }
    if let Some(floor) = &result.floor {
        let plane = scene::Plane { normal: floor.normal.into(), offset: floor.offset };
        if let Some(soles) = soles::soles_above_floor(&result.people, model, &plane) {
            result.provenance.insert("feet_above_floor".into(), serde_json::json!(soles));
        }
    }
    result.frames = match ranges {
        Some(r) => r.into_iter().map(|(z_near, z_far)| FrameRange { z_near, z_far }).collect(),
        // The baseline has no scene depth; the range spans its people.
        None => people_ranges(&result.people, obs.meta.num_frames),
    };
    Ok(Fitted { result, scene })
}

/// Per video frame, the depth range its people span (the baseline's, and the full method's
/// without depth). A frame without people takes its nearest neighbour's (the earlier one on a
/// tie): an invented range would be read as a scene depth. Empty when nobody is anywhere.
fn people_ranges(people: &[PersonResult], num_frames: usize) -> Vec<FrameRange> {
    // (nearest, farthest) person depth per frame, in one pass over the person-frames.
    let mut depths = vec![(f64::INFINITY, f64::NEG_INFINITY); num_frames];
    for p in people {
        for (&t, transl) in p.frames.iter().zip(&p.transl) {
            if let Some((near, far)) = depths.get_mut(t) {
                (*near, *far) = (near.min(transl[2]), far.max(transl[2]));
            }
        }
    }
    let spans: Vec<Option<FrameRange>> = depths
        .iter()
        .map(|&(near, far)| {
            near.is_finite().then(|| FrameRange { z_near: near.max(0.1), z_far: far.max(near) + 1.0 })
        })
        .collect();
    // Each frame without people takes the nearest frame with people: the last one before it
    // and the first one after it, the earlier on a tie.
    let mut before = vec![None; num_frames];
    let mut last = None;
    for t in 0..num_frames {
        last = spans[t].map(|_| t).or(last);
        before[t] = last;
    }
    let mut after = None;
    let mut ranges = vec![None; num_frames];
    for t in (0..num_frames).rev() {
        after = spans[t].map(|_| t).or(after);
        let nearest = match (before[t], after) {
            (Some(b), Some(a)) => Some(if t - b <= a - t { b } else { a }),
            (b, a) => b.or(a),
        };
        ranges[t] = nearest.and_then(|n| spans[n]);
    }
    // Nobody anywhere: no ranges at all.
    ranges.into_iter().collect::<Option<Vec<_>>>().unwrap_or_default()
}

/// Solved frames the velocity of [`carry_to_ends`] is measured over.
const CARRY_VELOCITY_FRAMES: usize = 10;

/// The frames association carried to the clip's ends (`associate::coast`: a person the detector
/// missed in its last or first frames) added to a solved person: the root goes on at the velocity
/// of their solved translations over the nearest [`CARRY_VELOCITY_FRAMES`] frames, the pose holds
/// the nearest solved one. Nothing was seen there, so the fit leaves them out (`init::fit_person`)
/// and its result for the frames it solved is the same as without them. `frames` are the
/// person's per-video-frame records: the carried ones have a body and lie outside the solved span.
fn carry_to_ends(person: &mut optimize::SolvedPerson, frames: &[crate::associate::PersonFrame]) {
    let (Some(&first), Some(&last)) = (person.frames.first(), person.frames.last()) else {
        return;
    };
    let n = person.frames.len();
    let velocity = |a: usize, b: usize| {
        let steps = person.frames[b] as f64 - person.frames[a] as f64;
        if steps > 0.0 { (person.transl[b] - person.transl[a]) / steps } else { glam::DVec3::ZERO }
    };
    let (backward, forward) = (
        velocity(0, CARRY_VELOCITY_FRAMES.min(n - 1)),
        velocity(n - 1 - CARRY_VELOCITY_FRAMES.min(n - 1), n - 1),
    );
    let carried = |t: &usize| frames.get(*t).is_some_and(|f| f.body.is_some() && !f.valid);
    let before: Vec<usize> = (0..first).rev().take_while(carried).collect();
    let after: Vec<usize> = (last + 1..frames.len()).take_while(carried).collect();
    let (start, end) = (person.transl[0], person.transl[n - 1]);
    let (first_pose, last_pose) = (person.pose[0].clone(), person.pose[n - 1].clone());
    for t in after {
        person.frames.push(t);
        person.pose.push(last_pose.clone());
        person.transl.push(end + forward * (t as f64 - last as f64));
    }
    for t in before {
        person.frames.insert(0, t);
        person.pose.insert(0, first_pose.clone());
        person.transl.insert(0, start + backward * (t as f64 - first as f64));
    }
}

/// The range within which a root counts as sure as its keypoints ([`frame_score`]), metres.
/// Below the nearest person of a scene it does not change how the scene's frames rank.
const SURE_RANGE_M: f64 = 1.0;

/// A person-frame's confidence that the person is there, at their fitted root, for score-ranked
/// metrics (the root AP): the mean confidence of its observed keypoints, times
/// min(1, [`SURE_RANGE_M`] / the root's range); 0 where the person was not seen (the frame is
/// bridged).
///
/// Why the range: from one camera a body's distance comes from its size in the picture (and its
/// feet on the floor), so a relative error in its size is the same relative error in its range,
/// and the root's error along the ray grows in proportion to the range. Of two people seen as
/// clearly the farther is the less sure in 3D. Ranked by the keypoints alone, the far people of
/// issue #14's hard scenes, whose roots miss by more than 25 cm the most, ranked beside the near
/// ones (README "The score of a 3D root").
fn frame_score(frame: &crate::associate::PersonFrame, root: glam::DVec3) -> f64 {
    if !frame.valid {
        return 0.0;
    }
    let sum: f64 = frame.keypoints.iter().map(|k| f64::from(k[2]).clamp(0.0, 1.0)).sum();
    let seen = sum / frame.keypoints.len() as f64;
    seen * (SURE_RANGE_M / root.length()).min(1.0)
}

/// `iteration,joints,depth,...,total`, one row per iteration.
fn write_energy_log(path: &Path, solution: &optimize::Solution) -> std::io::Result<()> {
    crate::atomic::write_with(path, |out| {
        let names: Vec<&str> = solution.energy.iter().map(|(n, _)| *n).collect();
        writeln!(out, "iteration,{},total", names.join(","))?;
        for (i, row) in solution.history.iter().enumerate() {
            let values: Vec<String> = row.iter().map(|v| format!("{v:.9e}")).collect();
            writeln!(out, "{i},{},{:.9e}", values.join(","), row.iter().sum::<f64>())?;
        }
        Ok(())
    })
}

/// Fails now, not after the whole optimisation, when `dir` (created if missing) or the energy log
/// cannot be written.
pub fn check_outputs(dir: &Path, config: &FitConfig) -> Result<(), FitError> {
    let unwritable =
        |path: &Path, source| crate::export::ResultError::Write { path: path.to_owned(), source };
    std::fs::create_dir_all(dir).map_err(|e| unwritable(dir, e))?;
    let probe = dir.join(format!(".mocap-write-check.{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(|e| unwritable(dir, e))?;
    let _ = std::fs::remove_file(&probe);
    if let Some(log) = &config.energy_log {
        let existed = log.exists();
        std::fs::OpenOptions::new()
            .append(true)
            .create(true)
            .open(log)
            .map_err(|source| FitError::Log { path: log.clone(), source })?;
        if !existed {
            let _ = std::fs::remove_file(log);
        }
    }
    Ok(())
}

/// Which video frames the cache holds, as perception recorded it (`None` for synthetic caches).
fn source_frames(obs: &Observations) -> Option<crate::export::SourceFrames> {
    let frames = obs.meta.extra.get("perception")?.get("source_frames")?;
    serde_json::from_value(frames.clone()).ok().filter(|f: &crate::export::SourceFrames| f.stride >= 1)
}

/// Writes `result.json` and, when there is a scene, `scene.ply` (coloured by height, as the
/// cache has no colours) into `dir` (created if needed) as one set: both appear or neither.
/// Returns the paths written.
pub fn write_outputs(dir: &Path, fitted: &Fitted) -> Result<Vec<std::path::PathBuf>, FitError> {
    let staging = crate::atomic::Staging::new(dir)
        .map_err(|source| crate::export::ResultError::Write { path: dir.to_owned(), source })?;
    let names = write_outputs_into(&staging, fitted)?;
    let written = staging
        .publish(&names)
        .map_err(|(path, source)| crate::export::ResultError::Write { path, source })?;
    if !names.iter().any(|n| n == "scene.ply") {
        // An earlier run's scene would be taken for this one's.
        let _ = std::fs::remove_file(dir.join("scene.ply"));
    }
    Ok(written)
}

/// Writes `result.json` and `scene.ply` (when there is a scene) into `staging` and returns the
/// names to publish.
pub fn write_outputs_into(
    staging: &crate::atomic::Staging,
    fitted: &Fitted,
) -> Result<Vec<String>, FitError> {
    fitted.result.write(&staging.path("result.json"))?;
    let mut names = vec!["result.json".to_string()];
    if let Some(cloud) = fitted.scene_cloud() {
        crate::export::ply::write_ply(&staging.path("scene.ply"), &cloud.points, cloud.colors.as_deref())?;
        names.push("scene.ply".into());
    }
    Ok(names)
}

impl Fitted {
    /// What scene.ply holds: the scene cloud coloured by height (the cache has no colours) and
    /// the floor patch under the people; `None` when there is neither.
    pub fn scene_cloud(&self) -> Option<crate::export::ply::PlyCloud> {
        let (mut points, mut colors) = match self.scene.as_ref() {
            Some(scene) => {
                (scene.points.clone(), crate::export::ply::height_colors(&scene.points, scene.gravity()))
            }
            None => (Vec::new(), Vec::new()),
        };
        if let Some(floor) = &self.result.floor {
            let pelvises: Vec<glam::DVec3> = self
                .result
                .people
                .iter()
                .flat_map(|p| {
                    p.joints.iter().filter_map(|joints| joints.first()).map(|j| glam::DVec3::from_array(*j))
                })
                .collect();
            let patch = crate::export::floor_patch::floor_patch(floor, &pelvises);
            colors.extend(std::iter::repeat_n(crate::export::floor_patch::FLOOR_COLOR, patch.len()));
            points.extend(patch);
        }
        (!points.is_empty()).then_some(crate::export::ply::PlyCloud { points, colors: Some(colors) })
    }

    /// The result of a capture with nobody in it: no people, `why` in the provenance.
    pub fn nobody(obs: &Observations, model: &BodyModel, why: &str) -> Self {
        let mut result = CaptureResult::new(obs.meta.fps, camera(obs), &model.name, &model.sha256);
        result.image_size = Some([obs.meta.width, obs.meta.height]);
        result.source_frames = source_frames(obs);
        result.provenance.insert("people".into(), serde_json::json!(why));
        Self { result, scene: None }
    }

    /// How far the fitted feet are from the fitted floor (`provenance.feet_above_floor`), when
    /// there is a floor and somebody on it.
    pub fn feet_above_floor(&self) -> Option<soles::SoleHeights> {
        serde_json::from_value(self.result.provenance.get("feet_above_floor")?.clone()).ok()
    }

    /// The camera's height, tilt and roll against the fitted floor, when there is one.
    pub fn camera_pose(&self) -> Option<floor::CameraPose> {
        self.result.floor.as_ref().map(|f| {
            floor::CameraPose::from_floor(&scene::Plane { normal: f.normal.into(), offset: f.offset })
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_without_people_takes_its_neighbours_range_not_an_invented_one() {
        let person = |frames: Vec<usize>, z: Vec<f64>| PersonResult {
            id: 0,
            scale: 1.0,
            betas: Vec::new(),
            pose: vec![Vec::new(); frames.len()],
            transl: z.iter().map(|&z| [0.0, 0.0, z]).collect(),
            joints: Vec::new(),
            scores: vec![1.0; frames.len()],
            observed: vec![true; frames.len()],
            frames,
        };
        // People in frames 2 and 3 (and a second person in 3) of six.
        let people = [person(vec![2, 3], vec![4.0, 4.5]), person(vec![3], vec![6.0])];
        let ranges = people_ranges(&people, 6);
        let at = |t: usize| (ranges[t].z_near, ranges[t].z_far);
        assert_eq!(at(2), (4.0, 5.0));
        assert_eq!(at(3), (4.5, 7.0));
        assert_eq!((at(0), at(1)), (at(2), at(2)), "before anyone: the first frame with people");
        assert_eq!((at(4), at(5)), (at(3), at(3)), "after everyone: the last frame with people");
        assert!(people_ranges(&[], 4).is_empty());
    }

    #[test]
    fn a_root_scores_its_keypoints_confidence_less_the_farther_it_is() {
        let seen = |valid: bool| crate::associate::PersonFrame {
            valid,
            detection: None,
            keypoints: [[0.0, 0.0, 0.8]; 17],
            bbox: [0.0; 4],
            body: None,
            body_filled: false,
            body_frame: None,
            body_distance_px: None,
            instances: Vec::new(),
        };
        let at = |z: f64| glam::DVec3::new(0.3, -0.2, z);
        let (near, far) = (frame_score(&seen(true), at(0.5)), frame_score(&seen(true), at(8.0)));
        assert!((near - 0.8).abs() < 1e-6, "within the sure range the keypoints' confidence: {near}");
        assert!((far - 0.8 / at(8.0).length()).abs() < 1e-6, "{far}");
        assert!(far < frame_score(&seen(true), at(4.0)) && far > 0.0);
        assert_eq!(frame_score(&seen(false), at(0.5)), 0.0, "a bridged frame is below every observed one");
    }

    #[test]
    fn the_frames_carried_to_the_clips_ends_go_on_at_the_solved_velocity() {
        let record = |valid: bool, body: bool| crate::associate::PersonFrame {
            valid,
            detection: None,
            keypoints: [[0.0; 3]; 17],
            bbox: [0.0; 4],
            body: body.then(|| crate::observe::BodyEstimate {
                pose: vec![0.0; 72],
                betas: vec![0.0; 10],
                camera: crate::observe::BodyCamera::Translation { t: [0.0, 0.0, 5.0] },
                bbox: [0.0; 4],
                score: 1.0,
                pose_index: None,
            }),
            body_filled: !valid,
            body_frame: None,
            body_distance_px: None,
            instances: Vec::new(),
        };
        // Seen in frames 2..=6 of 10, carried in 0, 1, 7 and 8; frame 9 has no body (they left).
        let frames: Vec<_> = (0..10).map(|t| record((2..=6).contains(&t), t < 9)).collect();
        let at = |x: f64| glam::DVec3::new(x, 0.0, 5.0);
        let mut person = optimize::SolvedPerson {
            id: 0,
            betas: Vec::new(),
            scale: 1.0,
            frames: (2..=6).collect(),
            pose: (2..=6).map(|t| vec![t as f64; 72]).collect(),
            transl: (2..=6).map(|t| at(0.1 * t as f64)).collect(),
        };
        carry_to_ends(&mut person, &frames);
        assert_eq!(person.frames, (0..=8).collect::<Vec<_>>());
        for (&t, g) in person.frames.iter().zip(&person.transl) {
            assert!((g.x - 0.1 * t as f64).abs() < 1e-12, "frame {t}: {g}");
        }
        assert_eq!((person.pose[0][0], person.pose[8][0]), (2.0, 6.0), "the nearest solved pose held");
    }
}
