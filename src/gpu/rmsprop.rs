//! The optimiser's step on the GPU (`shaders/rmsprop.wgsl`), the twin of
//! `fit::optimize::RmsProp::step`: the running squares and the momentum live on the device for
//! the whole fit; each step sends the gradient and the state vector (which the fit's gauge moves
//! change on the CPU between steps) and reads the new state back.
//!
//! The vector is split into segments that each fit the adapter's largest binding, so an hour of
//! video steps as well as a clip.

use wgpu::util::DeviceExt;

use super::compute::{ErrorScope, batches, bind, pipelines, run};
use super::device::Gpu;
use super::error::GpuError;
use super::precision::Precision;

/// The WGSL source, in f32.
pub const SHADER: &str = include_str!("../../shaders/rmsprop.wgsl");

const WORKGROUP: usize = 64;

/// One segment of the state vector and its buffers on the device.
struct Segment {
    range: std::ops::Range<usize>,
    x: wgpu::Buffer,
    grad: wgpu::Buffer,
    group: wgpu::BindGroup,
}

/// RMSprop with momentum whose state is on the device.
pub struct RmsPropOnGpu<'g> {
    gpu: &'g Gpu,
    precision: Precision,
    alpha: f64,
    momentum: f64,
    decay: f64,
    learning_rate: f64,
    constants: wgpu::Buffer,
    pipeline: wgpu::ComputePipeline,
    segments: Vec<Segment>,
}

/// A buffer the kernel reads and writes, which the CPU writes (and reads back).
fn buffer(gpu: &Gpu, label: &str, size: u64) -> wgpu::Buffer {
    gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

impl<'g> RmsPropOnGpu<'g> {
    /// A step over `len` variables (as `RmsProp::new`: the learning rate, α, the momentum and the
    /// learning rate's decay per step), the squares and momentum at zero.
    pub fn new(
        gpu: &'g Gpu,
        len: usize,
        hyper: (f64, f64, f64, f64),
        precision: Precision,
    ) -> Result<Self, GpuError> {
        Self::in_segments(gpu, len, hyper, precision, usize::MAX)
    }

    /// As [`Self::new`] in segments of at most `segment` variables (the tests split a small
    /// vector as the adapter's limits split a long video's).
    pub fn in_segments(
        gpu: &'g Gpu,
        len: usize,
        (learning_rate, alpha, momentum, decay): (f64, f64, f64, f64),
        precision: Precision,
        segment: usize,
    ) -> Result<Self, GpuError> {
        let scope = ErrorScope::push(gpu);
        let [pipeline]: [wgpu::ComputePipeline; 1] =
            pipelines(gpu, "rmsprop.wgsl", SHADER, precision, ["step"])?;
        let constants = buffer(gpu, "rmsprop constants", 3 * precision.bytes() as u64);
        let bytes = precision.bytes() as u64;
        let largest = gpu.limits.max_storage_buffer_binding_size.min(gpu.limits.max_buffer_size);
        let by_grid = gpu.limits.max_compute_workgroups_per_dimension as usize * WORKGROUP;
        let per_segment = ((largest / bytes) as usize).min(by_grid).min(segment).max(1);
        let segments = batches(len, per_segment)
            .map(|range| {
                let size = range.len() as u64 * bytes;
                let x = buffer(gpu, "state", size);
                let grad = buffer(gpu, "gradient", size);
                // wgpu zeroes new buffers: the squares and the momentum start at 0, as the CPU's.
                let square = buffer(gpu, "squares", size);
                let velocity = buffer(gpu, "momentum", size);
                let sizes = gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("sizes"),
                    contents: bytemuck::cast_slice(&[range.len() as u32, 0, 0, 0]),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                let group = bind(
                    gpu,
                    &pipeline,
                    &[(0, &sizes), (1, &constants), (2, &grad), (3, &x), (4, &square), (5, &velocity)],
                );
                Segment { range, x, grad, group }
            })
            .collect();
        scope.pop()?;
        Ok(Self { gpu, precision, alpha, momentum, decay, learning_rate, constants, pipeline, segments })
    }

    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// One step of `x` against `grad` (as `RmsProp::step`).
    pub fn step(&mut self, x: &mut [f64], grad: &[f64]) -> Result<(), GpuError> {
        assert_eq!(x.len(), grad.len(), "one gradient per variable");
        assert_eq!(x.len(), self.segments.last().map_or(0, |s| s.range.end), "the vector's length");
        let scope = ErrorScope::push(self.gpu);
        let queue = &self.gpu.queue;
        queue.write_buffer(
            &self.constants,
            0,
            &self.precision.encode([self.alpha, self.momentum, self.learning_rate]),
        );
        for segment in &self.segments {
            let range = segment.range.clone();
            queue.write_buffer(&segment.x, 0, &self.precision.encode(x[range.clone()].iter().copied()));
            queue.write_buffer(&segment.grad, 0, &self.precision.encode(grad[range.clone()].iter().copied()));
            let grid = (range.len().div_ceil(WORKGROUP) as u32, 1);
            let stepped = run(self.gpu, self.precision, &self.pipeline, &segment.group, grid, &segment.x)?;
            x[range].copy_from_slice(&stepped);
        }
        scope.pop()?;
        self.learning_rate *= self.decay;
        Ok(())
    }
}
