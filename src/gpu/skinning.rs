//! Linear blend skinning on the GPU (`shaders/skinning.wgsl`), the twin of
//! [`BodyModel::forward_together`] and [`BodyModel::backward_together`].
//!
//! The split: the per-body kinematic chain (24 joints, cheap) runs on the CPU exactly as in
//! `body::lbs`; the per-vertex work (shape blend, correctives, skinning, and the vertex sums of
//! the backward pass), which is nearly all of the time, runs on the GPU for every body at once.
//! The model's arrays are uploaded once, when the skinning is made.
//!
//! Precision: f64 where the adapter has it (`SHADER_F64`: NVIDIA's and AMD's GPUs, lavapipe),
//! else f32. It matters more than it seems: the silhouette's rim is a discrete choice of edges,
//! so positions a fraction of a micrometre off (f32 at a body's size) flip an edge-on face now
//! and then and move that person-frame by millimetres after a few iterations; in f64 the GPU's
//! fit stays within float summation order of the CPU's.
//!
//! Bodies are sent in batches that fit the adapter's largest binding, so a whole video's
//! person-frames need no more device memory than one batch.

use std::ops::Range;

use glam::{DMat3, DVec3};

use super::compute::{ErrorScope, batches, bind, dispatch, output, pipelines, read, run, storage, uniform};
use super::device::Gpu;
use super::error::GpuError;
use super::precision::Precision;
use crate::body::{
    Accumulators, BodyGradient, BodyModel, BodyParams, Kinematics, NUM_JOINTS, NUM_POSE_FEATURES, PosedBody,
    Vertices,
};

/// The WGSL source (validated by naga in the tests, compiled by the driver at start-up), in f32.
pub const SHADER: &str = include_str!("../../shaders/skinning.wgsl");

/// Floats per (body, vertex) record of the backward pass (see the shader).
const RECORD: usize = 13;
/// The first sums of a body (s, Γ, A's rotations and translations), before its β.
const SUMS_BEFORE_BETAS: usize = 4 + NUM_JOINTS * 9 + NUM_JOINTS * 3;
const WORKGROUP: u32 = 64;
/// Vertices per block of the backward sums (the shader's `BLOCK`).
const BLOCK: usize = 64;

/// The model on the device and the three kernels.
pub struct Skinning<'g> {
    gpu: &'g Gpu,
    model: &'g BodyModel,
    precision: Precision,
    shape: wgpu::Buffer,
    posedirs: wgpu::Buffer,
    skin_rows: wgpu::Buffer,
    skin_weight: wgpu::Buffer,
    pose: wgpu::ComputePipeline,
    records: wgpu::ComputePipeline,
    partials: wgpu::ComputePipeline,
    reduce: wgpu::ComputePipeline,
}

/// The posed vertices of a forward pass, left on the device for the kernels that read them: one
/// buffer per dispatch, [body][vertex][x, y, z], each body's less its Γ (as the `pose` kernel
/// writes them).
pub struct DevicePosed {
    /// Vertices per body.
    pub(super) count: usize,
    pub(super) precision: Precision,
    /// The bodies of each dispatch and their buffer.
    pub(super) batches: Vec<(Range<usize>, wgpu::Buffer)>,
}

impl<'g> Skinning<'g> {
    /// Uploads `model` and compiles the kernels, in f64 where the device has it.
    pub fn new(gpu: &'g Gpu, model: &'g BodyModel) -> Result<Self, GpuError> {
        Self::with_precision(gpu, model, Precision::best(gpu))
    }

