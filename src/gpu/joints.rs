//! The joints term on the GPU (`shaders/joints.wgsl`), the twin of
//! [`crate::fit::energy::joints::person_frame`]: every person-frame's COCO points from the posed
//! joints and the posed vertices the skinning left on the device ([`DevicePosed`]), projected
//! against the tracked keypoints, with the value and dE/d(joints), dE/d(support vertices) of
//! each body read back for the backward pass.

use glam::DVec3;

use super::compute::{ErrorScope, bind, output, pipelines, run, storage, uniform};
use super::device::Gpu;
use super::error::GpuError;
use super::precision::Precision;
use super::skinning::DevicePosed;
use crate::body::{JointSet, NUM_JOINTS, PointSource};
use crate::fit::energy::joints::Observed;

/// The WGSL source, in f32.
pub const SHADER: &str = include_str!("../../shaders/joints.wgsl");

const WORKGROUP: usize = 64;
/// The shader's flag of a row entry that reads a support vertex.
const VERTEX: u32 = 0x8000_0000;
/// Per-body constants before Γ (see the shader).
const CONSTANTS: usize = 9;

/// One person-frame as the kernel reads it: its posed joints (with Γ), its Γ, what it is compared
/// with, and the term's weight.
pub struct JointsFrame<'a> {
    pub joints: &'a [DVec3],
    pub transl: DVec3,
    pub observed: Observed<'a>,
    pub weight: f64,
}

/// One person-frame's value and gradient.
#[derive(Debug, Clone, PartialEq)]
pub struct JointsGradient {
    pub value: f64,
    /// dE/d(posed joints), 24.
    pub joints: Vec<DVec3>,
    /// dE/d(support vertices), in the set's support order.
    pub support: Vec<DVec3>,
}

/// The point set on the device and the kernel.
pub struct JointsTerm<'g> {
    gpu: &'g Gpu,
    precision: Precision,
    points: usize,
    support_len: usize,
    rows: wgpu::Buffer,
    row_weight: wgpu::Buffer,
    support: wgpu::Buffer,
    pipeline: wgpu::ComputePipeline,
}

impl<'g> JointsTerm<'g> {
    /// Uploads `set` and where each of its support vertices is among the posed vertices
    /// (`support_slots`), and compiles the kernel in `precision`.
    pub fn new(
        gpu: &'g Gpu,
        set: &JointSet,
        support_slots: &[usize],
        precision: Precision,
    ) -> Result<Self, GpuError> {
        assert_eq!(set.support.len(), support_slots.len(), "one slot per support vertex");
        let scope = ErrorScope::push(gpu);
        let mut offsets = vec![0u32];
        let mut sources = Vec::new();
        let mut weights = Vec::new();
        for row in set.rows() {
            for &(source, w) in row {
                sources.push(match source {
                    PointSource::Joint(j) => j as u32,
                    PointSource::Vertex(slot) => VERTEX | slot as u32,
                });
                weights.push(w);
            }
            offsets.push(sources.len() as u32);
        }
        offsets.extend(sources);
        // A binding cannot be empty: a set without vertices still has one (unread) slot.
        let slots: Vec<u32> = support_slots.iter().map(|&s| s as u32).chain([0]).collect();
        let [pipeline]: [wgpu::ComputePipeline; 1] =
            pipelines(gpu, "joints.wgsl", SHADER, precision, ["joints"])?;
        let out = Self {
            gpu,
            precision,
            points: set.len(),
            support_len: support_slots.len(),
            rows: storage(gpu, "point rows", bytemuck::cast_slice(&offsets), "the keypoints' rows")?,
            row_weight: storage(gpu, "point weights", &precision.encode(weights), "the keypoints' rows")?,
            support: storage(gpu, "support slots", bytemuck::cast_slice(&slots), "the keypoints' vertices")?,
            pipeline,
        };
        scope.pop()?;
        Ok(out)
    }

    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// Floats per body of the kernel's output.
    fn out_stride(&self) -> usize {
        1 + NUM_JOINTS * 3 + 3 * self.support_len
    }

    /// The term of every body of `posed` (`frames` in the same order).
    pub fn evaluate(
        &self,
        posed: &DevicePosed,
        frames: &[JointsFrame<'_>],
    ) -> Result<Vec<JointsGradient>, GpuError> {
        assert_eq!(posed.precision, self.precision, "the skinning's and the term's precision");
        let total: usize = posed.batches.iter().map(|(r, _)| r.len()).sum();
        assert_eq!(total, frames.len(), "one frame per posed body");
        let mut out = Vec::with_capacity(frames.len());
        for (bodies, buffer) in &posed.batches {
            let n = bodies.len();
            let scope = ErrorScope::push(self.gpu);
            let sizes = uniform(
                self.gpu,
                "sizes",
                &[posed.count as u32, n as u32, self.points as u32, self.support_len as u32],
            );
            let data = self.precision.encode(frames[bodies.clone()].iter().flat_map(|f| self.frame(f)));
            let frame = storage(self.gpu, "frames", &data, "the keypoints")?;
            let stride = self.out_stride();
            let result = output(
                self.gpu,
                "joints term",
                (n * stride * self.precision.bytes()) as u64,
                "the joints term",
            )?;
            let group = bind(
                self.gpu,
                &self.pipeline,
                &[
                    (0, &sizes),
                    (1, &self.rows),
                    (2, &self.row_weight),
                    (3, &self.support),
                    (4, buffer),
                    (5, &frame),
                    (6, &result),
                ],
            );
            let values = run(
                self.gpu,
                self.precision,
                &self.pipeline,
                &group,
                (n.div_ceil(WORKGROUP) as u32, 1),
                &result,
            )?;
            scope.pop()?;
            out.extend(values.chunks_exact(stride).map(|v| {
                let vec = |at: usize| DVec3::new(v[at], v[at + 1], v[at + 2]);
                JointsGradient {
                    value: v[0],
                    joints: (0..NUM_JOINTS).map(|j| vec(1 + 3 * j)).collect(),
                    support: (0..self.support_len).map(|s| vec(1 + 3 * NUM_JOINTS + 3 * s)).collect(),
                }
            }));
        }
        Ok(out)
    }

    /// One body's constants, Γ, joints and keypoints, in the shader's order.
    fn frame(&self, f: &JointsFrame<'_>) -> Vec<f64> {
        assert_eq!(f.joints.len(), NUM_JOINTS, "the 24 posed joints");
        assert_eq!(f.observed.keypoints.len(), self.points, "one keypoint per point");
        let o = &f.observed;
        let (w, h) = o.image_size;
        let sigma2 = o.sigma2().unwrap_or(-1.0);
        let mut data = Vec::with_capacity(CONSTANTS + 3 + 3 * NUM_JOINTS + 3 * self.points);
        data.extend([o.k.fx, o.k.fy, o.k.cx, o.k.cy, w, h, f64::from(o.min_confidence), sigma2, f.weight]);
        data.extend(f.transl.to_array());
        data.extend(f.joints.iter().flat_map(|j| j.to_array()));
        data.extend(o.keypoints.iter().flat_map(|kp| kp.map(f64::from)));
        data
    }
}
