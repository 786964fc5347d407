//! The fit: from an observation cache and its tracks to each person's shape, size, pose and
//! position over the whole video (DESIGN §1).
//!
//! What is here so far is the **baseline** of the paper's comparisons ("ROMP + 2D fitting"): the
//! regressor's pose and shape, unit scale, and per person-frame translations fitted to the 2D
//! keypoints ([`init`]); it is also the initialisation of the full method. The full optimisation
//! (depth, silhouette, scale, contact and temporal terms, scene scale) is the next step and is
//! refused with a clear message until it lands.

pub mod init;

use std::path::Path;

use thiserror::Error;

use crate::associate::Tracks;
use crate::body::{BodyError, BodyModel, BodyParams, JointSet, Vertices};
use crate::export::{CaptureResult, FrameRange, PersonResult};
use crate::observe::Observations;
use crate::video::Intrinsics;

#[derive(Debug, Error)]
pub enum FitError {
    #[error("the full optimisation is not implemented yet; run the baseline (--baseline)")]
    FullNotImplemented,
    #[error("no person has a regressor body to start from: the cache needs SMPL-regressor bodies")]
    NoBodies,
    #[error(transparent)]
    Body(#[from] BodyError),
}

/// Which method to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// The paper's full method.
    #[default]
    Full,
    /// "ROMP + 2D fitting": unit scale, only translations fitted to the 2D joints.
    Baseline,
}

/// Whether the regressor's β can be used with this body model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RegressorBetas {
    /// Use them when the regressor speaks the model's shape space: the model is SMPL, or the
    /// cache's regressor id names the model (as synthetic scenes do).
    #[default]
    Auto,
    Use,
    /// The shape spaces differ: start from the model's mean shape (β = 0).
    Ignore,
}

#[derive(Debug, Clone, PartialEq)]
pub struct FitConfig {
    pub method: Method,
    pub regressor_betas: RegressorBetas,
    /// Keypoints below this confidence are left out of the 2D term (the reference: 0.5).
    pub min_confidence: f32,
}

impl Default for FitConfig {
    fn default() -> Self {
        Self { method: Method::Full, regressor_betas: RegressorBetas::Auto, min_confidence: 0.5 }
    }
}

/// The camera the fit uses: the cache's intrinsics, else the default 60° over the shorter side.
pub fn camera(obs: &Observations) -> Intrinsics {
    obs.meta.intrinsics.unwrap_or_else(|| Intrinsics::default_for(obs.meta.width, obs.meta.height))
}

/// Runs the fit and assembles the result (SMPL-24 joints posed per person-frame).
pub fn fit(
    obs: &Observations,
    tracks: &Tracks,
    model: &BodyModel,
    config: &FitConfig,
) -> Result<CaptureResult, FitError> {
    if config.method == Method::Full {
        return Err(FitError::FullNotImplemented);
    }
    let k = camera(obs);
    let coco = JointSet::coco17(model)?;
    let use_betas = match config.regressor_betas {
        RegressorBetas::Use => true,
        RegressorBetas::Ignore => false,
        RegressorBetas::Auto => {
            model.name.to_lowercase().starts_with("smpl")
                || obs.meta.models.regressor.as_ref().is_some_and(|r| r.id.contains(&model.name))
        }
    };
    let mut result = CaptureResult::new(obs.meta.fps, k, &model.name, &model.sha256);
    result.provenance.insert(
        "method".into(),
        serde_json::json!(
            "baseline: regressor pose and shape, unit scale, translations fitted to the 2D keypoints"
        ),
    );
    result.provenance.insert("regressor_betas_used".into(), serde_json::json!(use_betas));
    for person in &tracks.people {
        let Some(people) = init::fit_person(person, model, &coco, &k, use_betas, config.min_confidence)
        else {
            continue;
        };
        let mut out = PersonResult {
            id: person.id,
            scale: 1.0,
            betas: people.betas.clone(),
            frames: Vec::new(),
            pose: Vec::new(),
            transl: Vec::new(),
            joints: Vec::new(),
        };
        for frame in people.frames {
            let params =
                BodyParams { betas: &people.betas, pose: &frame.pose, scale: 1.0, transl: frame.transl };
            let posed = model.forward(&params, Vertices::None);
            out.frames.push(frame.index);
            out.pose.push(frame.pose.clone());
            out.transl.push(frame.transl.to_array());
            out.joints.push(posed.joints.iter().map(|j| j.to_array()).collect());
        }
        result.people.push(out);
    }
    if result.people.is_empty() {
        return Err(FitError::NoBodies);
    }
    // The baseline has no scene depth; the range spans its people.
    result.frames = (0..obs.meta.num_frames)
        .map(|t| {
            let depths: Vec<f64> = result
                .people
                .iter()
                .filter_map(|p| p.frames.iter().position(|&f| f == t).map(|i| p.transl[i][2]))
                .collect();
            let near = depths.iter().copied().fold(f64::INFINITY, f64::min);
            let far = depths.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if near.is_finite() {
                FrameRange { z_near: near.max(0.1), z_far: far.max(near) + 1.0 }
            } else {
                FrameRange { z_near: 1.0, z_far: 10.0 }
            }
        })
        .collect();
    Ok(result)
}

/// Writes `result.json` into `dir` (created if needed).
pub fn write_result(
    dir: &Path,
    result: &CaptureResult,
) -> Result<std::path::PathBuf, crate::export::ResultError> {
    std::fs::create_dir_all(dir)
        .map_err(|source| crate::export::ResultError::Write { path: dir.to_owned(), source })?;
    let path = dir.join("result.json");
    result.write(&path)?;
    Ok(path)
}
