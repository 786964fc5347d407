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
}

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
