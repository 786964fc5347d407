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
//! | footing.wgsl `lowest`      | [`LowestVertex::lowest`] | `fit::energy::contact::lowest`          |
//! | ground.wgsl `ground`       | [`GroundTerms::evaluate`] | `fit::energy::floor::energy`, `slip::energy` |
//! | temporal.wgsl `values`     | [`TemporalTerm::evaluate`] | `fit::energy::temporal::energy` (value) |
//! | temporal.wgsl `gradients`  | [`TemporalTerm::evaluate`] | the same, its gradients per pair in turn |
//!
//! What runs on the GPU today, for all of an iteration's person-frames in passes of one dispatch
//! each: the skinning of every posed body, forward and backward; on the posed vertices the
//! forward pass leaves on the device, the joints term (keypoint projection, value and gradient),
//! the temporal term (each pair's value, each body's pose-only gradient), each body's lowest
//! vertex along gravity (the footing of the contact, floor and slip terms) and, on the people's
//! floor, the floor and slip terms themselves; and the optimiser's
//! step, whose squares and momentum stay on the device. The kinematic chain, the other terms and
//! the rasteriser stay on the CPU, so each iteration uploads the bodies and reads back their
//! vertices, the terms' gradients, the lowest vertices and the vertex sums, and sends the gradient and the state
//! vector for the step and reads the new state.
//!
//! Shared by the dispatchers: [`Precision`] (every kernel is written once, in `real`, and
//! compiled in f64 where the adapter has it) and `compute` (pipelines, buffers, read-back).

mod compute;
mod device;
mod error;
mod footing;
mod ground;
mod joints;
mod precision;
mod rmsprop;
mod skinning;
mod temporal;

pub use device::{DeviceChoice, Gpu, shared};
pub use error::GpuError;
pub use footing::{LowestVertex, SHADER as FOOTING_SHADER};
pub use ground::{Ground, GroundBody, GroundGradient, GroundTerms, SHADER as GROUND_SHADER};
pub use joints::{JointsFrame, JointsGradient, JointsTerm, SHADER as JOINTS_SHADER};
pub use precision::Precision;
pub use rmsprop::{RmsPropOnGpu, SHADER as RMSPROP_SHADER};
pub use skinning::{DevicePosed, SHADER as SKINNING_SHADER, Skinning};
pub use temporal::{SHADER as TEMPORAL_SHADER, TemporalBody, TemporalGradients, TemporalTerm};
