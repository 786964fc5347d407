//! Linear blend skinning, forward and backward (vector-Jacobian product), written from the
//! published SMPL math:
//!
//! 1. shape blend      v_s = T + S·β                                   [V, 3]
//! 2. rest joints      J = 𝒥·v_s = 𝒥·T + (𝒥·S)·β                      [24, 3] (folded at load time)
//! 3. pose blend       v_p = v_s + P·f(θ), f = (R_j − I) for j ≥ 1      (only with correctives)
//! 4. kinematic chain  G_j = G_parent · [R_j | J_j − J_parent],  A_j = G_j − [0 | G_j·J_j]
//! 5. skinning         v = Σ_k w_k · A_k · [v_p; 1]
//!
//! and then Ṽ = s·v + Γ, posed joints s·t(G_j) + Γ (the paper's per-person scale and translation).
//!
//! The backward pass recomputes the cheap per-body quantities (rotations, the chain, v_p) instead
//! of keeping them from the forward pass: a video's worth of cached v_p would be gigabytes, and
//! recomputing costs about one forward.

use std::borrow::Cow;

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use super::model::{BodyModel, NUM_JOINTS, NUM_POSE_FEATURES, NUM_POSE_PARAMS};
use super::rotation::{frobenius, outer, rodrigues, rodrigues_with_jacobian};

/// One body's parameters.
#[derive(Debug, Clone, Copy)]
pub struct BodyParams<'a> {
    /// Shape coefficients (at most the model's `num_betas`; missing ones are 0).
    pub betas: &'a [f64],
    /// 72 axis-angle values, global orientation first.
    pub pose: &'a [f64],
    /// The person's size relative to the model (1 = as the shape says).
    pub scale: f64,
    /// Camera-frame translation, metres.
    pub transl: DVec3,
}

/// Which vertices to produce.
#[derive(Debug, Clone, Copy)]
pub enum Vertices<'a> {
    All,
    /// Only these, in this order (e.g. the support of a keypoint regressor, or feet).
    Subset(&'a [u32]),
    /// Joints only.
    None,
}

impl Vertices<'_> {
    pub(crate) fn count(&self, model: &BodyModel) -> usize {
        match self {
            Self::All => model.num_vertices(),
            Self::Subset(ids) => ids.len(),
            Self::None => 0,
        }
    }

    pub(crate) fn id(&self, i: usize) -> usize {
        match self {
            Self::Subset(ids) => ids[i] as usize,
            _ => i,
        }
    }
}

/// A posed body: Ṽ = s·LBS(θ, β) + Γ and the posed SMPL-24 joints, in the same frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PosedBody {
    pub vertices: Vec<DVec3>,
    pub joints: Vec<DVec3>,
}

/// dL/d(parameters) of one body.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyGradient {
    pub betas: Vec<f64>,
    pub pose: Vec<f64>,
    pub scale: f64,
    pub transl: DVec3,
}

/// The per-body quantities of steps 2 and 4 (cheap: 24 joints), shared with the GPU skinning,
/// which runs only the per-vertex steps.
pub(crate) struct Kinematics {
    rest_joints: Vec<DVec3>,
    local: Vec<DMat3>,
    pub(crate) global_r: Vec<DMat3>,
    pub(crate) global_t: Vec<DVec3>,
    /// Translation of A_j: t(G_j) − R(G_j)·J_j.
    pub(crate) skin_t: Vec<DVec3>,
    /// A_j as twelve numbers, R(G_j) column by column and then its translation: the layout the
    /// per-vertex blend reads (see [`BodyModel::skin_transform`]).
    affine: Vec<[f64; 12]>,
    /// f(θ) when the model has pose correctives.
    pub(crate) pose_feature: Option<Vec<f64>>,
}

impl BodyModel {
    pub(crate) fn check(&self, params: &BodyParams<'_>) {
        assert_eq!(params.pose.len(), NUM_POSE_PARAMS, "a pose has 72 axis-angle values");
        assert!(params.betas.len() <= self.num_betas, "more betas than the model has");
    }

