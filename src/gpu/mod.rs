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
//! | joints.wgsl `joints`       | [`JointsTerm::evaluate`] | `fit::energy::joints::person_frame`     |
//! | rmsprop.wgsl `step`        | [`RmsPropOnGpu::step`]| `fit::optimize::RmsProp::step`             |
//!
//! What runs on the GPU today is the skinning of every posed body, forward and backward, for all
//! of an iteration's person-frames in one batch, and the joints term (keypoint projection, value
//! and gradient) on the posed vertices the forward pass left on the device, and the optimiser's
//! step, whose squares and momentum stay on the device; the kinematic chain, the other terms and
//! the rasteriser stay on the CPU, so each iteration uploads the bodies and reads back their
//! vertices, the joints term's gradients and the vertex sums, and sends the gradient and the
//! state vector for the step and reads the new state.
//!
//! Shared by the dispatchers: [`Precision`] (every kernel is written once, in `real`, and
//! compiled in f64 where the adapter has it) and `compute` (pipelines, buffers, read-back).

mod compute;
mod device;
mod error;
mod joints;
mod precision;
mod rmsprop;
mod skinning;

pub use device::{DeviceChoice, Gpu, shared};
pub use error::GpuError;
pub use joints::{JointsFrame, JointsGradient, JointsTerm, SHADER as JOINTS_SHADER};
pub use precision::Precision;
pub use rmsprop::{RmsPropOnGpu, SHADER as RMSPROP_SHADER};
pub use skinning::{DevicePosed, SHADER as SKINNING_SHADER, Skinning};
