//! The cache's data types, serialised exactly as DESIGN.md §3.1 specifies.

use super::frames::{Disparity, Frames};
use serde::{Deserialize, Serialize};

use crate::video::Intrinsics;

pub const FORMAT: &str = "mocap-observations";
pub const VERSION: u32 = 1;
/// The only keypoint layout of version 1.
pub const KEYPOINTS: &str = "coco17";
pub const NUM_KEYPOINTS: usize = 17;
/// SMPL pose: 24 joints × axis-angle, global orientation first.
pub const NUM_POSE_PARAMS: usize = 72;
pub const NUM_BETAS: usize = 10;

/// `meta.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    pub format: String,
    pub version: u32,
    pub num_frames: usize,
    /// Original video size in pixels; every pixel coordinate in the cache is in this frame.
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    /// Original-pixel intrinsics when known (user-given or from a dataset), else `null`.
    pub intrinsics: Option<Intrinsics>,
    pub keypoints: String,
    #[serde(default)]
    pub models: ModelSet,
    /// Anything else a writer records (perception timings, provenance); kept as it is.
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

/// The key of `meta.json` under which perception records [`PoseCalibration`].
pub const POSE_CALIBRATION_KEY: &str = "pose_calibration";

/// What a confident keypoint and a usable pose are for the 2D pose model that wrote the cache.
/// Detectors differ: the reference's AlphaPose gives confident joints above 0.5, MoveNet's
/// confidences are lower and flatter; the association reads these instead of its defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseCalibration {
    /// The pose family these values were chosen for (`movenet-multipose`, ...), for the record.
    pub family: String,
    /// A keypoint counts as confident at or above this.
    pub joint_confidence: f32,
    /// Least extent of a pose's confident keypoints, as a fraction of min(W, H).
    pub min_pose_extent: f32,
}

impl Meta {
    /// The calibration perception recorded, when it did (caches of other writers may not);
    /// an entry that is there but malformed is an error (the reason), not a silent default.
    pub fn pose_calibration(&self) -> Result<Option<PoseCalibration>, String> {
        let Some(value) = self.extra.get(POSE_CALIBRATION_KEY) else { return Ok(None) };
        let calibration: PoseCalibration = serde_json::from_value(value.clone())
            .map_err(|e| format!("meta.json's {POSE_CALIBRATION_KEY} is malformed: {e}"))?;
        let valid = (0.0..=1.0).contains(&calibration.joint_confidence)
            && (0.0..=1.0).contains(&calibration.min_pose_extent);
        if !valid {
            return Err(format!(
                "meta.json's {POSE_CALIBRATION_KEY} needs joint_confidence and min_pose_extent in [0, 1]"
            ));
        }
        Ok(Some(calibration))
    }
}

/// Which model produced each modality; `None` = not observed (or written by another tool that
/// does not say).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ModelSet {
    #[serde(default)]
    pub depth: Option<ModelRecord>,
    #[serde(default)]
    pub pose2d: Option<ModelRecord>,
    #[serde(default)]
    pub regressor: Option<ModelRecord>,
    #[serde(default)]
    pub segment: Option<ModelRecord>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelRecord {
    pub id: String,
    /// Hex SHA-256 of the ONNX file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sha256: Option<String>,
    /// The regressor's record only: the shape space its bodies' β are in — [`SMPL_SHAPE_SPACE`]
    /// for SMPL-parameter regressors, else a body model's [`shape space`] (a synthetic scene's
    /// model, the model a lifter solves on). Read it through [`Meta::regressor_shape_space`],
    /// which also knows what caches written before the field meant.
    ///
    /// [`shape space`]: crate::body::BodyModel::shape_space
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape_space: Option<String>,
}

/// The `shape_space` of SMPL's own β (ROMP, BEV, HMR2, CLIFF and every other SMPL regressor).
pub const SMPL_SHAPE_SPACE: &str = "smpl";

/// The regressor id prefix of synthetic scenes (`mocap synth`).
const SYNTH_ID_PREFIX: &str = "mocap-synth/";

