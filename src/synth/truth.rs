//! `gt.json`: the truth of a synthetic scene, in the camera frame of the result format
//! (OpenCV axes, metres), so results can be compared with it directly.

use std::path::Path;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::scene::Rig;
use super::{SynthConfig, SynthError};
use crate::video::Intrinsics;

pub const TRUTH_FORMAT: &str = "mocap-synth-truth";

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Truth {
    pub format: String,
    pub version: u32,
    pub scene: String,
    pub seed: u64,
    pub noise: f64,
    /// The share of keypoints placed confidently wrong (`SynthConfig::outliers`).
    #[serde(default)]
    pub outliers: f64,
    /// Built like the held-out benchmark (`SynthConfig::hard`).
    #[serde(default)]
    pub hard: bool,
    pub fps: f64,
    pub width: u32,
    pub height: u32,
    pub intrinsics: Intrinsics,
    pub camera: CameraTruth,
    /// The floor as n·x + d = 0 in the camera frame, n pointing up (against gravity).
    pub floor: Plane,
    pub people: Vec<PersonTruth>,
    pub frames: Vec<FrameTruth>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CameraTruth {
    pub height_m: f64,
    pub tilt_deg: f64,
    #[serde(default)]
    pub roll_deg: f64,
    /// Rows: the camera's x, y, z axes in world coordinates (world: y up, floor y = 0).
    pub world_to_camera: [[f64; 3]; 3],
    pub position_world: [f64; 3],
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Plane {
    pub normal: [f64; 3],
    pub offset: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FrameTruth {
    pub time_s: f64,
    /// Nearest and farthest depth in view (metres): the z range eq. 3 needs.
    pub z_near: f64,
    pub z_far: f64,
}

/// One person: shape and size, and per frame pose, translation and joints (Ṽ = s·LBS(θ, β) + Γ).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PersonTruth {
    pub id: usize,
    pub preset: String,
    pub betas: Vec<f64>,
    pub scale: f64,
    /// Standing height (rest pose) including scale, metres.
    pub height_m: f64,
    /// [T][72] axis-angle, camera frame.
    pub pose: Vec<Vec<f64>>,
    /// [T][3] metres.
    pub transl: Vec<[f64; 3]>,
    /// [T][24][3] SMPL-24 joints, camera frame, metres.
    pub joints: Vec<Vec<[f64; 3]>>,
    /// [T][17][2] exact COCO-17 projections, original pixels.
    pub keypoints_px: Vec<Vec<[f64; 2]>>,
    /// [T] how many of the 17 keypoints are visible (in frame and not hidden).
    pub visible_keypoints: Vec<usize>,
}

/// One person in one frame, as the renderer produced it.
pub(super) struct PersonFrame {
    pub pose: Vec<f64>,
    pub transl: [f64; 3],
    pub joints: Vec<[f64; 3]>,
    pub keypoints_px: Vec<[f64; 2]>,
    pub visible: usize,
}

impl PersonTruth {
    pub(super) fn new(id: usize, preset: &str, betas: &[f64], scale: f64, height_m: f64) -> Self {
        Self {
            id,
            preset: preset.to_owned(),
            betas: betas.to_vec(),
            scale,
            height_m,
            pose: Vec::new(),
            transl: Vec::new(),
            joints: Vec::new(),
            keypoints_px: Vec::new(),
            visible_keypoints: Vec::new(),
        }
    }

    pub(super) fn push(&mut self, frame: PersonFrame) {
        self.pose.push(frame.pose);
        self.transl.push(frame.transl);
        self.joints.push(frame.joints);
        self.keypoints_px.push(frame.keypoints_px);
        self.visible_keypoints.push(frame.visible);
    }
}

impl Truth {
    pub(super) fn new(config: &SynthConfig, scene: &str, rig: &Rig, intrinsics: &Intrinsics) -> Self {
        let r = rig.world_to_camera();
        let up = r * DVec3::Y;
        let origin = rig.to_camera(DVec3::ZERO);
        Self {
            format: TRUTH_FORMAT.into(),
            version: 1,
            scene: scene.into(),
            seed: config.seed,
            noise: config.noise,
            outliers: config.outliers,
            hard: config.hard,
            fps: config.fps,
            width: config.width,
            height: config.height,
            intrinsics: *intrinsics,
            camera: CameraTruth {
                height_m: rig.height_m,
                tilt_deg: rig.tilt_deg,
                roll_deg: rig.roll_deg,
                world_to_camera: [r.row(0).to_array(), r.row(1).to_array(), r.row(2).to_array()],
                position_world: rig.position().to_array(),
            },
            floor: Plane { normal: up.to_array(), offset: -up.dot(origin) },
            people: Vec::new(),
            frames: Vec::new(),
        }
    }

    /// Reads a `gt.json`.
    pub fn read(path: &Path) -> Result<Self, SynthError> {
        let bytes =
            std::fs::read(path).map_err(|source| SynthError::Read { path: path.to_owned(), source })?;
        let bad = |reason: String| SynthError::BadTruth { path: path.to_owned(), reason };
        let truth: Self = serde_json::from_slice(&bytes).map_err(|e| bad(e.to_string()))?;
        if truth.format != TRUTH_FORMAT || truth.version != 1 {
            return Err(bad(format!(
                "format {:?} version {} (expected {TRUTH_FORMAT:?} 1)",
                truth.format, truth.version
            )));
        }
        Ok(truth)
    }

    /// Writes through a temporary file renamed into place.
    pub(super) fn write(&self, path: &Path) -> Result<(), SynthError> {
        let text = serde_json::to_string(self).map_err(std::io::Error::from);
        text.and_then(|t| crate::atomic::write(path, t.as_bytes()))
            .map_err(|source| SynthError::Write { path: path.to_owned(), source })
    }
}