    /// As [`Self::new`] in the precision asked for (the tests check both).
    pub fn with_precision(
        gpu: &'g Gpu,
        model: &'g BodyModel,
        precision: Precision,
    ) -> Result<Self, GpuError> {
        let scope = ErrorScope::push(gpu);
        let b = model.num_betas;
        let shape = precision.encode(model.v_template.iter().enumerate().flat_map(|(v, t)| {
            t.to_array().into_iter().chain(model.shapedirs[v * 3 * b..(v + 1) * 3 * b].iter().copied())
        }));
        // A binding cannot be empty: without correctives the shader never reads this one value.
        let posedirs = match &model.posedirs {
            Some(p) => precision.encode(p.iter().copied()),
            None => precision.encode([0.0]),
        };
        let mut rows = model.skinning.offsets.clone();
        rows.extend(&model.skinning.index);
        let weights = precision.encode(model.skinning.weight.iter().copied());
        let [pose, records, partials, reduce]: [wgpu::ComputePipeline; 4] =
            pipelines(gpu, "skinning.wgsl", SHADER, precision, ["pose", "records", "partials", "reduce"])?;
        let out = Self {
            gpu,
            model,
            precision,
            shape: storage(gpu, "shape", &shape, "the body model's shape blend")?,
            posedirs: storage(gpu, "posedirs", &posedirs, "the body model's correctives")?,
            skin_rows: storage(gpu, "skin rows", bytemuck::cast_slice(&rows), "the skinning weights")?,
            skin_weight: storage(gpu, "skin weights", &weights, "the skinning weights")?,
            pose,
            records,
            partials,
            reduce,
        };
        scope.pop()?;
        Ok(out)
    }

