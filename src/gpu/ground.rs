//! The floor and slip terms on the GPU (`shaders/ground.wgsl`), against the floor plane found
//! from the people's feet: the twin of [`crate::fit::energy::floor`] (`in_contact`, `energy`) and
//! [`crate::fit::energy::slip::energy`], on the posed vertices the skinning left on the device
//! ([`DevicePosed`]) and each body's lowest vertex ([`super::LowestVertex`]).

use glam::DVec3;

use super::compute::{ErrorScope, bind, output, pipelines, run, storage, uniform};
use super::device::Gpu;
use super::error::GpuError;
use super::precision::Precision;
use super::skinning::DevicePosed;
use crate::fit::energy::contact::EPSILON_M;
use crate::fit::energy::floor::PENETRATION_FACTOR;
use crate::fit::scene::Plane;

/// The WGSL source, in f32.
pub const SHADER: &str = include_str!("../../shaders/ground.wgsl");

const WORKGROUP: usize = 64;
/// Floats per body out (see the shader).
const OUT: usize = 9;

/// One posed body as the terms read it: its Γ, its lowest vertex, whether its foot is planted and
/// whether it and the body before it (in the same dispatch) are consecutive frames of a person.
#[derive(Debug, Clone, Copy)]
pub struct GroundBody {
    pub transl: DVec3,
    pub lowest: usize,
    pub planted: bool,
    pub pair: bool,
}

/// What the floor and the slip terms give one body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundGradient {
    /// The vertex both terms hold (the body's lowest).
    pub vertex: usize,
    pub floor_value: f64,
    /// dE_floor/dv*.
    pub floor: DVec3,
    /// E_slip of the pair ending at this body, and its g: dE/dV_t[i*] = g, dE/dV_{t−1}[i*] = −g.
    pub slip_value: f64,
    pub slip: DVec3,
}

/// The terms' constants, as the fit has them.
#[derive(Debug, Clone, Copy)]
pub struct Ground {
    pub floor: Plane,
    /// How near the floor a planted foot stands on it (`floor_zeta_m`).
    pub zeta_m: f64,
    pub floor_weight: f64,
    pub slip_weight: f64,
}

/// The kernel.
pub struct GroundTerms<'g> {
    gpu: &'g Gpu,
    precision: Precision,
    pipeline: wgpu::ComputePipeline,
}

impl<'g> GroundTerms<'g> {
    pub fn new(gpu: &'g Gpu, precision: Precision) -> Result<Self, GpuError> {
        let scope = ErrorScope::push(gpu);
        let [pipeline]: [wgpu::ComputePipeline; 1] =
            pipelines(gpu, "ground.wgsl", SHADER, precision, ["ground"])?;
        scope.pop()?;
        Ok(Self { gpu, precision, pipeline })
    }

    /// Both terms for every body of `posed` (`bodies` in the same order). A pair never spans two
    /// of the skinning's dispatches: the first body of each is not the end of a pair.
    pub fn evaluate(
        &self,
        posed: &DevicePosed,
        bodies: &[GroundBody],
        ground: &Ground,
    ) -> Result<Vec<GroundGradient>, GpuError> {
        assert_eq!(posed.precision, self.precision, "the skinning's and the kernel's precision");
        let total: usize = posed.batches.iter().map(|(r, _)| r.len()).sum();
        assert_eq!(total, bodies.len(), "one entry per posed body");
        let mut out = Vec::with_capacity(bodies.len());
        if posed.count == 0 {
            return Ok(out);
        }
        let Plane { normal, offset } = ground.floor;
        let constants = self.precision.encode([
            normal.x,
            normal.y,
            normal.z,
            offset,
            ground.zeta_m,
            EPSILON_M,
            PENETRATION_FACTOR,
            ground.floor_weight,
            ground.slip_weight,
        ]);
        for (range, buffer) in &posed.batches {
            let n = range.len();
            let mine = &bodies[range.clone()];
            assert!(!mine[0].pair, "a pair spans two of the skinning's dispatches");
            let scope = ErrorScope::push(self.gpu);
            let sizes = uniform(self.gpu, "sizes", &[posed.count as u32, n as u32]);
            let lowest: Vec<u32> = mine
                .iter()
                .map(|b| {
                    assert!(b.lowest < posed.count, "the lowest vertex is a posed one");
                    b.lowest as u32
                })
                .collect();
            let lowest =
                storage(self.gpu, "lowest vertices", bytemuck::cast_slice(&lowest), "the lowest vertices")?;
            let data: Vec<f64> = mine
                .iter()
                .flat_map(|b| {
                    let [x, y, z] = b.transl.to_array();
                    [x, y, z, f64::from(u8::from(b.planted)), f64::from(u8::from(b.pair))]
                })
                .collect();
            let body = storage(self.gpu, "ground bodies", &self.precision.encode(data), "the feet")?;
            let constant = storage(self.gpu, "ground constants", &constants, "the floor")?;
            let result = output(
                self.gpu,
                "ground terms",
                (n * OUT * self.precision.bytes()) as u64,
                "the floor terms",
            )?;
            let group = bind(
                self.gpu,
                &self.pipeline,
                &[(0, &sizes), (1, buffer), (2, &lowest), (3, &constant), (4, &body), (5, &result)],
            );
            let grid = (n.div_ceil(WORKGROUP) as u32, 1);
            let values = run(self.gpu, self.precision, &self.pipeline, &group, grid, &result)?;
            scope.pop()?;
            out.extend(values.chunks_exact(OUT).map(|v| GroundGradient {
                vertex: v[0] as usize,
                floor_value: v[1],
                floor: DVec3::new(v[2], v[3], v[4]),
                slip_value: v[5],
                slip: DVec3::new(v[6], v[7], v[8]),
            }));
        }
        Ok(out)
    }
}
