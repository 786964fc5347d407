//! A coarse render mesh over a subset of the body model's own vertices, for the fit's depth and
//! silhouette terms.
//!
//! Why: the optimiser renders each person at a working resolution where a person is ~35 px tall
//! (one pixel ≈ 5 cm of body), and posing all 13 348 vertices of the open model (LBS forward and
//! backward) is nearly all of a fit's time. The default render mesh has 1 610 vertices, poses 7–8×
//! faster, and draws the full mesh's silhouette to an IoU of 0.94 or better and its depth to a few
//! millimetres there (see [`DEFAULT_CELL_M`] and `tests/body_decimate.rs`). Each of its vertices
//! *is* a model vertex, so the fit poses it with `Vertices::Subset(&mesh.vertices)`: skinning,
//! shape and gradients are exact, nothing is re-fitted or interpolated.
//!
//! Method: vertex clustering on the mean-shape rest mesh (T-pose, β = 0). Vertices are grouped by
//! (dominant skinning joint, which way the vertex normal faces (one of six cube faces), cell of a
//! cubic grid with side `cell_m`); each group keeps the real vertex nearest its centroid; faces
//! are mapped through the groups, and those that collapse (two corners in one group) or repeat an
//! earlier face's vertex set are dropped, keeping the first one's winding.
//! * Keying by joint means two body parts that are only spatially close in the rest pose (the
//!   thighs, the arm against the torso) never share a vertex, which would glue them once posed;
//!   a remapped face joins two parts only where an original face did. SMPL has one joint per
//!   hand, so the fingers of one hand may merge: at this resolution a hand is a pixel or two.
//! * Keying by facing keeps the two sides of a part thinner than a cell (a hand, the foot's edge)
//!   apart. Without it they collapse into one sheet, which is invisible edge-on and leaves the limb
//!   that ends in it open: seen along the arm, the T-pose renders the torso through the hand. At
//!   the same vertex count it raises the worst IoU of the tests' 45 views from 0.91 to 0.94.
//!
//! The result is not a manifold (vertex clustering never is: a few edges have one or three
//! faces), which neither the rasteriser nor a silhouette needs. The vertex count depends on the
//! body's surface area over `cell_m²`, not on the model's resolution, so a cell size means the same
//! on any model in the layout; [`decimate_to`] picks the cell for a vertex budget instead.

use std::collections::HashSet;

use glam::DVec3;

use super::model::{BodyModel, SparseRows};

/// Default grid cell side, metres: 1 610 vertices and 3 428 faces on the open body (from 13 348
/// and 26 692), so posing costs an eighth. At the fit's working resolution (a person ~35 px tall
/// at 4 m, one pixel ≈ 5 cm) a cell is ~0.9 px, and over the tests' 45 views (5 poses × 3 views × 3
/// shapes) the render mesh's silhouette keeps an IoU ≥ 0.937 (mean 0.971) with the full mesh's,
/// better than the full mesh shifted by 3 mm (mean 0.950); its depth lies 2–3 mm behind (chords
/// cut inside a curved surface). Smaller cells gain little: 3.5 cm costs 2 199 vertices for a
/// mean IoU of 0.979.
pub const DEFAULT_CELL_M: f64 = 0.045;

/// A coarse triangle mesh whose vertices are a subset of a body model's vertices.
///
/// Pose it with `model.forward(&params, Vertices::Subset(&mesh.vertices))`: the i-th posed vertex
/// is model vertex `vertices[i]`, and `faces` index into that posed list. Built by [`decimate`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RenderMesh {
    /// Model vertex ids, sorted ascending (so a subset forward walks the model's arrays in order).
    pub vertices: Vec<u32>,
    /// Triangles as indices into `vertices`, with the winding of the model face each came from.
    pub faces: Vec<[u32; 3]>,
}

impl RenderMesh {
    /// The model's own mesh: every vertex and face (for comparisons, or when no decimation is
    /// wanted).
    pub fn full(model: &BodyModel) -> Self {
        Self { vertices: (0..model.num_vertices() as u32).collect(), faces: model.faces.clone() }
    }

    pub fn num_vertices(&self) -> usize {
        self.vertices.len()
    }
}

