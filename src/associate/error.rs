use std::path::PathBuf;

use crate::body::BodyError;

/// Why association failed. Caches read with `observe::read_cache` are already validated; these
/// checks also cover observations built in memory by other code.
#[derive(Debug, thiserror::Error)]
pub enum AssociateError {
    #[error("no 2D poses in the cache: nothing to track")]
    NoPoses,

    #[error("the cache says {expected} frames but has detections for {found}")]
    FrameCount { expected: usize, found: usize },

    #[error("the cache's frame rate {fps} is not a positive number")]
    FrameRate { fps: f64 },

    #[error("the masks have {found} frames, the cache {expected}")]
    MaskFrames { expected: usize, found: usize },

    #[error("frame {frame}, pose {pose}: {found} keypoints, expected 17 (COCO-17)")]
    KeypointCount { frame: usize, pose: usize, found: usize },

    #[error("frame {frame}, body {body}: {reason}")]
    BadBody { frame: usize, body: usize, reason: String },

    #[error("body model {model:?} cannot be projected to COCO-17 keypoints: {source}")]
    BodyModel {
        model: String,
        #[source]
        source: BodyError,
    },

    #[error("cannot write {path}: {source}")]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    #[error("cannot serialise the tracks for {path}: {source}")]
    Serialise {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
}
