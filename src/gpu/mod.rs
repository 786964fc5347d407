//! The fit on the GPU (wgpu 30, WGSL kernels in `shaders/`): one context per run
//! ([`Gpu::open`], chosen by `--device`), and one dispatcher per kernel, each with a CPU twin
//! that the parity tests (`tests/gpu_parity.rs`, on Mesa's lavapipe in CI) compare it with.
//!
//! | kernel (shaders/)          | dispatcher            | CPU twin                                   |
//! |----------------------------|-----------------------|--------------------------------------------|
//! | skinning.wgsl `pose`       | [`Skinning::forward`] | `BodyModel::forward_together` (vertex loop) |
//! | skinning.wgsl `records`    | [`Skinning::backward`]| `BodyModel::backward_together` (vertex loop)|
//! | skinning.wgsl `partials`   | [`Skinning::backward`]| the same loop's sums, per block of vertices |
//! | skinning.wgsl `reduce`     | [`Skinning::backward`]| the same loop's sums, blocks added in order |
//!
//! What runs on the GPU today is the skinning of every posed body, forward and backward, for all
//! of an iteration's person-frames in one batch; the kinematic chain, the terms, the rasteriser
//! and the step stay on the CPU, so each iteration uploads the bodies and reads back their
//! vertices and vertex sums.

mod device;
mod error;
mod skinning;

pub use device::{DeviceChoice, Gpu, shared};
pub use error::GpuError;
pub use skinning::{Precision, SHADER as SKINNING_SHADER, Skinning};