/// Decimates `model` by vertex clustering with cubic cells of side `cell_m` metres (see the module
/// documentation). Deterministic: the same model and cell give the same mesh.
///
/// # Panics
/// If `cell_m` is not a positive finite number (callers validate user input first).
pub fn decimate(model: &BodyModel, cell_m: f64) -> RenderMesh {
    assert!(cell_m.is_finite() && cell_m > 0.0, "cell size must be positive, got {cell_m}");
    let rest = model.shaped_vertices(&[]);
    let cluster = clusters(&rest, &model.faces, model.skinning(), cell_m);

    // Representative of each cluster: the member nearest the centroid (lowest id on ties).
    let num_clusters = cluster.iter().map(|&c| c as usize + 1).max().unwrap_or(0);
    let mut sum = vec![(DVec3::ZERO, 0usize); num_clusters];
    for (v, &c) in cluster.iter().enumerate() {
        sum[c as usize].0 += rest[v];
        sum[c as usize].1 += 1;
    }
    let centroid: Vec<DVec3> = sum.iter().map(|&(s, n)| s / n as f64).collect();
    let mut best = vec![(u32::MAX, f64::INFINITY); num_clusters];
    for (v, &c) in cluster.iter().enumerate() {
        let d = rest[v].distance_squared(centroid[c as usize]);
        // Vertices come in ascending id, so a strict `<` keeps the lowest id on ties.
        if d < best[c as usize].1 {
            best[c as usize] = (v as u32, d);
        }
    }

    // Faces through the clusters: drop collapsed ones and repeats of a vertex set (including the
    // opposite winding, the two sides of a part squashed flat), keep the first one's winding.
    let mut seen = HashSet::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    for face in &model.faces {
        let c = face.map(|v| cluster[v as usize]);
        if c[0] == c[1] || c[1] == c[2] || c[0] == c[2] {
            continue;
        }
        let mut key = c;
        key.sort_unstable();
        if seen.insert(key) {
            faces.push(c);
        }
    }

    // Keep the clusters some face uses, numbered in ascending order of their vertex id: a cluster
    // that no face survives in would be posed for nothing.
    let mut used = vec![false; num_clusters];
    faces.iter().flatten().for_each(|&c| used[c as usize] = true);
    let mut kept: Vec<u32> = (0..num_clusters as u32).filter(|&c| used[c as usize]).collect();
    kept.sort_unstable_by_key(|&c| best[c as usize].0);
    let mut index = vec![u32::MAX; num_clusters];
    for (i, &c) in kept.iter().enumerate() {
        index[c as usize] = i as u32;
    }
    RenderMesh {
        vertices: kept.iter().map(|&c| best[c as usize].0).collect(),
        faces: faces.iter().map(|f| f.map(|c| index[c as usize])).collect(),
    }
}

/// Decimates `model` to about `target_vertices` vertices; see [`cell_for_target`].
pub fn decimate_to(model: &BodyModel, target_vertices: usize) -> RenderMesh {
    decimate(model, cell_for_target(model, target_vertices))
}

