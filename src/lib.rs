//! mocap: scene-aware 3D motion capture of several people from one video.
//!
//! The pipeline, one module per stage, data flowing one way:
//!
//! ```text
//! video ─decode─▶ frames ─perceive─▶ observations ─associate─▶ tracks ─fit─▶ capture ─export─▶ files
//! ```
//!
//! * [`video`]: probing and streaming decode of the input video, camera intrinsics;
//! * [`perceive`]: the user's ONNX models through ONNX Runtime, writing the observation cache;
//! * [`observe`]: the observation cache that perception writes and the fit reads;
//! * [`associate`]: people tracked through the video, regressor bodies and masks matched to them;
//! * [`body`]: body models (SMPL layout), skinning with analytic gradients, joint sets;
//! * [`render`]: the rendering primitives the fit and the exports share (rasteriser, depth
//!   fragments, mesh outline and its distance band);
//! * [`synth`]: synthetic scenes with ground truth (tests, benchmarks, the demo);
//! * [`export`]: the result files; [`eval`]: metrics against ground truth;
//! * [`gpu`]: the fit's kernels on the GPU (wgpu), each beside its CPU twin;
//! * [`filter`]: signal filters shared by the stages (the 1€ filter);
//! * [`pipeline`]: the stages chained for `mocap VIDEO`, with the observation cache reused.

pub mod associate;
pub mod atomic;
pub mod body;
pub mod eval;
pub mod export;
pub mod filter;
pub mod fit;
pub mod gpu;
pub mod limits;
pub mod observe;
pub mod perceive;
pub mod pipeline;
pub mod render;
pub mod synth;
pub mod video;
