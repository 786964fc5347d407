//! The temporal term on the GPU (`shaders/temporal.wgsl`), the twin of
//! [`crate::fit::energy::temporal::energy`] over each pair of consecutive frames: the bodies'
//! temporal vertices read from the posed vertices the skinning left on the device
//! ([`DevicePosed`]), each pair's value and each body's gradient read back for the pose-only
//! backward pass.

use glam::DVec3;

use super::compute::{ErrorScope, bind, dispatch, output, pipelines, read, storage, uniform};
use super::device::Gpu;
use super::error::GpuError;
use super::precision::Precision;
use super::skinning::DevicePosed;
use crate::fit::energy::temporal::REFERENCE_VERTICES;

/// The WGSL source, in f32.
pub const SHADER: &str = include_str!("../../shaders/temporal.wgsl");

const WORKGROUP: usize = 64;
/// Per-body values before the target (see the shader).
const HEAD: usize = 5;

/// One posed body as the term reads it: its Γ and, when it and the body before it (in the same
/// dispatch) are consecutive frames of a person, the pair's target motion Δ̄ (3 per temporal
/// vertex, as `energy`'s `target`).
pub struct TemporalBody<'a> {
    pub transl: DVec3,
    pub pair_target: Option<&'a [f32]>,
}

/// Each pair's value (by the body it ends at: 0 where none ends) and dE/d(temporal vertices) of
/// each body.
#[derive(Debug, Clone, PartialEq)]
pub struct TemporalGradients {
    pub values: Vec<f64>,
    pub bodies: Vec<Vec<DVec3>>,
}

/// The temporal subset's place among the posed vertices, and the kernels.
pub struct TemporalTerm<'g> {
    gpu: &'g Gpu,
    precision: Precision,
    temporal: usize,
    slots: wgpu::Buffer,
    values: wgpu::ComputePipeline,
    gradients: wgpu::ComputePipeline,
}

impl<'g> TemporalTerm<'g> {
    /// `slots`: where each vertex of the temporal subset is among the posed vertices.
    pub fn new(gpu: &'g Gpu, slots: &[usize], precision: Precision) -> Result<Self, GpuError> {
        let scope = ErrorScope::push(gpu);
        // A binding cannot be empty.
        let ids: Vec<u32> = slots.iter().map(|&s| s as u32).chain([0]).collect();
        let [values, gradients]: [wgpu::ComputePipeline; 2] =
            pipelines(gpu, "temporal.wgsl", SHADER, precision, ["values", "gradients"])?;
        let out = Self {
            gpu,
            precision,
            temporal: slots.len(),
            slots: storage(gpu, "temporal slots", bytemuck::cast_slice(&ids), "the temporal vertices")?,
            values,
            gradients,
        };
        scope.pop()?;
        Ok(out)
    }

    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// The term at `weight` over every pair of `posed` (`bodies` in the same order). A pair never
    /// spans two of the skinning's dispatches: the first body of each has no pair target.
    pub fn evaluate(
        &self,
        posed: &DevicePosed,
        bodies: &[TemporalBody<'_>],
        weight: f64,
    ) -> Result<TemporalGradients, GpuError> {
        assert_eq!(posed.precision, self.precision, "the skinning's and the term's precision");
        let total: usize = posed.batches.iter().map(|(r, _)| r.len()).sum();
        assert_eq!(total, bodies.len(), "one entry per posed body");
        // `energy`'s weight per vertex, computed as it computes it.
        let w = weight * REFERENCE_VERTICES / self.temporal.max(1) as f64;
        let mut out = TemporalGradients { values: Vec::new(), bodies: Vec::new() };
        if self.temporal == 0 {
            out.values = vec![0.0; bodies.len()];
            out.bodies = vec![Vec::new(); bodies.len()];
            return Ok(out);
        }
        for (range, buffer) in &posed.batches {
            let n = range.len();
            let mine = &bodies[range.clone()];
            assert!(mine[0].pair_target.is_none(), "a pair spans two of the skinning's dispatches");
            let scope = ErrorScope::push(self.gpu);
            let sizes = uniform(self.gpu, "sizes", &[posed.count as u32, n as u32, self.temporal as u32]);
            let mut data = Vec::with_capacity(n * (HEAD + 3 * self.temporal));
            for body in mine {
                let pair = body.pair_target.is_some();
                data.extend([f64::from(u8::from(pair)), w]);
                data.extend(body.transl.to_array());
                match body.pair_target {
                    Some(target) => {
                        assert_eq!(target.len(), 3 * self.temporal, "3 target values per temporal vertex");
                        data.extend(target.iter().map(|&t| f64::from(t)));
                    }
                    None => data.extend(std::iter::repeat_n(0.0, 3 * self.temporal)),
                }
            }
            let pairs = storage(self.gpu, "pairs", &self.precision.encode(data), "the temporal targets")?;
            let bytes = self.precision.bytes() as u64;
            let values = output(self.gpu, "pair values", n as u64 * bytes, "the temporal term")?;
            let gradient = output(
                self.gpu,
                "temporal gradient",
                (n * self.temporal * 3) as u64 * bytes,
                "the temporal term",
            )?;
            // Each entry point's layout holds the bindings it reads.
            let inputs = [(0, &sizes), (1, &self.slots), (2, buffer), (3, &pairs)];
            let value_group = bind(self.gpu, &self.values, &[&inputs[..], &[(4, &values)]].concat());
            let gradient_group = bind(self.gpu, &self.gradients, &[&inputs[..], &[(5, &gradient)]].concat());
            let encoder = dispatch(
                self.gpu,
                &[
                    (&self.values, &value_group, (n.div_ceil(WORKGROUP) as u32, 1)),
                    (&self.gradients, &gradient_group, (self.temporal.div_ceil(WORKGROUP) as u32, n as u32)),
                ],
            );
            let d = read(self.gpu, self.precision, encoder, &gradient)?;
            let encoder = self.gpu.device.create_command_encoder(&Default::default());
            out.values.extend(read(self.gpu, self.precision, encoder, &values)?);
            scope.pop()?;
            out.bodies.extend(
                d.chunks_exact(3 * self.temporal)
                    .map(|body| body.chunks_exact(3).map(|v| DVec3::new(v[0], v[1], v[2])).collect()),
            );
        }
        Ok(out)
    }
}
