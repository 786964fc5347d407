//! The body model held in memory: plain arrays, reshaped once at load time, with sparse skinning
//! weights and a joint regressor folded into the shape space.

use glam::DVec3;

/// SMPL's kinematic tree has 24 joints; every supported file has exactly that tree.
pub const NUM_JOINTS: usize = 24;
/// Axis-angle pose parameters: 24 joints × 3, global orientation first.
pub const NUM_POSE_PARAMS: usize = 3 * NUM_JOINTS;
/// SMPL's pose-corrective features: (R_j − I) for the 23 non-root joints, row-major.
pub const NUM_POSE_FEATURES: usize = 9 * (NUM_JOINTS - 1);

/// Compressed sparse rows: row r holds `index[offsets[r]..offsets[r+1]]` with their `weight`s.
#[derive(Debug, Clone, PartialEq)]
pub struct SparseRows {
    pub offsets: Vec<u32>,
    pub index: Vec<u32>,
    pub weight: Vec<f64>,
}

impl SparseRows {
    /// Keeps the entries of each row whose magnitude exceeds `threshold`.
    pub fn from_dense_rows<'a>(rows: impl Iterator<Item = &'a [f64]>, threshold: f64) -> Self {
        let mut out = Self { offsets: vec![0], index: Vec::new(), weight: Vec::new() };
        for row in rows {
            for (i, &w) in row.iter().enumerate() {
                if w.abs() > threshold {
                    out.index.push(i as u32);
                    out.weight.push(w);
                }
            }
            out.offsets.push(out.index.len() as u32);
        }
        out
    }

    pub fn num_rows(&self) -> usize {
        self.offsets.len() - 1
    }

    /// The (column, weight) pairs of row `r`.
    #[inline]
    pub fn row(&self, r: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let range = self.offsets[r] as usize..self.offsets[r + 1] as usize;
        self.index[range.clone()].iter().map(|&i| i as usize).zip(self.weight[range].iter().copied())
    }

    pub fn nnz(&self) -> usize {
        self.index.len()
    }
}

/// A named body shape stored with the model (the open model's age and sex presets).
#[derive(Debug, Clone, PartialEq)]
pub struct Preset {
    pub name: String,
    pub betas: Vec<f64>,
    /// Rest-pose (T-pose) height in metres as stored in the file.
    pub height_m: Option<f64>,
    pub years: Option<f64>,
}

/// A body model in the SMPL layout.
#[derive(Debug, Clone)]
pub struct BodyModel {
    /// "open-body", "smpl", or the file's stem.
    pub name: String,
    /// Hex SHA-256 of the file it was loaded from (empty for generated models).
    pub sha256: String,
    pub(crate) num_betas: usize,
    /// [V] rest template, metres, y up.
    pub(crate) v_template: Vec<DVec3>,
    /// [V, 3, B] shape directions, flattened.
    pub(crate) shapedirs: Vec<f64>,
    /// [V, 3, 207] pose correctives, flattened; `None` when the file has none (or all zero).
    pub(crate) posedirs: Option<Vec<f64>>,
    /// [24] joints of the template: J_regressor · v_template.
    pub(crate) joint_template: Vec<DVec3>,
    /// [24, 3, B]: J_regressor · shapedirs, so rest joints are J_template + J_shapedirs · β.
    pub(crate) joint_shapedirs: Vec<f64>,
    /// Parent of each joint (`usize::MAX` for the root); parents come before children.
    pub(crate) parents: Vec<usize>,
    /// Per vertex: the joints that move it and their skinning weights.
    pub(crate) skinning: SparseRows,
    /// Per joint: the vertices it is regressed from (kept for inspection and tests).
    pub(crate) joint_regressor: SparseRows,
    /// Triangles, counter-clockwise seen from outside.
    pub faces: Vec<[u32; 3]>,
    /// Per keypoint (COCO-17 first, then feet): a vertex regressor applied to the posed mesh.
    pub(crate) keypoint_regressor: Option<SparseRows>,
    pub keypoint_names: Vec<String>,
    /// One surface vertex per keypoint, same order.
    pub keypoint_vertex_ids: Option<Vec<u32>>,
    /// Mirror vertex of each vertex.
    pub symmetry: Option<Vec<u32>>,
    pub presets: Vec<Preset>,
    /// The file's `metadata_json`, if any.
    pub metadata: serde_json::Value,
}

impl BodyModel {
    pub fn num_vertices(&self) -> usize {
        self.v_template.len()
    }

    pub fn num_betas(&self) -> usize {
        self.num_betas
    }

    /// The id of the shape space this model's β live in, as a cache's regressor records it
    /// (`models.regressor.shape_space` in meta.json): [`SMPL_SHAPE_SPACE`] for SMPL files
    /// (scripts/smpl_to_npz.py keeps their stem: `SMPL_NEUTRAL`, `basicModel_f_...`), else the
    /// model's own name (`open-body`), since no other model shares its β.
    ///
    /// [`SMPL_SHAPE_SPACE`]: crate::observe::SMPL_SHAPE_SPACE
    pub fn shape_space(&self) -> &str {
        let name = self.name.to_ascii_lowercase();
        if name.starts_with("smpl") || name.starts_with("basicmodel") {
            crate::observe::SMPL_SHAPE_SPACE
        } else {
            &self.name
        }
    }

