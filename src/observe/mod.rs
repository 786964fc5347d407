//! The observation cache: what perception saw in every frame, on disk, in the format of
//! DESIGN.md §3.1 (documented for users in README.md, "The observation cache").
//!
//! ```text
//! obs/meta.json        format, version, frame count, video size, fps, intrinsics, models used
//! obs/detections.json  per frame: 2D poses, regressor bodies, mask instances
//! obs/depth.npy        [T, Hd, Wd] normalised disparity (float32, or uint16 = value · 65535), optional
//! obs/masks.npy        [T, Hm, Wm] uint8 instance labels (0 = background), optional
//! ```
//!
//! [`CacheWriter`] streams frames to disk and publishes the directory only when it is complete;
//! [`read_cache`] validates everything and names the file and the frame in every error. Both use
//! the same checks ([`validate`]), so a cache the writer accepts is one the reader accepts.

mod error;
mod frames;
mod npy;
mod reader;
mod types;
pub mod validate;
mod writer;

pub use error::CacheError;
pub use frames::{Disparity, Frames};
pub use reader::read_cache;
pub use types::{
    APPEARANCE_BINS, BodyCamera, BodyEstimate, CameraOrigin, FORMAT, FrameDetections, Instance, KEYPOINTS,
    Meta, ModelRecord, ModelSet, NUM_BETAS, NUM_KEYPOINTS, NUM_POSE_PARAMS, Observations,
    POSE_CALIBRATION_KEY, Pose2d, PoseCalibration, RegressorBetas, SMPL_SHAPE_SPACE, VERSION,
};
pub use writer::{CacheSpec, CacheWriter, DepthEncoding, FrameObservation, check_replaceable, write_cache};

/// File names inside a cache directory.
pub const META_FILE: &str = "meta.json";
pub const DETECTIONS_FILE: &str = "detections.json";
pub const DEPTH_FILE: &str = "depth.npy";
pub const MASKS_FILE: &str = "masks.npy";