/// Whether the regressor's β may shape the body model: the one decision association (which
/// poses bodies to match them) and the fit (which starts from β̂) both take, through
/// [`Meta::regressor_betas_usable`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RegressorBetas {
    /// Use them when they are in the body model's shape space: the cache's regressor
    /// `shape_space` is the model's (see [`Meta::regressor_shape_space`]).
    #[default]
    Auto,
    /// The user says they are: use them whatever the cache says.
    Use,
    /// The shape spaces differ: the body model's mean shape (β = 0) stands in for them.
    Ignore,
}

impl Meta {
    /// The shape space of the regressor's β: its record's `shape_space`, else (caches written
    /// before the field, or by tools that do not say) what such caches meant: a synthetic
    /// scene's regressor (`mocap-synth/regressor, NAME shape space ...`) spoke the body model
    /// NAME's space (the open body's, in every such cache), and any other regressor SMPL's, as
    /// DESIGN §3.1 specifies the bodies' β.
    pub fn regressor_shape_space(&self) -> &str {
        let Some(record) = &self.models.regressor else { return SMPL_SHAPE_SPACE };
        if let Some(space) = &record.shape_space {
            return space;
        }
        record
            .id
            .strip_prefix(SYNTH_ID_PREFIX)
            .and_then(|rest| rest.strip_prefix("regressor, "))
            .and_then(|rest| rest.split_once(" shape space"))
            .map_or(SMPL_SHAPE_SPACE, |(name, _)| name)
    }

    /// Whether the regressor's β are used with a body model whose shape space is
    /// `model_shape_space` ([`crate::body::BodyModel::shape_space`]): as `choice` says, and
    /// for [`RegressorBetas::Auto`] when the two shape spaces are the same.
    pub fn regressor_betas_usable(&self, model_shape_space: &str, choice: RegressorBetas) -> bool {
        match choice {
            RegressorBetas::Use => true,
            RegressorBetas::Ignore => false,
            RegressorBetas::Auto => self.regressor_shape_space() == model_shape_space,
        }
    }
}

/// One entry of `detections.json`'s `frames`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameDetections {
    #[serde(default)]
    pub poses: Vec<Pose2d>,
    #[serde(default)]
    pub bodies: Vec<BodyEstimate>,
    /// Mask instances, in the order of their labels in `masks.npy` (label k = instances[k-1]).
    #[serde(default)]
    pub instances: Vec<Instance>,
}

/// A 2D pose: COCO-17 keypoints `[x, y, confidence]` in original pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pose2d {
    pub keypoints: Vec<[f32; 3]>,
    /// `[x0, y0, x1, y1]`, original pixels.
    pub bbox: [f32; 4],
    pub score: f32,
    /// A tracker id from the pose model, when it supplies one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track: Option<u64>,
    /// The person's colours where perception could see them (`perceive::appearance`:
    /// [`APPEARANCE_BINS`] histogram bins, torso then legs, each half summing to 0.5); absent in
    /// synthetic caches, caches from before it, and where too little of the body was seen.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub appearance: Option<Vec<f32>>,
}

impl Pose2d {
    /// A detector's pose: no tracker id, no colours yet (perception adds them at the end).
    pub fn detected(keypoints: Vec<[f32; 3]>, bbox: [f32; 4], score: f32) -> Self {
        Self { keypoints, bbox, score, track: None, appearance: None }
    }
}

/// The length of a pose's `appearance`: per body part (torso, legs) 8 hue bins of the coloured
/// pixels and 4 brightness bins of the grey ones.
pub const APPEARANCE_BINS: usize = 24;

/// An SMPL-parameter regressor's estimate for one person.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyEstimate {
    /// 72 axis-angle values, global orientation first, in the camera frame.
    pub pose: Vec<f32>,
    /// 10 SMPL shape coefficients.
    pub betas: Vec<f32>,
    pub camera: BodyCamera,
    pub bbox: [f32; 4],
    pub score: f32,
    /// Index into the same frame's `poses` when the regressor was run on that pose's crop.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose_index: Option<usize>,
}