/// The cell side, metres, whose [`decimate`] mesh has the vertex count nearest `target_vertices`
/// (bisection on log cell size between 1 mm and 1 m; the count falls with the cell, though not
/// strictly, so this is the nearest of the cells tried). A target at or above the model's vertex
/// count gives a cell near 1 mm, which keeps about every vertex of a human-sized model. About 25
/// decimations: ~70 ms for the open body.
pub fn cell_for_target(model: &BodyModel, target_vertices: usize) -> f64 {
    let count = |cell: f64| decimate(model, cell).num_vertices();
    let (mut lo, mut hi) = (1e-3_f64.ln(), 1.0_f64.ln());
    let mut best = (usize::MAX, lo.exp());
    // 24 halvings of a factor of 1000 leave the cell known to within 4e-7 relative.
    for _ in 0..24 {
        let mid = 0.5 * (lo + hi);
        let n = count(mid.exp());
        let error = n.abs_diff(target_vertices);
        if error < best.0 {
            best = (error, mid.exp());
        }
        if n > target_vertices {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    best.1
}

/// (dominant joint, normal bin, grid cell): vertices with equal keys form one cluster.
type ClusterKey = (u32, u8, [i64; 3]);

/// [V] the cluster of each vertex, numbered by first appearance in the sorted keys.
fn clusters(rest: &[DVec3], faces: &[[u32; 3]], skinning: &SparseRows, cell_m: f64) -> Vec<u32> {
    let origin = rest.iter().fold(DVec3::INFINITY, |a, &p| a.min(p));
    let normals = vertex_normals(rest, faces);
    let mut keyed: Vec<(ClusterKey, u32)> = rest
        .iter()
        .enumerate()
        .map(|(v, &p)| {
            let cell = ((p - origin) / cell_m).floor();
            let key = (
                dominant_joint(skinning, v),
                normal_bin(normals[v]),
                [cell.x as i64, cell.y as i64, cell.z as i64],
            );
            (key, v as u32)
        })
        .collect();
    keyed.sort_unstable();
    let mut cluster = vec![0; rest.len()];
    for (c, run) in keyed.chunk_by(|a, b| a.0 == b.0).enumerate() {
        for &(_, v) in run {
            cluster[v as usize] = c as u32;
        }
    }
    cluster
}

/// [V] area-weighted vertex normals (unnormalised: only their direction is used).
fn vertex_normals(rest: &[DVec3], faces: &[[u32; 3]]) -> Vec<DVec3> {
    let mut normals = vec![DVec3::ZERO; rest.len()];
    for face in faces {
        let [a, b, c] = face.map(|v| rest[v as usize]);
        let n = (b - a).cross(c - a);
        face.iter().for_each(|&v| normals[v as usize] += n);
    }
    normals
}

/// Which of the six cube faces the normal points through (0..6: +x, −x, +y, −y, +z, −z): opposite
/// normals always land in different bins, so the two sides of a part thinner than a cell (a hand,
/// a foot's sole and instep) stay apart instead of collapsing into one sheet that is invisible
/// edge-on and leaves the limb it ends open.
fn normal_bin(n: DVec3) -> u8 {
    let a = n.abs();
    let axis: usize = if a.x >= a.y && a.x >= a.z {
        0
    } else if a.y >= a.z {
        1
    } else {
        2
    };
    2 * axis as u8 + u8::from(n[axis] < 0.0)
}

/// The joint with the largest skinning weight on vertex `v` (the lowest index on ties).
fn dominant_joint(skinning: &SparseRows, v: usize) -> u32 {
    let mut best = (u32::MAX, f64::NEG_INFINITY);
    for (j, w) in skinning.row(v) {
        if w > best.1 || (w == best.1 && (j as u32) < best.0) {
            best = (j as u32, w);
        }
    }
    best.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::model::NUM_JOINTS;
    use crate::body::synthetic::SMPL_PARENTS;

    /// Two 4 × 4-vertex sheets in the planes z = 0 and z = 1 mm, each skinned fully to `joints[s]`:
    /// two body parts lying against each other, like the thighs. The first faces +z; the second
    /// too, or −z when `facing_away` (the two sides of a part thinner than a cell, like a hand).
    fn two_sheets(joints: [usize; 2], facing_away: bool) -> BodyModel {
        // Coordinates in pairs, so that with 0.5 m cells each sheet has 2 × 2 groups of 4.
        let coords = [0.1, 0.2, 0.6, 0.7];
        let mut v_template = Vec::new();
        let mut weights = Vec::new();
        let mut faces = Vec::new();
        for (s, &joint) in joints.iter().enumerate() {
            let base = v_template.len() as u32;
            for &y in &coords {
                for &x in &coords {
                    v_template.push(DVec3::new(x, y, 1e-3 * s as f64));
                    let mut row = vec![0.0; NUM_JOINTS];
                    row[joint] = 1.0;
                    weights.push(row);
                }
            }
            // Counter-clockwise seen from +z, or from −z.
            for j in 0..3 {
                for i in 0..3 {
                    let a = base + 4 * j + i;
                    if s == 1 && facing_away {
                        faces.extend([[a, a + 5, a + 1], [a, a + 4, a + 5]]);
                    } else {
                        faces.extend([[a, a + 1, a + 5], [a, a + 5, a + 4]]);
                    }
                }
            }
        }
        let v = v_template.len();
        let regressor: Vec<Vec<f64>> = (0..NUM_JOINTS).map(|_| vec![1.0 / v as f64; v]).collect();
        BodyModel::from_parts(
            "two-sheets".into(),
            v_template,
            vec![0.0; v * 3],
            1,
            None,
            SparseRows::from_dense_rows(regressor.iter().map(Vec::as_slice), 0.0),
            SparseRows::from_dense_rows(weights.iter().map(Vec::as_slice), 0.0),
            SMPL_PARENTS.iter().map(|&p| if p < 0 { usize::MAX } else { p as usize }).collect(),
            faces,
        )
    }

    /// (sheet, group row, group column) of each kept vertex, sorted; each group is a 2 × 2 block of
    /// a sheet's 4 × 4 vertices.
    fn groups(mesh: &RenderMesh) -> Vec<[u32; 3]> {
        let mut g: Vec<[u32; 3]> = mesh.vertices.iter().map(|&v| [v / 16, v % 16 / 8, v % 4 / 2]).collect();
        g.sort_unstable();
        g
    }

    fn normal_z(rest: &[DVec3], mesh: &RenderMesh, face: [u32; 3]) -> f64 {
        let [a, b, c] = face.map(|i| rest[mesh.vertices[i as usize] as usize]);
        (b - a).cross(c - a).z
    }

    /// Each sheet alone: 2 × 2 groups, and only its middle quad spans two group rows and columns,
    /// so it keeps 4 vertices and 2 faces facing its way.
    fn assert_two_separate_sheets(model: &BodyModel, mesh: &RenderMesh, second_facing: f64) {
        assert_eq!(mesh.faces.len(), 4);
        let expected: Vec<[u32; 3]> = (0..8).map(|g| [g / 4, g / 2 % 2, g % 2]).collect();
        assert_eq!(groups(mesh), expected);
        let rest = model.shaped_vertices(&[]);
        for &face in &mesh.faces {
            let sheet = face.map(|i| mesh.vertices[i as usize] / 16);
            assert!(sheet[0] == sheet[1] && sheet[1] == sheet[2], "face {face:?} joins the sheets");
            let facing = if sheet[0] == 0 { 1.0 } else { second_facing };
            assert!(facing * normal_z(&rest, mesh, face) > 0.0, "face {face:?} flipped");
        }
    }

    #[test]
    fn touching_parts_with_different_joints_are_not_merged() {
        let model = two_sheets([1, 2], false);
        assert_two_separate_sheets(&model, &decimate(&model, 0.5), 1.0);
    }

    #[test]
    fn the_two_sides_of_a_thin_part_are_not_merged() {
        let model = two_sheets([1, 1], true);
        assert_two_separate_sheets(&model, &decimate(&model, 0.5), -1.0);
    }

    #[test]
    fn touching_parts_with_one_joint_and_facing_merge_into_one_sheet() {
        let model = two_sheets([1, 1], false);
        let mesh = decimate(&model, 0.5);
        // The sheets share cells: the second's faces repeat the first's and are dropped.
        let mut merged: Vec<[u32; 2]> = groups(&mesh).iter().map(|g| [g[1], g[2]]).collect();
        merged.sort_unstable();
        merged.dedup();
        assert_eq!(merged, [[0, 0], [0, 1], [1, 0], [1, 1]]);
        assert_eq!(mesh.vertices.len(), 4);
        assert_eq!(mesh.faces.len(), 2);
        let rest = model.shaped_vertices(&[]);
        assert!(mesh.faces.iter().all(|&f| normal_z(&rest, &mesh, f) > 0.0));
    }

    #[test]
    fn tiny_cells_keep_the_mesh_and_big_cells_collapse_it() {
        let model = two_sheets([1, 2], false);
        assert_eq!(decimate(&model, 1e-4), RenderMesh::full(&model));
        let collapsed = decimate(&model, 10.0);
        assert!(collapsed.vertices.is_empty() && collapsed.faces.is_empty());
    }

    #[test]
    fn cell_for_target_finds_the_nearest_count() {
        let model = two_sheets([1, 2], false);
        assert_eq!(decimate_to(&model, 8).num_vertices(), 8);
        assert_eq!(decimate_to(&model, 1000).num_vertices(), 32);
    }
}