    pub(crate) fn kinematics(&self, params: &BodyParams<'_>) -> Kinematics {
        let rest_joints = self.rest_joints(params.betas);
        let local: Vec<DMat3> =
            (0..NUM_JOINTS).map(|j| rodrigues(DVec3::from_slice(&params.pose[3 * j..3 * j + 3]))).collect();
        let mut global_r = vec![DMat3::IDENTITY; NUM_JOINTS];
        let mut global_t = vec![DVec3::ZERO; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            match self.parents[j] {
                usize::MAX => {
                    global_r[j] = local[j];
                    global_t[j] = rest_joints[j];
                }
                p => {
                    global_r[j] = global_r[p] * local[j];
                    global_t[j] = global_r[p] * (rest_joints[j] - rest_joints[p]) + global_t[p];
                }
            }
        }
        let skin_t: Vec<DVec3> =
            (0..NUM_JOINTS).map(|j| global_t[j] - global_r[j] * rest_joints[j]).collect();
        let affine = global_r
            .iter()
            .zip(&skin_t)
            .map(|(r, t)| {
                let mut a = [0.0; 12];
                a[..9].copy_from_slice(&r.to_cols_array());
                a[9..].copy_from_slice(&t.to_array());
                a
            })
            .collect();
        let pose_feature = self.posedirs.as_ref().map(|_| {
            let mut f = vec![0.0; NUM_POSE_FEATURES];
            for (j, r) in local.iter().enumerate().skip(1) {
                for a in 0..3 {
                    for b in 0..3 {
                        f[(j - 1) * 9 + 3 * a + b] = r.col(b)[a] - if a == b { 1.0 } else { 0.0 };
                    }
                }
            }
            f
        });
        Kinematics { rest_joints, local, global_r, global_t, skin_t, affine, pose_feature }
    }

    /// Step 3 for vertex v of shaped rest position `shaped` (step 1): the posed-rest position v_p.
    #[inline]
    fn corrected_vertex(&self, v: usize, shaped: DVec3, pose_feature: Option<&[f64]>) -> DVec3 {
        let mut p = shaped;
        if let (Some(posedirs), Some(f)) = (&self.posedirs, pose_feature) {
            let row = &posedirs[v * 3 * NUM_POSE_FEATURES..(v + 1) * 3 * NUM_POSE_FEATURES];
            let (x, rest) = row.split_at(NUM_POSE_FEATURES);
            let (y, z) = rest.split_at(NUM_POSE_FEATURES);
            p += DVec3::new(dot(x, f), dot(y, f), dot(z, f));
        }
        p
    }

    /// The blended transform Σ_k w_k A_k of vertex v: (R, t) as twelve numbers in the layout
    /// of `Kinematics::affine`. Each number is summed as `DMat3`'s and `DVec3`'s own operators
    /// would (from 0, weight by weight), bit for bit; twelve in a row are what the compiler
    /// turns into paired (SIMD) multiplies and adds.
    #[inline]
    fn skin_transform(&self, v: usize, kin: &Kinematics) -> [f64; 12] {
        let mut m = [0.0; 12];
        for (k, w) in self.skinning.row(v) {
            for (m, a) in m.iter_mut().zip(&kin.affine[k]) {
                *m += a * w;
            }
        }
        m
    }

    /// Poses one body.
    pub fn forward(&self, params: &BodyParams<'_>, vertices: Vertices<'_>) -> PosedBody {
        let mut out = [PosedBody::default()];
        self.forward_chunk(std::slice::from_ref(params), vertices, &mut out);
        let [out] = out;
        out
    }

