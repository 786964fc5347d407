//! The bodies' lowest vertices along gravity on the GPU (`shaders/footing.wgsl`), the twin of
//! [`crate::fit::energy::contact::lowest`], on the posed vertices the skinning left on the device
//! ([`DevicePosed`]): the contact, floor and slip terms then read that one vertex of each body.

use glam::DVec3;

use super::compute::{ErrorScope, bind, dispatch, output, pipelines, read_bytes, storage, uniform};
use super::device::Gpu;
use super::error::GpuError;
use super::precision::Precision;
use super::skinning::DevicePosed;

/// The WGSL source, in f32.
pub const SHADER: &str = include_str!("../../shaders/footing.wgsl");

/// The kernel.
pub struct LowestVertex<'g> {
    gpu: &'g Gpu,
    precision: Precision,
    pipeline: wgpu::ComputePipeline,
}

impl<'g> LowestVertex<'g> {
    pub fn new(gpu: &'g Gpu, precision: Precision) -> Result<Self, GpuError> {
        let scope = ErrorScope::push(gpu);
        let [pipeline]: [wgpu::ComputePipeline; 1] =
            pipelines(gpu, "footing.wgsl", SHADER, precision, ["lowest"])?;
        scope.pop()?;
        Ok(Self { gpu, precision, pipeline })
    }

    /// The index, among the posed vertices, of each body's lowest along `gravity` (a unit vector
    /// pointing down); `transl`: each body's Γ, in `posed`'s order. `None` for a body without
    /// vertices.
    pub fn lowest(
        &self,
        posed: &DevicePosed,
        transl: &[DVec3],
        gravity: DVec3,
    ) -> Result<Vec<Option<usize>>, GpuError> {
        assert_eq!(posed.precision, self.precision, "the skinning's and the kernel's precision");
        let total: usize = posed.batches.iter().map(|(r, _)| r.len()).sum();
        assert_eq!(total, transl.len(), "one Γ per posed body");
        if posed.count == 0 {
            return Ok(vec![None; transl.len()]);
        }
        let mut out = Vec::with_capacity(transl.len());
        for (range, buffer) in &posed.batches {
            let n = range.len();
            let scope = ErrorScope::push(self.gpu);
            let sizes = uniform(self.gpu, "sizes", &[posed.count as u32, n as u32]);
            let data: Vec<f64> = gravity
                .to_array()
                .into_iter()
                .chain(transl[range.clone()].iter().flat_map(|t| t.to_array()))
                .collect();
            let placement =
                storage(self.gpu, "placement", &self.precision.encode(data), "the bodies' placement")?;
            let result = output(self.gpu, "lowest vertices", 4 * n as u64, "the lowest vertices")?;
            let group =
                bind(self.gpu, &self.pipeline, &[(0, &sizes), (1, buffer), (2, &placement), (3, &result)]);
            let encoder = dispatch(self.gpu, &[(&self.pipeline, &group, (n as u32, 1))]);
            let bytes = read_bytes(self.gpu, encoder, &result)?;
            scope.pop()?;
            out.extend(
                bytes.chunks_exact(4).map(|b| Some(u32::from_ne_bytes([b[0], b[1], b[2], b[3]]) as usize)),
            );
        }
        Ok(out)
    }
}
