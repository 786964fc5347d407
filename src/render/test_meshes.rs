//! Meshes and masks the render and silhouette tests share.

use glam::DVec3;

use super::raster::{Mesh, Raster};
use crate::video::Intrinsics;

/// A square of side `side_m` facing the camera at z = 2, centred at (x, y).
pub(crate) fn square(x: f64, y: f64, side_m: f64) -> Vec<DVec3> {
    let r = 0.5 * side_m;
    vec![
        DVec3::new(x - r, y - r, 2.0),
        DVec3::new(x + r, y - r, 2.0),
        DVec3::new(x + r, y + r, 2.0),
        DVec3::new(x - r, y + r, 2.0),
    ]
}

pub(crate) const SQUARE: [[u32; 3]; 2] = [[0, 1, 2], [0, 2, 3]];

pub(crate) fn hard(vertices: &[DVec3], faces: &[[u32; 3]], k: &Intrinsics, w: usize, h: usize) -> Vec<bool> {
    let mut raster = Raster::new(w, h);
    raster.draw(k, &[Mesh { vertices, faces, label: 1 }]);
    raster.label.iter().map(|&l| l != 0).collect()
}

/// The open body in a walking pose, facing the camera 4 m away, on a 160 × 90 grid.
pub(crate) fn posed_open_body() -> (Vec<DVec3>, Vec<[u32; 3]>, Intrinsics) {
    use crate::body::{BodyModel, BodyParams, Vertices, named_pose};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz");
    let model = BodyModel::load(&path).expect("the open body model is in the repository");
    let mut pose = named_pose("walk").expect("a named pose");
    pose[0] = std::f64::consts::PI;
    let params = BodyParams { betas: &[], pose: &pose, scale: 1.0, transl: DVec3::new(0.1, 0.2, 4.0) };
    let body = model.forward(&params, Vertices::All);
    (body.vertices, model.faces.clone(), Intrinsics { fx: 78.0, fy: 78.0, cx: 80.0, cy: 45.0 })
}

/// Vertex clustering on a grid of `cell_m` (centroids; collapsed and repeated faces dropped):
/// a coarse stand-in for the fit's decimated render mesh.
pub(crate) fn clustered(vertices: &[DVec3], faces: &[[u32; 3]], cell_m: f64) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    use std::collections::{HashMap, HashSet};
    let mut index = HashMap::new();
    let mut sums: Vec<(DVec3, f64)> = Vec::new();
    let of: Vec<u32> = vertices
        .iter()
        .map(|&v| {
            let key = (v / cell_m).floor().as_i64vec3().to_array();
            let id = *index.entry(key).or_insert_with(|| {
                sums.push((DVec3::ZERO, 0.0));
                sums.len() as u32 - 1
            });
            sums[id as usize].0 += v;
            sums[id as usize].1 += 1.0;
            id
        })
        .collect();
    let mut seen = HashSet::new();
    let faces = faces
        .iter()
        .map(|f| f.map(|v| of[v as usize]))
        .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
        .filter(|f| {
            let mut key = *f;
            key.sort_unstable();
            seen.insert(key)
        })
        .collect();
    (sums.iter().map(|&(s, n)| s / n).collect(), faces)
}

/// The fit's render mesh (`decimate` at 8 cm) in the walking pose at 4 m, and the hard raster
/// of the full body one pixel to its left as its mask.
pub(crate) fn posed_render_mesh() -> (Vec<DVec3>, Vec<[u32; 3]>, Vec<bool>) {
    use crate::body::{BodyModel, BodyParams, Vertices, decimate::decimate, named_pose};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz");
    let model = BodyModel::load(&path).expect("the open body model is in the repository");
    let render = decimate(&model, 0.08);
    let mut pose = named_pose("walk").expect("a named pose");
    pose[0] = std::f64::consts::PI;
    let params = BodyParams { betas: &[], pose: &pose, scale: 1.0, transl: DVec3::new(0.1, 0.2, 4.0) };
    let body = model.forward(&params, Vertices::Subset(&render.vertices));
    let (full, faces, k) = posed_open_body();
    let (w, h) = (160, 90);
    let covered = hard(&full, &faces, &k, w, h);
    let target = (0..w * h).map(|i| i % w + 1 < w && covered[i + 1]).collect();
    (body.vertices, render.faces, target)
}