/// How the regressor places its body in the image (DESIGN.md §3.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum BodyCamera {
    /// ROMP: u = M/2·(s·X + tx) + W/2, v = M/2·(s·Y + ty) + H/2 with M = max(W, H).
    WeakPerspective {
        s: f32,
        tx: f32,
        ty: f32,
        #[serde(default)]
        origin: CameraOrigin,
    },
    /// HMR: the same relative to the crop's side and centre.
    Crop { s: f32, tx: f32, ty: f32, bbox: [f32; 4] },
    /// Camera-frame translation in metres.
    Translation { t: [f32; 3] },
}

/// What the weak-perspective (X, Y) are relative to.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraOrigin {
    /// The body's posed pelvis joint.
    #[default]
    Pelvis,
    /// The body model's origin (as ROMP itself emits).
    Model,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Instance {
    pub bbox: [f32; 4],
    pub score: f32,
}

/// A whole cache in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Observations {
    pub meta: Meta,
    /// One entry per frame.
    pub detections: Vec<FrameDetections>,
    /// [T, Hd, Wd] normalised disparity in [0, 1], 1 = nearest.
    pub depth: Option<Disparity>,
    /// [T, Hm, Wm] instance labels.
    pub masks: Option<Frames<u8>>,
}

impl Meta {
    /// A version-1 meta block for a video of this size and rate.
    pub fn new(num_frames: usize, width: u32, height: u32, fps: f64) -> Self {
        Self {
            format: FORMAT.to_owned(),
            version: VERSION,
            num_frames,
            width,
            height,
            fps,
            intrinsics: None,
            keypoints: KEYPOINTS.to_owned(),
            models: ModelSet::default(),
            extra: serde_json::Map::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_regressor(id: &str, shape_space: Option<&str>) -> Meta {
        let mut meta = Meta::new(1, 64, 48, 25.0);
        meta.models.regressor =
            Some(ModelRecord { id: id.into(), sha256: None, shape_space: shape_space.map(String::from) });
        meta
    }

    #[test]
    fn the_recorded_shape_space_decides() {
        let meta = with_regressor("mocap-synth/regressor, open-body shape space (noise 1)", Some("kid-body"));
        assert_eq!(meta.regressor_shape_space(), "kid-body");
        assert!(meta.regressor_betas_usable("kid-body", RegressorBetas::Auto));
        assert!(!meta.regressor_betas_usable("open-body", RegressorBetas::Auto));
        assert!(meta.regressor_betas_usable("open-body", RegressorBetas::Use));
        assert!(!meta.regressor_betas_usable("kid-body", RegressorBetas::Ignore));
    }

    #[test]
    fn caches_without_a_shape_space_keep_what_they_meant() {
        // Synthetic scenes before the field named their model in the id; the rest were SMPL.
        let synth = with_regressor("mocap-synth/regressor, open-body shape space (noise 0.5)", None);
        assert_eq!(synth.regressor_shape_space(), "open-body");
        assert!(synth.regressor_betas_usable("open-body", RegressorBetas::Auto));
        assert!(!synth.regressor_betas_usable(SMPL_SHAPE_SPACE, RegressorBetas::Auto));
        let romp = with_regressor("romp-open-body-edition", None);
        assert_eq!(romp.regressor_shape_space(), SMPL_SHAPE_SPACE);
        assert!(!romp.regressor_betas_usable("open-body", RegressorBetas::Auto));
        assert_eq!(Meta::new(1, 64, 48, 25.0).regressor_shape_space(), SMPL_SHAPE_SPACE);
    }

    #[test]
    fn the_choice_reads_as_the_command_line_spells_it() {
        for (text, choice) in
            [("auto", RegressorBetas::Auto), ("use", RegressorBetas::Use), ("ignore", RegressorBetas::Ignore)]
        {
            assert_eq!(serde_json::from_value::<RegressorBetas>(serde_json::json!(text)).unwrap(), choice);
        }
    }
}
