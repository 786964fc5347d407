//! `result.json`: per person a shape, a scale and per frame a pose, a translation and the SMPL-24
//! joints, all in the camera frame (OpenCV axes, metres); per frame the depth range.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::video::Intrinsics;

pub const RESULT_FORMAT: &str = "mocap-result";

/// The largest coordinate (metres) a result may hold.
pub const MAX_COORDINATE_M: f64 = 1e6;

#[derive(Debug, Error)]
pub enum ResultError {
    #[error("{}: cannot read", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: cannot write", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not a mocap result: {reason}", path.display())]
    Malformed { path: PathBuf, reason: String },
    /// A person's `scores` that do not give one finite confidence in [0, 1] per frame.
    #[error("{}: person {person}: bad scores: {reason}", path.display())]
    Scores { path: PathBuf, person: usize, reason: String },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodyModelRecord {
    pub name: String,
    pub sha256: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaptureResult {
    pub format: String,
    pub version: u32,
    pub fps: f64,
    pub intrinsics: Intrinsics,
    pub body_model: BodyModelRecord,
    pub people: Vec<PersonResult>,
    pub frames: Vec<FrameRange>,
    /// The video's [width, height] in pixels: the exports' camera and overlay take it. Absent in
    /// results written before it was recorded (the exports then assume the principal point is
    /// the image centre).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image_size: Option<[u32; 2]>,
    /// Which video frames the result's frames are: frame t is video frame start + t·stride (the
    /// cache's `--frames` and `--stride`). Absent for caches that do not come from a video.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source_frames: Option<SourceFrames>,
    /// The floor n·X + offset = 0 in the camera frame (n the upward unit normal; DESIGN §3.3):
    /// from the scene cloud with depth, from the people's planted feet without. `None` when
    /// neither found one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub floor: Option<Floor>,
    /// Final value of each energy term.
    #[serde(default)]
    pub energy: serde_json::Map<String, serde_json::Value>,
    #[serde(default)]
    pub provenance: serde_json::Map<String, serde_json::Value>,
    #[serde(default)]
    pub timings: serde_json::Map<String, serde_json::Value>,
}

/// Where a result's frames lie in its video.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SourceFrames {
    pub start: usize,
    pub stride: usize,
}

/// A plane in the camera frame, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Floor {
    pub normal: [f64; 3],
    pub offset: f64,
}

/// The per-frame depth range of eq. 3, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameRange {
    pub z_near: f64,
    pub z_far: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PersonResult {
    pub id: usize,
    pub scale: f64,
    pub betas: Vec<f64>,
    /// The frames (0-based) this person has values for; the arrays below follow this order.
    pub frames: Vec<usize>,
    /// [F][72] axis-angle, camera frame.
    pub pose: Vec<Vec<f64>>,
    /// [F][3] metres.
    pub transl: Vec<[f64; 3]>,
    /// [F][24][3] SMPL-24 joints, camera frame, metres.
    pub joints: Vec<Vec<[f64; 3]>>,
    /// [F] optional confidence in [0, 1] that this person is really there, at this root, in each
    /// frame; ranks the predictions for the root AP (`eval`). Empty (and left out of the file)
    /// when the fit has none, which the metrics read as 1 everywhere.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub scores: Vec<f64>,
    /// [F] whether the person was seen in each frame (a 2D pose of theirs was matched); `false`
    /// marks a frame the fit filled in between sightings (a bridged gap), whose score is 0, below
    /// every observed frame's. Empty (and left out of the file) when unknown, which readers take
    /// as observed everywhere.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub observed: Vec<bool>,
}

impl CaptureResult {
    pub fn new(fps: f64, intrinsics: Intrinsics, body_name: &str, body_sha256: &str) -> Self {
        Self {
            format: RESULT_FORMAT.into(),
            version: 1,
            fps,
            intrinsics,
            body_model: BodyModelRecord { name: body_name.into(), sha256: body_sha256.into() },
            people: Vec::new(),
            frames: Vec::new(),
            image_size: None,
            source_frames: None,
            floor: None,
            energy: Default::default(),
            provenance: Default::default(),
            timings: Default::default(),
        }
    }

    pub fn read(path: &Path) -> Result<Self, ResultError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ResultError::Read { path: path.to_owned(), source })?;
        let result: Self = serde_json::from_str(&text)
            .map_err(|e| ResultError::Malformed { path: path.to_owned(), reason: e.to_string() })?;
        let malformed = |reason: String| Err(ResultError::Malformed { path: path.to_owned(), reason });
        if let Some(floor) = &result.floor {
            let length = floor.normal.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !(floor.offset.is_finite() && (length - 1.0).abs() < 1e-3) {
                return malformed(format!("the floor {floor:?} is not a unit normal and a finite offset"));
            }
        }
        if result.format != RESULT_FORMAT || result.version != 1 {
            return malformed(format!(
                "format {:?} version {} (expected {RESULT_FORMAT:?} 1)",
                result.format, result.version
            ));
        }
        for p in &result.people {
            let n = p.frames.len();
            let in_video = |t: usize| result.frames.is_empty() || t < result.frames.len();
            if !p.frames.windows(2).all(|w| w[0] < w[1]) || !p.frames.iter().all(|&t| in_video(t)) {
                return malformed(format!(
                    "person {}: frames must increase and lie within the {} video frames",
                    p.id,
                    result.frames.len()
                ));
            }
            if p.pose.len() != n || p.transl.len() != n || p.joints.len() != n {
                return malformed(format!(
                    "person {}: {} frames but {} poses, {} translations, {} joint sets",
                    p.id,
                    n,
                    p.pose.len(),
                    p.transl.len(),
                    p.joints.len()
                ));
            }
            if p.joints.iter().any(|j| j.len() != 24) || p.pose.iter().any(|q| q.len() != 72) {
                return malformed(format!("person {}: poses need 72 values and 24 joints per frame", p.id));
            }
            // Finite and within a thousand kilometres: 1e308 m is finite, but every metric of it
            // overflows.
            let sane = |v: &f64| v.is_finite() && v.abs() <= MAX_COORDINATE_M;
            let finite = p.scale.is_finite()
                && p.scale > 0.0
                && p.transl.iter().flatten().all(sane)
                && p.joints.iter().flatten().flatten().all(sane)
                && p.pose.iter().flatten().all(|v| v.is_finite());
            if !finite {
                return malformed(format!(
                    "person {}: values that are not finite, a scale that is not positive, or positions beyond {MAX_COORDINATE_M:e} m",
                    p.id
                ));
            }
            let bad_scores =
                |reason: String| Err(ResultError::Scores { path: path.to_owned(), person: p.id, reason });
            if !p.scores.is_empty() && p.scores.len() != n {
                return bad_scores(format!("{} scores for {n} frames", p.scores.len()));
            }
            if let Some((i, s)) = p.scores.iter().enumerate().find(|(_, s)| !(0.0..=1.0).contains(*s)) {
                return bad_scores(format!("{s} at frame {} is not a confidence in [0, 1]", p.frames[i]));
            }
            if !p.observed.is_empty() && p.observed.len() != n {
                return malformed(format!(
                    "person {}: {} observed flags for {n} frames",
                    p.id,
                    p.observed.len()
                ));
            }
        }
        Ok(result)
    }

    /// Writes through a temporary file renamed into place.
    pub fn write(&self, path: &Path) -> Result<(), ResultError> {
        let text = serde_json::to_string(self).map_err(std::io::Error::from);
        text.and_then(|t| crate::atomic::write(path, t.as_bytes()))
            .map_err(|source| ResultError::Write { path: path.to_owned(), source })
    }
}