    /// The device these kernels run on.
    pub fn gpu(&self) -> &'g Gpu {
        self.gpu
    }

    /// The adapter these kernels run on.
    pub fn adapter(&self) -> &str {
        &self.gpu.adapter
    }

    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// Floats of one body's parameters on the device (see the shader's `body_stride`).
    fn body_stride(&self) -> usize {
        self.model.num_betas + NUM_POSE_FEATURES + NUM_JOINTS * 12 + 4
    }

    fn sums_per_body(&self) -> usize {
        SUMS_BEFORE_BETAS
            + self.model.num_betas
            + if self.model.posedirs.is_some() { NUM_POSE_FEATURES } else { 0 }
    }

    /// How many bodies posed at `vertices` one dispatch takes: a pass of the fit that fits in
    /// one keeps each pair of consecutive frames in one posed buffer for the temporal term.
    pub fn bodies_per_dispatch(&self, vertices: Vertices<'_>) -> usize {
        self.batch(vertices.count(self.model))
    }

    /// Bodies per dispatch: as many as the largest per-body buffer lets one binding hold.
    fn batch(&self, count: usize) -> usize {
        let partials = count.div_ceil(BLOCK) * self.sums_per_body();
        let largest = (count * RECORD).max(self.body_stride()).max(partials) * self.precision.bytes();
        let by_memory = (self.gpu.limits.max_storage_buffer_binding_size / largest.max(1) as u64) as usize;
        let by_grid = self.gpu.limits.max_compute_workgroups_per_dimension as usize;
        by_memory.min(by_grid).clamp(1, 4096)
    }

    /// Poses every body (as [`BodyModel::forward_together`]).
    pub fn forward(
        &self,
        params: &[BodyParams<'_>],
        vertices: Vertices<'_>,
    ) -> Result<Vec<PosedBody>, GpuError> {
        Ok(self.forward_kept(params, vertices)?.0)
    }

    /// As [`Self::forward`], and the posed vertices kept on the device for the kernels that read
    /// them next (the joints term's).
    pub fn forward_kept(
        &self,
        params: &[BodyParams<'_>],
        vertices: Vertices<'_>,
    ) -> Result<(Vec<PosedBody>, DevicePosed), GpuError> {
        let kins = self.kinematics(params);
        let count = vertices.count(self.model);
        let mut out: Vec<PosedBody> = params
            .iter()
            .zip(&kins)
            .map(|(p, kin)| PosedBody {
                vertices: Vec::with_capacity(count),
                joints: kin.global_t.iter().map(|&t| t * p.scale + p.transl).collect(),
            })
            .collect();
        let mut kept = DevicePosed { count, precision: self.precision, batches: Vec::new() };
        if count == 0 || params.is_empty() {
            return Ok((out, kept));
        }
        let subset = self.subset(vertices, count)?;
        let batch = self.batch(count);
        for bodies in batches(params.len(), batch) {
            let (start, n) = (bodies.start, bodies.len());
            let scope = ErrorScope::push(self.gpu);
            let body = self.bodies(&params[bodies.clone()], &kins[bodies.clone()])?;
            let sizes = self.sizes(count, n);
            let posed = self.output("posed", n * count * 3, "the posed vertices")?;
            let group = self.bind(
                &self.pose,
                &[(0, &sizes), (1, &subset), (2, &self.shape), (3, &self.posedirs), (4, &self.skin_rows)],
                &[(5, &self.skin_weight), (6, &body), (7, &posed)],
            );
            let grid = (count.div_ceil(WORKGROUP as usize) as u32, n as u32);
            let values = run(self.gpu, self.precision, &self.pose, &group, grid, &posed)?;
            scope.pop()?;
            for (k, (o, p)) in out[start..start + n].iter_mut().zip(&params[start..start + n]).enumerate() {
                let at = k * count * 3;
                o.vertices.extend(
                    values[at..at + count * 3]
                        .chunks_exact(3)
                        .map(|v| DVec3::new(v[0], v[1], v[2]) + p.transl),
                );
            }
            kept.batches.push((bodies, posed));
        }
        Ok((out, kept))
    }

    /// dL/d(parameters) of every body from dL/dṼ and dL/d(posed joints) (as
    /// [`BodyModel::backward_together`]; the vertex sums on the device).
    pub fn backward(
        &self,
        params: &[BodyParams<'_>],
        vertices: Vertices<'_>,
        d_vertices: &[&[DVec3]],
        d_joints: &[&[DVec3]],
    ) -> Result<Vec<BodyGradient>, GpuError> {
        assert_eq!(params.len(), d_vertices.len());
        assert_eq!(params.len(), d_joints.len());
        let kins = self.kinematics(params);
        let count = vertices.count(self.model);
        for (dv, dj) in d_vertices.iter().zip(d_joints) {
            assert_eq!(dv.len(), count, "one gradient per produced vertex");
            assert!(dj.is_empty() || dj.len() == NUM_JOINTS, "joint gradients: none or 24");
        }
        let correctives = self.model.posedirs.is_some();
        let mut sums: Vec<Accumulators> =
            params.iter().map(|_| Accumulators::new(self.model.num_betas, correctives)).collect();
        if count > 0 && !params.is_empty() {
            let subset = self.subset(vertices, count)?;
            let batch = self.batch(count);
            for bodies in batches(params.len(), batch) {
                let n = bodies.len();
                let scope = ErrorScope::push(self.gpu);
                let body = self.bodies(&params[bodies.clone()], &kins[bodies.clone()])?;
                let sizes = self.sizes(count, n);
                let gradient = self.precision.encode(
                    d_vertices[bodies.clone()].iter().flat_map(|dv| dv.iter().flat_map(|d| d.to_array())),
                );
                let gradient = storage(self.gpu, "dL/dV", &gradient, "the vertex gradients")?;
                let records = self.output("records", n * count * RECORD, "the backward records")?;
                let per_body = self.sums_per_body();
                let totals = self.output("sums", n * per_body, "the backward sums")?;
                let blocks = count.div_ceil(BLOCK);
                let partial_sums = self.output("partial sums", n * blocks * per_body, "the backward sums")?;
                let record_group = self.bind(
                    &self.records,
                    &[(0, &sizes), (1, &subset), (2, &self.shape), (3, &self.posedirs), (4, &self.skin_rows)],
                    &[(5, &self.skin_weight), (6, &body), (8, &gradient), (9, &records)],
                );
                let partial_group = self.bind(
                    &self.partials,
                    &[(0, &sizes), (1, &subset), (2, &self.shape), (3, &self.posedirs), (4, &self.skin_rows)],
                    &[(5, &self.skin_weight), (10, &records), (12, &partial_sums)],
                );
                let reduce_group =
                    self.bind(&self.reduce, &[(0, &sizes)], &[(11, &totals), (12, &partial_sums)]);
                let encoder = dispatch(
                    self.gpu,
                    &[
                        (&self.records, &record_group, (count.div_ceil(WORKGROUP as usize) as u32, n as u32)),
                        (&self.partials, &partial_group, (blocks as u32, n as u32)),
                        (
                            &self.reduce,
                            &reduce_group,
                            (per_body.div_ceil(WORKGROUP as usize) as u32, n as u32),
                        ),
                    ],
                );
                let values = read(self.gpu, self.precision, encoder, &totals)?;
                scope.pop()?;
                for (k, acc) in sums[bodies].iter_mut().enumerate() {
                    unpack_sums(&values[k * per_body..(k + 1) * per_body], acc);
                }
            }
        }
        Ok(params
            .iter()
            .zip(kins)
            .zip(sums)
            .zip(d_joints)
            .map(|(((p, kin), acc), dj)| self.model.backward_kinematics(p, &kin, acc, dj))
            .collect())
    }

    fn kinematics(&self, params: &[BodyParams<'_>]) -> Vec<Kinematics> {
        params
            .iter()
            .map(|p| {
                self.model.check(p);
                self.model.kinematics(p)
            })
            .collect()
    }

    fn subset(&self, vertices: Vertices<'_>, count: usize) -> Result<wgpu::Buffer, GpuError> {
        let ids: Vec<u32> = (0..count).map(|i| vertices.id(i) as u32).collect();
        storage(self.gpu, "subset", bytemuck::cast_slice(&ids), "the posed vertex ids")
    }

    fn sizes(&self, count: usize, bodies: usize) -> wgpu::Buffer {
        let sizes = [
            count as u32,
            bodies as u32,
            self.model.num_betas as u32,
            u32::from(self.model.posedirs.is_some()),
            self.model.num_vertices() as u32,
        ];
        uniform(self.gpu, "sizes", &sizes)
    }

    /// Each body's β (padded with zeros), pose features, joint transforms A_k and placement.
    fn bodies(&self, params: &[BodyParams<'_>], kins: &[Kinematics]) -> Result<wgpu::Buffer, GpuError> {
        let b = self.model.num_betas;
        let mut data = Vec::with_capacity(params.len() * self.body_stride());
        for (p, kin) in params.iter().zip(kins) {
            data.extend((0..b).map(|k| p.betas.get(k).copied().unwrap_or(0.0)));
            match &kin.pose_feature {
                Some(f) => data.extend(f),
                None => data.extend([0.0; NUM_POSE_FEATURES]),
            }
            for (r, t) in kin.global_r.iter().zip(&kin.skin_t) {
                data.extend(r.to_cols_array());
                data.extend(t.to_array());
            }
            data.extend([p.scale, p.transl.x, p.transl.y, p.transl.z]);
        }
        storage(self.gpu, "bodies", &self.precision.encode(data), "the bodies' parameters")
    }

    /// A buffer of `values` floats that the kernels write and the CPU reads back.
    fn output(&self, label: &str, values: usize, what: &'static str) -> Result<wgpu::Buffer, GpuError> {
        output(self.gpu, label, (values * self.precision.bytes()) as u64, what)
    }

    fn bind(
        &self,
        pipeline: &wgpu::ComputePipeline,
        first: &[(u32, &wgpu::Buffer)],
        rest: &[(u32, &wgpu::Buffer)],
    ) -> wgpu::BindGroup {
        let entries: Vec<(u32, &wgpu::Buffer)> = first.iter().chain(rest).copied().collect();
        bind(self.gpu, pipeline, &entries)
    }
}

/// One body's sums read back, in the shader's order, into the CPU's accumulators.
fn unpack_sums(values: &[f64], acc: &mut Accumulators) {
    let at = |i: usize| values[i];
    acc.scale = at(0);
    acc.transl = DVec3::new(at(1), at(2), at(3));
    for k in 0..NUM_JOINTS {
        // Stored [row][column]; glam's matrices are built from columns.
        let m = |row: usize, column: usize| at(4 + 9 * k + 3 * row + column);
        acc.skin_r[k] = DMat3::from_cols(
            DVec3::new(m(0, 0), m(1, 0), m(2, 0)),
            DVec3::new(m(0, 1), m(1, 1), m(2, 1)),
            DVec3::new(m(0, 2), m(1, 2), m(2, 2)),
        );
        let t = 4 + 9 * NUM_JOINTS + 3 * k;
        acc.skin_t[k] = DVec3::new(at(t), at(t + 1), at(t + 2));
    }
    let b = acc.betas.len();
    for (k, d) in acc.betas.iter_mut().enumerate() {
        *d = at(SUMS_BEFORE_BETAS + k);
    }
    if let Some(feature) = acc.feature.as_mut() {
        for (m, d) in feature.iter_mut().enumerate() {
            *d = at(SUMS_BEFORE_BETAS + b + m);
        }
    }
}
