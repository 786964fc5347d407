//! Joint sets: named points computed from a posed body, each a weighted sum of posed SMPL joints
//! and posed vertices. Assembled in a fixed order: the regressor's joints, then points picked from
//! vertices, mapped to the detector's keypoint order.
//!
//! * SMPL-24: the kinematic joints themselves (output files);
//! * COCO-17: what 2D pose detectors give (the 2D term). The reference's SMPL→COCO regressor is
//!   licensed, so ours is built for any model in the layout: the model's own keypoint regressor when
//!   it has one (the open model), else SMPL joints for the limbs and named surface vertices for
//!   nose, eyes and ears;
//! * MuPoTS-17: the evaluation skeleton (approximate: see [`JointSet::mupots17`]).

use glam::DVec3;

use super::BodyError;
use super::model::BodyModel;

pub const SMPL_JOINT_NAMES: [&str; 24] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hand",
    "right_hand",
];

pub const COCO17_NAMES: [&str; 17] = [
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
];

pub const MUPOTS17_NAMES: [&str; 17] = [
    "head_top",
    "thorax",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
    "pelvis",
    "spine",
    "head",
];

/// SMPL-topology vertices (6890-vertex meshes) for the face keypoints, as the body-model
/// literature names them: nose, left eye, right eye, left ear, right ear.
const SMPL_FACE_VERTICES: [u32; 5] = [332, 2800, 6260, 583, 4071];
/// SMPL-topology feet: left big toe, small toe, heel, right big toe, small toe, heel.
const SMPL_FOOT_VERTICES: [u32; 6] = [3216, 3226, 3387, 6617, 6624, 6787];
const SMPL_VERTICES: usize = 6890;

/// COCO-17's limb keypoints (indices 5..17) as SMPL joints.
const COCO_LIMB_JOINTS: [usize; 12] = [16, 17, 18, 19, 20, 21, 1, 2, 4, 5, 7, 8];

/// Where a point of a joint set comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PointSource {
    Joint(usize),
    /// An index into [`JointSet::support`].
    Vertex(usize),
}

/// A set of named points, each Σ w·(posed joint or posed vertex).
#[derive(Debug, Clone)]
pub struct JointSet {
    pub name: &'static str,
    pub names: Vec<&'static str>,
    /// The vertices the set reads, in the order the forward pass should produce them
    /// (`Vertices::Subset(&set.support)`).
    pub support: Vec<u32>,
    rows: Vec<Vec<(PointSource, f64)>>,
}

struct Builder {
    support: Vec<u32>,
    rows: Vec<Vec<(PointSource, f64)>>,
}

impl Builder {
    fn new() -> Self {
        Self { support: Vec::new(), rows: Vec::new() }
    }

    fn vertex(&mut self, id: u32) -> PointSource {
        let slot = self.support.iter().position(|&v| v == id).unwrap_or_else(|| {
            self.support.push(id);
            self.support.len() - 1
        });
        PointSource::Vertex(slot)
    }

    fn row(&mut self, terms: Vec<(PointSource, f64)>) {
        self.rows.push(terms);
    }

    fn finish(self, name: &'static str, names: &[&'static str]) -> JointSet {
        JointSet { name, names: names.to_vec(), support: self.support, rows: self.rows }
    }
}

impl JointSet {
    /// The 24 kinematic joints.
    pub fn smpl24() -> Self {
        let mut b = Builder::new();
        for j in 0..24 {
            b.row(vec![(PointSource::Joint(j), 1.0)]);
        }
        b.finish("smpl24", &SMPL_JOINT_NAMES)
    }

    /// COCO-17 keypoints for this model (see the module comment for the sources).
    pub fn coco17(model: &BodyModel) -> Result<Self, BodyError> {
        let mut b = Builder::new();
        if let Some(regressor) = model.keypoint_regressor() {
            for k in 0..17 {
                let terms = regressor.row(k).map(|(v, w)| (b.vertex(v as u32), w)).collect();
                b.row(terms);
            }
            return Ok(b.finish("coco17", &COCO17_NAMES));
        }
        let face: Vec<u32> = if model.num_vertices() == SMPL_VERTICES {
            SMPL_FACE_VERTICES.to_vec()
        } else if let Some(ids) = model.keypoint_vertex_ids.as_ref().filter(|ids| ids.len() >= 5) {
            ids[..5].to_vec()
        } else {
            return Err(BodyError::Unsupported {
                what: format!(
                    "body model {:?} has neither a keypoint regressor, nor keypoint vertex ids, nor SMPL's topology: \
                     COCO-17 keypoints cannot be placed on it",
                    model.name
                ),
            });
        };
        for id in face {
            let term = b.vertex(id);
            b.row(vec![(term, 1.0)]);
        }
        for j in COCO_LIMB_JOINTS {
            b.row(vec![(PointSource::Joint(j), 1.0)]);
        }
        Ok(b.finish("coco17", &COCO17_NAMES))
    }