    /// Poses a few bodies in one pass on this thread, e.g. one person's consecutive frames: the
    /// shape blend is done once per distinct β ([`ChunkShapes`]). Each body comes out exactly as
    /// [`Self::forward`] poses it alone.
    pub fn forward_together(&self, params: &[BodyParams<'_>], vertices: Vertices<'_>) -> Vec<PosedBody> {
        let mut out = vec![PosedBody::default(); params.len()];
        self.forward_chunk(params, vertices, &mut out);
        out
    }

    /// β's shaped rest vertices at `vertices`, for [`Self::forward_shaped`] and
    /// [`Self::backward_shaped`].
    pub fn shaped_rest(&self, betas: &[f64], vertices: Vertices<'_>) -> ShapedRest {
        ShapedRest { betas: betas.to_vec(), vertices: blend(self, betas, vertices) }
    }

    /// [`Self::forward_together`] for bodies of the one β `rest` was blended from, at the same
    /// `vertices`: the same bodies, bit for bit, without blending the shape again.
    ///
    /// # Panics
    /// If a body's β or the vertices are not `rest`'s.
    pub fn forward_shaped(
        &self,
        params: &[BodyParams<'_>],
        vertices: Vertices<'_>,
        rest: &ShapedRest,
    ) -> Vec<PosedBody> {
        let mut out = vec![PosedBody::default(); params.len()];
        let shapes = ChunkShapes::given(rest, params, vertices, self);
        self.forward_chunk_shaped(params, vertices, &shapes, &mut out);
        out
    }

    /// [`Self::backward_together`] for bodies of the one β `rest` was blended from (see
    /// [`Self::forward_shaped`]).
    ///
    /// # Panics
    /// As [`Self::forward_shaped`], and as [`Self::backward_together`].
    pub fn backward_shaped(
        &self,
        params: &[BodyParams<'_>],
        vertices: Vertices<'_>,
        rest: &ShapedRest,
        d_vertices: &[&[DVec3]],
        d_joints: &[&[DVec3]],
    ) -> Vec<BodyGradient> {
        assert_eq!(params.len(), d_vertices.len());
        assert_eq!(params.len(), d_joints.len());
        let shapes = ChunkShapes::given(rest, params, vertices, self);
        self.backward_chunk_shaped(params, vertices, &shapes, d_vertices, d_joints)
    }

    /// Poses many bodies in parallel (chunks of bodies per thread, see [`CHUNK`]).
    pub fn forward_batch(&self, params: &[BodyParams<'_>], vertices: Vertices<'_>) -> Vec<PosedBody> {
        let mut out = vec![PosedBody::default(); params.len()];
        params
            .par_chunks(CHUNK)
            .zip(out.par_chunks_mut(CHUNK))
            .for_each(|(p, o)| self.forward_chunk(p, vertices, o));
        out
    }

    /// Forward for a few bodies at once: each vertex's shape and corrective rows are read once
    /// for all of them, which matters because those rows (SMPL's posedirs are 34 MB) do not stay
    /// in cache from one body to the next.
    fn forward_chunk(&self, params: &[BodyParams<'_>], vertices: Vertices<'_>, out: &mut [PosedBody]) {
        let shapes = ChunkShapes::new(self, params, vertices);
        self.forward_chunk_shaped(params, vertices, &shapes, out);
    }

    fn forward_chunk_shaped(
        &self,
        params: &[BodyParams<'_>],
        vertices: Vertices<'_>,
        shapes: &ChunkShapes<'_>,
        out: &mut [PosedBody],
    ) {
        let kins: Vec<Kinematics> = params
            .iter()
            .map(|p| {
                self.check(p);
                self.kinematics(p)
            })
            .collect();
        let count = vertices.count(self);
        for ((p, kin), o) in params.iter().zip(&kins).zip(out.iter_mut()) {
            o.joints.clear();
            o.joints.extend(kin.global_t.iter().map(|&t| t * p.scale + p.transl));
            o.vertices.clear();
            o.vertices.reserve(count);
        }
        for block in vertex_blocks(count) {
            for (n, ((p, kin), o)) in params.iter().zip(&kins).zip(out.iter_mut()).enumerate() {
                let rest = &shapes.rest_of(n)[block.clone()];
                let feature = kin.pose_feature.as_deref();
                o.vertices.extend(block.clone().zip(rest).map(|(i, &shaped)| {
                    let v = vertices.id(i);
                    let x = self.corrected_vertex(v, shaped, feature);
                    skinned(&self.skin_transform(v, kin), x) * p.scale + p.transl
                }));
            }
        }
    }

    /// The vector-Jacobian product: given dL/dṼ (for the same `vertices` as the forward pass) and
    /// dL/d(posed joints) (empty for none), returns dL/dβ, dL/dθ, dL/ds and dL/dΓ.
    pub fn backward(
        &self,
        params: &BodyParams<'_>,
        vertices: Vertices<'_>,
        d_vertices: &[DVec3],
        d_joints: &[DVec3],
    ) -> BodyGradient {
        let mut grads =
            self.backward_chunk(std::slice::from_ref(params), vertices, &[d_vertices], &[d_joints]);
        grads.pop().expect("one body in, one gradient out")
    }

    /// Backward for a few bodies in one pass on this thread (the twin of
    /// [`Self::forward_together`]); `d_vertices[n]` and `d_joints[n]` belong to body n, and each
    /// gradient is exactly what [`Self::backward`] gives for that body alone.
    pub fn backward_together(
        &self,
        params: &[BodyParams<'_>],
        vertices: Vertices<'_>,
        d_vertices: &[&[DVec3]],
        d_joints: &[&[DVec3]],
    ) -> Vec<BodyGradient> {
        assert_eq!(params.len(), d_vertices.len());
        assert_eq!(params.len(), d_joints.len());
        self.backward_chunk(params, vertices, d_vertices, d_joints)
    }

    /// Backward for many bodies in parallel; `d_vertices[n]` and `d_joints[n]` belong to body n.
    pub fn backward_batch(
        &self,
        params: &[BodyParams<'_>],
        vertices: Vertices<'_>,
        d_vertices: &[Vec<DVec3>],
        d_joints: &[Vec<DVec3>],
    ) -> Vec<BodyGradient> {
        assert_eq!(params.len(), d_vertices.len());
        assert_eq!(params.len(), d_joints.len());
        params
            .par_chunks(CHUNK)
            .zip(d_vertices.par_chunks(CHUNK).zip(d_joints.par_chunks(CHUNK)))
            .flat_map_iter(|(p, (dv, dj))| {
                let dv: Vec<&[DVec3]> = dv.iter().map(Vec::as_slice).collect();
                let dj: Vec<&[DVec3]> = dj.iter().map(Vec::as_slice).collect();
                self.backward_chunk(p, vertices, &dv, &dj)
            })
            .collect()
    }

    fn backward_chunk(
        &self,
        params: &[BodyParams<'_>],
        vertices: Vertices<'_>,
        d_vertices: &[&[DVec3]],
        d_joints: &[&[DVec3]],
    ) -> Vec<BodyGradient> {
        let shapes = ChunkShapes::new(self, params, vertices);
        self.backward_chunk_shaped(params, vertices, &shapes, d_vertices, d_joints)
    }

    fn backward_chunk_shaped(
        &self,
        params: &[BodyParams<'_>],
        vertices: Vertices<'_>,
        shapes: &ChunkShapes<'_>,
        d_vertices: &[&[DVec3]],
        d_joints: &[&[DVec3]],
    ) -> Vec<BodyGradient> {
        let count = vertices.count(self);
        let b = self.num_betas;
        let kins: Vec<Kinematics> = params
            .iter()
            .zip(d_vertices.iter().zip(d_joints))
            .map(|(p, (dv, dj))| {
                self.check(p);
                assert_eq!(dv.len(), count, "one gradient per produced vertex");
                assert!(dj.is_empty() || dj.len() == NUM_JOINTS, "joint gradients: none or 24");
                self.kinematics(p)
            })
            .collect();
        let mut acc: Vec<Accumulators> =
            params.iter().map(|_| Accumulators::new(b, self.posedirs.is_some())).collect();
        // dL/dA_k per body as twelve numbers in `Kinematics::affine`'s layout while the vertices
        // are summed (each the sum `skin_r` and `skin_t` would hold, bit for bit).
        let mut d_affine: Vec<[[f64; 12]; NUM_JOINTS]> = vec![[[0.0; 12]; NUM_JOINTS]; params.len()];

        // Step 5 backwards, then 3 and 1, vertex by vertex within each block, body by body (each
        // body's sums still run over its vertices in order, so the bits are those of one body alone).
        for block in vertex_blocks(count) {
            for (n, (p, kin)) in params.iter().zip(&kins).enumerate() {
                let a = &mut acc[n];
                let d_affine = &mut d_affine[n];
                let rest = &shapes.rest_of(n)[block.clone()];
                let feature = kin.pose_feature.as_deref();
                for ((i, &shaped), &dv) in block.clone().zip(rest).zip(&d_vertices[n][block.clone()]) {
                    if dv == DVec3::ZERO {
                        continue;
                    }
                    let v = vertices.id(i);
                    let x = self.corrected_vertex(v, shaped, feature);
                    let m = self.skin_transform(v, kin);
                    let r = DMat3::from_cols_slice(&m[..9]);
                    a.scale += dv.dot(skinned(&m, x));
                    a.transl += dv;
                    let g = dv * p.scale;
                    for (k, w) in self.skinning.row(v) {
                        // outer(g w, x) column by column, then g w.
                        let u = (g * w).to_array();
                        let d = &mut d_affine[k];
                        for (column, &xc) in x.to_array().iter().enumerate() {
                            for (d, ui) in d[3 * column..3 * column + 3].iter_mut().zip(u) {
                                *d += ui * xc;
                            }
                        }
                        for (d, ui) in d[9..].iter_mut().zip(u) {
                            *d += ui;
                        }
                    }
                    let dp = r.transpose() * g;
                    let dirs = &self.shapedirs[v * 3 * b..(v + 1) * 3 * b];
                    // Split, so that the loop reads three slices without a bounds check each.
                    let (sx, yz) = dirs.split_at(b);
                    let (sy, sz) = yz.split_at(b);
                    for (((d, x), y), z) in a.betas.iter_mut().zip(sx).zip(sy).zip(sz) {
                        *d += x * dp.x + y * dp.y + z * dp.z;
                    }
                    if let (Some(posedirs), Some(df)) = (&self.posedirs, a.feature.as_mut()) {
                        let row = &posedirs[v * 3 * NUM_POSE_FEATURES..(v + 1) * 3 * NUM_POSE_FEATURES];
                        let (px, rest) = row.split_at(NUM_POSE_FEATURES);
                        let (py, pz) = rest.split_at(NUM_POSE_FEATURES);
                        for (m, d) in df.iter_mut().enumerate() {
                            *d += px[m] * dp.x + py[m] * dp.y + pz[m] * dp.z;
                        }
                    }
                }
            }
        }
        for (a, d_affine) in acc.iter_mut().zip(&d_affine) {
            for ((r, t), d) in a.skin_r.iter_mut().zip(&mut a.skin_t).zip(d_affine) {
                *r = DMat3::from_cols_slice(&d[..9]);
                *t = DVec3::from_slice(&d[9..]);
            }
        }
        params
            .iter()
            .zip(kins)
            .zip(acc)
            .zip(d_joints)
            .map(|(((p, kin), a), dj)| self.backward_kinematics(p, &kin, a, dj))
            .collect()
    }

    /// Steps 4 and 2 backwards for one body, from the per-vertex accumulators.
    pub(crate) fn backward_kinematics(
        &self,
        params: &BodyParams<'_>,
        kin: &Kinematics,
        acc: Accumulators,
        d_joints: &[DVec3],
    ) -> BodyGradient {
        let b = self.num_betas;
        let s = params.scale;
        let Accumulators { mut betas, feature, skin_r, skin_t, mut scale, mut transl } = acc;

        // A_j = [R(G_j) | t(G_j) − R(G_j)·J_j] backwards, plus the joint outputs.
        let mut d_global_r = skin_r;
        let mut d_global_t = skin_t.clone();
        let mut d_rest = vec![DVec3::ZERO; NUM_JOINTS];
        for j in 0..NUM_JOINTS {
            d_global_r[j] -= outer(skin_t[j], kin.rest_joints[j]);
            d_rest[j] -= kin.global_r[j].transpose() * skin_t[j];
        }
        for (j, &dj) in d_joints.iter().enumerate() {
            scale += dj.dot(kin.global_t[j]);
            transl += dj;
            d_global_t[j] += dj * s;
        }

        // Step 4 backwards: children before parents.
        let mut d_local = vec![DMat3::ZERO; NUM_JOINTS];
        for j in (0..NUM_JOINTS).rev() {
            match self.parents[j] {
                usize::MAX => {
                    d_local[j] += d_global_r[j];
                    d_rest[j] += d_global_t[j];
                }
                p => {
                    let offset = kin.rest_joints[j] - kin.rest_joints[p];
                    let parent_r_t = kin.global_r[p].transpose();
                    let (dgr, dgt) = (d_global_r[j], d_global_t[j]);
                    d_global_r[p] += dgr * kin.local[j].transpose() + outer(dgt, offset);
                    d_local[j] += parent_r_t * dgr;
                    d_global_t[p] += dgt;
                    let d_offset = parent_r_t * dgt;
                    d_rest[j] += d_offset;
                    d_rest[p] -= d_offset;
                }
            }
        }
        // Step 3's dependence on the rotations.
        if let Some(df) = &feature {
            for (j, d) in d_local.iter_mut().enumerate().skip(1) {
                let block = &df[(j - 1) * 9..j * 9];
                *d += DMat3::from_cols(
                    DVec3::new(block[0], block[3], block[6]),
                    DVec3::new(block[1], block[4], block[7]),
                    DVec3::new(block[2], block[5], block[8]),
                );
            }
        }
        let mut d_pose = vec![0.0; NUM_POSE_PARAMS];
        for j in 0..NUM_JOINTS {
            let (_, jacobian) = rodrigues_with_jacobian(DVec3::from_slice(&params.pose[3 * j..3 * j + 3]));
            for i in 0..3 {
                d_pose[3 * j + i] = frobenius(&d_local[j], &jacobian[i]);
            }
        }
        // Step 2 backwards (the regressor is folded into the shape space).
        for (j, dj) in d_rest.iter().enumerate() {
            let dirs = &self.joint_shapedirs[j * 3 * b..(j + 1) * 3 * b];
            for (k, d) in betas.iter_mut().enumerate() {
                *d += dirs[k] * dj.x + dirs[b + k] * dj.y + dirs[2 * b + k] * dj.z;
            }
        }
        BodyGradient { betas, pose: d_pose, scale, transl }
    }
}

/// The shaped rest vertices T + S·β (step 1) of a chunk's bodies, computed once per distinct β:
/// the fit batches a person's frames together, and they share one β, so the shape blend (the
/// costliest part of posing a vertex without correctives) is done per person, not per frame —
/// or given, blended once for all of a person's chunks ([`ShapedRest`]).
struct ChunkShapes<'a> {
    /// Per body, its row of `rest`.
    shape_of: Vec<usize>,
    /// Per distinct β, the shaped vertices in the order of the `Vertices` asked for.
    rest: Vec<Cow<'a, [DVec3]>>,
}

impl<'a> ChunkShapes<'a> {
    fn new(model: &BodyModel, params: &[BodyParams<'_>], vertices: Vertices<'_>) -> Self {
        let mut distinct: Vec<&[f64]> = Vec::new();
        let shape_of = params
            .iter()
            .map(|p| {
                distinct.iter().position(|&b| b == p.betas).unwrap_or_else(|| {
                    distinct.push(p.betas);
                    distinct.len() - 1
                })
            })
            .collect();
        let rest = distinct.iter().map(|betas| Cow::Owned(blend(model, betas, vertices))).collect();
        Self { shape_of, rest }
    }

    /// Every body's shape from `rest`.
    ///
    /// # Panics
    /// If a body's β is not the one `rest` was blended from, or `vertices` are not its vertices.
    fn given(
        rest: &'a ShapedRest,
        params: &[BodyParams<'_>],
        vertices: Vertices<'_>,
        model: &BodyModel,
    ) -> Self {
        assert_eq!(rest.vertices.len(), vertices.count(model), "shaped for other vertices");
        assert!(params.iter().all(|p| p.betas == rest.betas.as_slice()), "shaped for another β");
        Self { shape_of: vec![0; params.len()], rest: vec![Cow::Borrowed(&rest.vertices)] }
    }

    /// Body `body`'s shaped vertices.
    fn rest_of(&self, body: usize) -> &[DVec3] {
        &self.rest[self.shape_of[body]]
    }
}

/// R·x + t for a blended transform `m` ([`BodyModel::skin_transform`]), as `DMat3 * DVec3 +
/// DVec3` computes it: ((R₀ x + R₁ y) + R₂ z) + t, column by column.
#[inline]
fn skinned(m: &[f64; 12], x: DVec3) -> DVec3 {
    DVec3::new(
        m[0] * x.x + m[3] * x.y + m[6] * x.z + m[9],
        m[1] * x.x + m[4] * x.y + m[7] * x.z + m[10],
        m[2] * x.x + m[5] * x.y + m[8] * x.z + m[11],
    )
}

/// The passes over a chunk go through its vertices in blocks of this many, each body in turn
/// within a block: a body's loop runs over plain slices, while a vertex's corrective rows (SMPL's
/// posedirs, 34 MB, when the model has them) are still read from memory once for the whole
/// chunk — a block's rows (64 × 3 × 207 values, 318 KB) stay in cache from one body to the next.
const VERTEX_BLOCK: usize = 64;

fn vertex_blocks(count: usize) -> impl Iterator<Item = std::ops::Range<usize>> {
    (0..count).step_by(VERTEX_BLOCK).map(move |start| start..(start + VERTEX_BLOCK).min(count))
}

/// T + S·β at `vertices`, in their order.
fn blend(model: &BodyModel, betas: &[f64], vertices: Vertices<'_>) -> Vec<DVec3> {
    (0..vertices.count(model)).map(|i| model.shaped_vertex(vertices.id(i), betas)).collect()
}

/// One β's shaped rest vertices (step 1) at a set of vertices, blended once for every body of
/// that β that [`BodyModel::forward_shaped`] and [`BodyModel::backward_shaped`] pose: the fit
/// blends each person's once per iteration instead of once per chunk of frames and pass.
pub struct ShapedRest {
    betas: Vec<f64>,
    vertices: Vec<DVec3>,
}

/// Bodies per chunk in the batched passes: enough to reuse each vertex's rows, few enough that
/// the chunk's per-body state stays in cache.
pub const CHUNK: usize = 16;

/// One body's sums over vertices in the backward pass (what the GPU skinning reads back).
pub(crate) struct Accumulators {
    pub(crate) betas: Vec<f64>,
    pub(crate) feature: Option<Vec<f64>>,
    /// dL/dR(A_k) and dL/dt(A_k) per joint.
    pub(crate) skin_r: Vec<DMat3>,
    pub(crate) skin_t: Vec<DVec3>,
    pub(crate) scale: f64,
    pub(crate) transl: DVec3,
}

impl Accumulators {
    pub(crate) fn new(num_betas: usize, correctives: bool) -> Self {
        Self {
            betas: vec![0.0; num_betas],
            feature: correctives.then(|| vec![0.0; NUM_POSE_FEATURES]),
            skin_r: vec![DMat3::ZERO; NUM_JOINTS],
            skin_t: vec![DVec3::ZERO; NUM_JOINTS],
            scale: 0.0,
            transl: DVec3::ZERO,
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
