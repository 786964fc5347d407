//! What `mocap fit` writes: `result.json` (DESIGN §3.2) and, later, the scene cloud, skinned glTF,
//! BVH, overlay video and figures.

pub mod ply;
mod result;

pub use result::{CaptureResult, Floor, FrameRange, PersonResult, RESULT_FORMAT, ResultError};