    /// MuPoTS-17 for evaluation. Limbs, pelvis, neck (thorax) and head are SMPL joints; the head
    /// top is the highest rest-pose vertex skinned mostly to the head; "spine" is spine2. This is
    /// an approximation of the dataset's skeleton (the reference's regressor for it is licensed);
    /// evaluation reports say so.
    pub fn mupots17(model: &BodyModel) -> Result<Self, BodyError> {
        let head = 15;
        let head_top = (0..model.num_vertices())
            .filter(|&v| {
                model.skinning().row(v).max_by(|a, b| a.1.total_cmp(&b.1)).is_some_and(|(j, _)| j == head)
            })
            .max_by(|&a, &b| model.v_template[a].y.total_cmp(&model.v_template[b].y))
            .ok_or_else(|| BodyError::Unsupported {
                what: format!("body model {:?} has no vertices skinned to the head", model.name),
            })?;
        let mut b = Builder::new();
        let top = b.vertex(head_top as u32);
        b.row(vec![(top, 1.0)]);
        for j in [12, 17, 19, 21, 16, 18, 20, 2, 5, 8, 1, 4, 7, 0, 6, 15] {
            b.row(vec![(PointSource::Joint(j), 1.0)]);
        }
        Ok(b.finish("mupots17", &MUPOTS17_NAMES))
    }

    pub fn len(&self) -> usize {
        self.rows.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Each point's weighted sources, in the order [`Self::evaluate`] sums them (the GPU's
    /// joints kernel uploads them).
    pub fn rows(&self) -> &[Vec<(PointSource, f64)>] {
        &self.rows
    }

    /// The points, from the posed joints and the posed `support` vertices.
    pub fn evaluate(&self, joints: &[DVec3], support_vertices: &[DVec3]) -> Vec<DVec3> {
        self.rows
            .iter()
            .map(|row| {
                row.iter()
                    .map(|&(term, w)| match term {
                        PointSource::Joint(j) => joints[j] * w,
                        PointSource::Vertex(i) => support_vertices[i] * w,
                    })
                    .sum()
            })
            .collect()
    }

    /// The same points from fewer vertices: each row keeps its `max_vertices` heaviest vertex
    /// terms, rescaled so that the row's vertex weights keep their sum (a keypoint regressor's
    /// rows sum to one, which makes the point follow the body's translation and scale exactly).
    /// A dense learned regressor spreads tiny weights over thousands of vertices; the fit poses
    /// only what its terms read, so this is what keeps the keypoints cheap.
    pub fn sparsified(&self, max_vertices: usize) -> JointSet {
        let mut b = Builder::new();
        for row in &self.rows {
            let mut vertices: Vec<(usize, f64)> = row
                .iter()
                .filter_map(|&(term, w)| match term {
                    PointSource::Vertex(i) => Some((i, w)),
                    PointSource::Joint(_) => None,
                })
                .collect();
            let total: f64 = vertices.iter().map(|v| v.1).sum();
            vertices.sort_by(|a, c| c.1.abs().total_cmp(&a.1.abs()).then(a.0.cmp(&c.0)));
            vertices.truncate(max_vertices);
            let kept: f64 = vertices.iter().map(|v| v.1).sum();
            let rescale = if kept.abs() > 1e-12 { total / kept } else { 1.0 };
            let mut terms: Vec<(PointSource, f64)> =
                row.iter().filter(|(term, _)| matches!(term, PointSource::Joint(_))).copied().collect();
            for (i, w) in vertices {
                terms.push((b.vertex(self.support[i]), w * rescale));
            }
            b.row(terms);
        }
        JointSet { name: self.name, names: self.names.clone(), support: b.support, rows: b.rows }
    }

    /// Adds dL/d(joints) and dL/d(support vertices) given dL/d(points).
    pub fn backward(&self, d_points: &[DVec3], d_joints: &mut [DVec3], d_support: &mut [DVec3]) {
        for (row, &d) in self.rows.iter().zip(d_points) {
            for &(term, w) in row {
                match term {
                    PointSource::Joint(j) => d_joints[j] += d * w,
                    PointSource::Vertex(i) => d_support[i] += d * w,
                }
            }
        }
    }
}

/// Feet vertices for contact: left big toe, small toe, heel, right big toe, small toe, heel.
pub fn foot_vertices(model: &BodyModel) -> Option<Vec<u32>> {
    if let Some(ids) = model.keypoint_vertex_ids.as_ref().filter(|ids| ids.len() >= 23) {
        return Some(ids[17..23].to_vec());
    }
    (model.num_vertices() == SMPL_VERTICES).then(|| SMPL_FOOT_VERTICES.to_vec())
}
