//! mocap: scene-aware 3D motion capture of several people from one video.
//!
//! The pipeline, one module per stage, data flowing one way:
//!
//! ```text
//! video ─decode─▶ frames ─perceive─▶ observations ─associate─▶ tracks ─fit─▶ capture ─export─▶ files
//! ```
//!
//! * [`video`]: probing and streaming decode of the input video, camera intrinsics;
//! * [`observe`]: the observation cache that perception writes and the fit reads;
//! * [`body`]: body models (SMPL layout), skinning with analytic gradients, joint sets.

pub mod body;
pub mod observe;
pub mod video;
