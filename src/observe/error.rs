use std::path::PathBuf;

use thiserror::Error;

/// A cache that cannot be read or written. Every variant names the file, and those about one
/// frame's content name the frame (0-based).
#[derive(Debug, Error)]
pub enum CacheError {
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

    #[error("{}: missing (an observation cache needs meta.json and detections.json)", path.display())]
    Missing { path: PathBuf },

    #[error("{}: not valid JSON", path.display())]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },

    #[error("{}: {reason}", path.display())]
    Malformed { path: PathBuf, reason: String },

    #[error("{}: frame {frame}: {reason}", path.display())]
    MalformedFrame { path: PathBuf, frame: usize, reason: String },

    #[error("{}: not an observation cache (\"format\" is {found}, expected \"mocap-observations\")", path.display())]
    NotObservations { path: PathBuf, found: String },

    #[error("{}: format version {found} is not supported (this mocap reads version 1)", path.display())]
    UnsupportedVersion { path: PathBuf, found: String },

    #[error("{}: \"{field}\": {reason}", path.display())]
    InvalidMeta { path: PathBuf, field: &'static str, reason: String },

    #[error("{}: {reason}", path.display())]
    BadArray { path: PathBuf, reason: String },

    #[error("{}: holds {found} frames but meta.json says {expected}", path.display())]
    FrameCount { path: PathBuf, found: usize, expected: usize },

    #[error("{}: frame {frame}: {what} is not finite", path.display())]
    NonFinite { path: PathBuf, frame: usize, what: String },

    #[error("{}: frame {frame}: {what} = {value} is outside {range}", path.display())]
    OutOfRange { path: PathBuf, frame: usize, what: String, value: f64, range: &'static str },

    #[error("{}: frame {frame}: pose {pose} has {found} keypoints, expected 17 (coco17)", path.display())]
    KeypointCount { path: PathBuf, frame: usize, pose: usize, found: usize },

    #[error("{}: frame {frame}: body {body}: \"{param}\" has {found} values, expected {expected}", path.display())]
    BodyParamLength {
        path: PathBuf,
        frame: usize,
        body: usize,
        param: &'static str,
        found: usize,
        expected: usize,
    },

    #[error("{}: frame {frame}: body {body}: pose_index {index} but the frame has {poses} poses", path.display())]
    PoseIndex { path: PathBuf, frame: usize, body: usize, index: usize, poses: usize },

    #[error("{}: frame {frame}: mask label {label} but the frame has {instances} instances", path.display())]
    MaskLabel { path: PathBuf, frame: usize, label: u8, instances: usize },

    #[error("{}: {reason}", path.display())]
    Refused { path: PathBuf, reason: String },
}

impl CacheError {
    /// The frame the error is about, when it is about one.
    pub fn frame(&self) -> Option<usize> {
        match self {
            Self::MalformedFrame { frame, .. }
            | Self::NonFinite { frame, .. }
            | Self::OutOfRange { frame, .. }
            | Self::KeypointCount { frame, .. }
            | Self::BodyParamLength { frame, .. }
            | Self::PoseIndex { frame, .. }
            | Self::MaskLabel { frame, .. } => Some(*frame),
            _ => None,
        }
    }
}
