//! The vertices the fit poses: the decimated render mesh's, then what the keypoint regressor,
//! the temporal term and the silhouette's coarser mesh need of the model's.

use crate::body::{BodyModel, JointSet};
use crate::render::edges::MeshEdges;

/// The temporal term reads every this-many-th vertex of the render mesh (about 200 of 1 600):
/// velocities of neighbouring vertices hardly differ, and the term's own backward pass costs
/// in proportion.
const TEMPORAL_STRIDE: usize = 8;

pub struct PoseSubset {
    /// Model vertex ids, in the order the posed bodies hold them.
    pub ids: Vec<u32>,
    /// Render triangles, indices into `ids`.
    pub faces: Vec<[u32; 3]>,
    /// Where each of the COCO set's support vertices is in `ids`.
    pub support: Vec<usize>,
    /// The temporal term's vertices: every `TEMPORAL_STRIDE`-th of the render mesh's, as model
    /// ids and as positions in `ids`.
    pub temporal_ids: Vec<u32>,
    pub temporal: Vec<usize>,
    /// The silhouette term's coarser mesh, indices into `ids`, with its edge table.
    pub outline: MeshEdges,
}

impl PoseSubset {
    pub fn new(model: &BodyModel, coco: &JointSet, cell_m: f64, outline_cell_m: f64) -> Self {
        let decimated = |cell: f64| {
            if cell > 0.0 {
                crate::body::decimate::decimate(model, cell)
            } else {
                crate::body::decimate::RenderMesh::full(model)
            }
        };
        let mesh = decimated(cell_m);
        let coarse = decimated(outline_cell_m);
        let render = mesh.vertices.len();
        let mut ids = mesh.vertices;
        let mut position: std::collections::HashMap<u32, usize> =
            ids.iter().enumerate().map(|(i, &v)| (v, i)).collect();
        let mut place = |v: u32| {
            *position.entry(v).or_insert_with(|| {
                ids.push(v);
                ids.len() - 1
            })
        };
        let support = coco.support.iter().map(|&v| place(v)).collect();
        let coarse_index: Vec<u32> = coarse.vertices.iter().map(|&v| place(v) as u32).collect();
        let outline_faces: Vec<[u32; 3]> =
            coarse.faces.iter().map(|f| f.map(|c| coarse_index[c as usize])).collect();
        let outline = MeshEdges::new(&outline_faces);
        let temporal: Vec<usize> = (0..render).step_by(TEMPORAL_STRIDE).collect();
        let temporal_ids = temporal.iter().map(|&i| ids[i]).collect();
        Self { ids, faces: mesh.faces, support, temporal_ids, temporal, outline }
    }
}
