//! Per-pixel fragments of one body: the z-buffer raster ([`super::raster`]) of a camera-frame mesh,
//! kept where a mask allows, each covered pixel with its triangle and the pixel centre's
//! barycentric weights in the projected triangle. The depth term blends its vertices' depths with
//! these weights and holds the fragments between rasterisations while the vertices move.

use glam::DVec3;

use super::raster::{Mesh, Raster};
use crate::video::Intrinsics;

/// One covered pixel: which triangle covers it and the pixel centre's barycentric weights.
/// A fit keeps every person-frame's fragments between rasterisations, so they are compact
/// (20 bytes): f32 weights are exact to 1e-7, far below a pixel's share of a triangle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fragment {
    pub pixel: u32,
    pub triangle: u32,
    pub weights: [f32; 3],
}

/// Rasterises one body (camera-frame `vertices`) at the grid of `k` (`width` × `height`) and keeps
/// the covered pixels inside `mask` (row-major, the same grid).
pub fn fragments(
    vertices: &[DVec3],
    faces: &[[u32; 3]],
    k: &Intrinsics,
    width: usize,
    height: usize,
    mask: &[bool],
) -> Vec<Fragment> {
    let mut raster = Raster::new(width, height);
    raster.draw(k, &[Mesh { vertices, faces, label: 1 }]);
    let project = |p: DVec3| (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy);
    let mut out = Vec::new();
    for (pixel, &inside) in mask.iter().enumerate().take(width * height) {
        if raster.label[pixel] == 0 || !inside {
            continue;
        }
        let triangle = raster.triangle[pixel];
        let [a, b, c] = faces[triangle as usize].map(|i| project(vertices[i as usize]));
        let (x, y) = ((pixel % width) as f64 + 0.5, (pixel / width) as f64 + 0.5);
        let area = (b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1);
        let l0 = ((b.0 - x) * (c.1 - y) - (c.0 - x) * (b.1 - y)) / area;
        let l1 = ((c.0 - x) * (a.1 - y) - (a.0 - x) * (c.1 - y)) / area;
        let weights = [l0 as f32, l1 as f32, (1.0 - l0 - l1) as f32];
        out.push(Fragment { pixel: pixel as u32, triangle, weights });
    }
    out
}
