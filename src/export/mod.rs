//! What `mocap fit` writes: `result.json` (DESIGN §3.2), the scene cloud, and the exports people
//! open elsewhere (DESIGN §3.4): skinned glTF, BVH, NPZ, the overlay video and the top view.

pub mod bvh;
pub mod floor_patch;
mod formats;
pub mod glb;
pub mod npz;
pub mod overlay;
pub mod palette;
pub mod ply;
mod result;
pub mod topview;
pub mod world;

pub use formats::{
    ExportSources, Format, check_exports, remove_other_bvh, write_exports, write_exports_into,
};

pub use result::{CaptureResult, Floor, FrameRange, PersonResult, RESULT_FORMAT, ResultError, SourceFrames};

/// Why an export could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{}: cannot write", path.display())]
    Write {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "the result was made with body model {result:?}, not the {given:?} given (sha256 differs): pass --body-model with the result's model"
    )]
    BodyModel { result: String, given: String },
    #[error("the overlay needs the video the result was made from: pass --video")]
    NoVideo,
    #[error("{}: not the video of this result: {why}", video.display())]
    VideoMismatch { video: std::path::PathBuf, why: String },
    #[error(transparent)]
    Video {
        #[from]
        source: crate::video::VideoError,
    },
}