    pub fn has_pose_correctives(&self) -> bool {
        self.posedirs.is_some()
    }

    pub fn parents(&self) -> &[usize] {
        &self.parents
    }

    pub fn skinning(&self) -> &SparseRows {
        &self.skinning
    }

    pub fn joint_regressor(&self) -> &SparseRows {
        &self.joint_regressor
    }

    pub fn keypoint_regressor(&self) -> Option<&SparseRows> {
        self.keypoint_regressor.as_ref()
    }

    pub fn preset(&self, name: &str) -> Option<&Preset> {
        self.presets.iter().find(|p| p.name == name)
    }

    /// [V] the rest-pose mesh of shape β (no scale, no translation).
    pub fn shaped_vertices(&self, betas: &[f64]) -> Vec<DVec3> {
        (0..self.num_vertices()).map(|v| self.shaped_vertex(v, betas)).collect()
    }

    pub(crate) fn shaped_vertex(&self, v: usize, betas: &[f64]) -> DVec3 {
        let b = self.num_betas;
        let (x, rest) = self.shapedirs[v * 3 * b..(v + 1) * 3 * b].split_at(b);
        let (y, z) = rest.split_at(b);
        let mut p = self.v_template[v];
        // Term by term in β's order, as `p += dir_k · β_k` (the same sums, without bounds checks).
        for (((&beta, dx), dy), dz) in betas.iter().zip(x).zip(y).zip(z) {
            p += DVec3::new(*dx, *dy, *dz) * beta;
        }
        p
    }

    /// [24] rest-pose joints of shape β.
    pub fn rest_joints(&self, betas: &[f64]) -> Vec<DVec3> {
        let b = self.num_betas;
        (0..NUM_JOINTS)
            .map(|j| {
                let dirs = &self.joint_shapedirs[j * 3 * b..(j + 1) * 3 * b];
                let mut p = self.joint_template[j];
                for (k, &beta) in betas.iter().enumerate().take(b) {
                    p += DVec3::new(dirs[k], dirs[b + k], dirs[2 * b + k]) * beta;
                }
                p
            })
            .collect()
    }

    /// Rest-pose height (extent along y) of shape β, metres.
    pub fn height_m(&self, betas: &[f64]) -> f64 {
        let (lo, hi) = self
            .shaped_vertices(betas)
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p.y), hi.max(p.y)));
        hi - lo
    }

    /// [`height_m`](Self::height_m) and its gradient dH/dβ: the height is the y extent between
    /// the highest and the lowest vertex, each moving with its own shape directions (exact
    /// wherever those two vertices stay the extremes).
    pub fn height_with_gradient(&self, betas: &[f64]) -> (f64, Vec<f64>) {
        let shaped = self.shaped_vertices(betas);
        let by_y = |a: &(usize, &DVec3), b: &(usize, &DVec3)| a.1.y.total_cmp(&b.1.y);
        let (Some((top, high)), Some((bottom, low))) =
            (shaped.iter().enumerate().max_by(by_y), shaped.iter().enumerate().min_by(by_y))
        else {
            return (0.0, vec![0.0; betas.len()]);
        };
        let b = self.num_betas;
        let y_dirs = |v: usize| &self.shapedirs[v * 3 * b + b..v * 3 * b + 2 * b];
        let mut gradient: Vec<f64> = y_dirs(top).iter().zip(y_dirs(bottom)).map(|(t, l)| t - l).collect();
        gradient.resize(betas.len(), 0.0);
        (high.y - low.y, gradient)
    }

    /// Builds a model from arrays already in memory, deriving the folded joint regressor.
    /// `shapedirs` is [V, 3, B], `posedirs` [V, 3, 207], `joint_regressor` rows are joints.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn from_parts(
        name: String,
        v_template: Vec<DVec3>,
        shapedirs: Vec<f64>,
        num_betas: usize,
        posedirs: Option<Vec<f64>>,
        joint_regressor: SparseRows,
        skinning: SparseRows,
        parents: Vec<usize>,
        faces: Vec<[u32; 3]>,
    ) -> Self {
        let b = num_betas;
        let mut joint_template = vec![DVec3::ZERO; NUM_JOINTS];
        let mut joint_shapedirs = vec![0.0; NUM_JOINTS * 3 * b];
        for (j, joint) in joint_template.iter_mut().enumerate() {
            for (v, w) in joint_regressor.row(j) {
                *joint += v_template[v] * w;
                let src = &shapedirs[v * 3 * b..(v + 1) * 3 * b];
                for (dst, s) in joint_shapedirs[j * 3 * b..(j + 1) * 3 * b].iter_mut().zip(src) {
                    *dst += w * s;
                }
            }
        }
        Self {
            name,
            sha256: String::new(),
            num_betas,
            v_template,
            shapedirs,
            posedirs,
            joint_template,
            joint_shapedirs,
            parents,
            skinning,
            joint_regressor,
            faces,
            keypoint_regressor: None,
            keypoint_names: Vec::new(),
            keypoint_vertex_ids: None,
            symmetry: None,
            presets: Vec::new(),
            metadata: serde_json::Value::Null,
        }
    }
}

impl BodyModel {
    /// The same model with its pose correctives dropped (plain LBS), e.g. to compare the two.
    pub fn without_pose_correctives(mut self) -> Self {
        self.posedirs = None;
        self
    }
}
