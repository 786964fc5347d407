//! Per-pixel fragments of one body: the z-buffer raster ([`super::raster`]) of a camera-frame mesh,
//! kept where a mask allows, each covered pixel with its triangle and the pixel centre's
//! barycentric weights in the projected triangle. The depth term blends its vertices' depths with
//! these weights and holds the fragments between rasterisations while the vertices move.

use glam::DVec3;

use super::pixels::centres;
use super::raster::{Mesh, NEAR_M, Raster};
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
    let project = |p: DVec3| (k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy);
    // Only the window of the body's projected box is drawn: the raster there is the whole
    // grid's, pixel for pixel, and the rest of the grid is empty.
    let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
    for &p in vertices.iter().filter(|p| p.z > NEAR_M) {
        let (x, y) = project(p);
        lo = (lo.0.min(x), lo.1.min(y));
        hi = (hi.0.max(x), hi.1.max(y));
    }
    let (xs, ys) = (centres(lo.0, hi.0, 0, width), centres(lo.1, hi.1, 0, height));
    let mut out = Vec::new();
    if xs.is_empty() || ys.is_empty() {
        return out;
    }
    let mut raster = Raster::window(xs.start, ys.start, xs.len(), ys.len());
    raster.draw(k, &[Mesh { vertices, faces, label: 1 }]);
    for (wy, py) in ys.enumerate() {
        for (wx, px) in xs.clone().enumerate() {
            let pixel = py * width + px;
            let slot = wy * raster.width + wx;
            if raster.label[slot] == 0 || !mask.get(pixel).copied().unwrap_or(false) {
                continue;
            }
            let triangle = raster.triangle[slot];
            let [a, b, c] = faces[triangle as usize].map(|i| project(vertices[i as usize]));
            let (x, y) = (px as f64 + 0.5, py as f64 + 0.5);
            let area = (b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1);
            let l0 = ((b.0 - x) * (c.1 - y) - (c.0 - x) * (b.1 - y)) / area;
            let l1 = ((c.0 - x) * (a.1 - y) - (a.0 - x) * (c.1 - y)) / area;
            let weights = [l0 as f32, l1 as f32, (1.0 - l0 - l1) as f32];
            out.push(Fragment { pixel: pixel as u32, triangle, weights });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::test_meshes::posed_render_mesh;

    /// The fragments as the whole grid's raster gives them, pixel by pixel.
    fn whole_grid(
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
            out.push(Fragment {
                pixel: pixel as u32,
                triangle,
                weights: [l0 as f32, l1 as f32, (1.0 - l0 - l1) as f32],
            });
        }
        out
    }

    #[test]
    fn the_bodys_window_gives_the_whole_grids_fragments_bit_for_bit() {
        let (vertices, faces, mask) = posed_render_mesh();
        let (w, h) = (160, 90);
        let bits = |f: &[Fragment]| -> Vec<(u32, u32, [u32; 3])> {
            f.iter().map(|f| (f.pixel, f.triangle, f.weights.map(f32::to_bits))).collect()
        };
        let everywhere = vec![true; w * h];
        for (dx, dz) in [(0.0, 0.0), (-0.9, 0.0), (1.1, -1.0), (4.0, 0.0), (-4.2, 0.0)] {
            // Placed about the grid, and across its right and left edges.
            let placed: Vec<DVec3> = vertices.iter().map(|&v| v + DVec3::new(dx, 0.0, dz)).collect();
            let k = Intrinsics { fx: 78.0, fy: 78.0, cx: 80.0, cy: 45.0 };
            for mask in [&mask, &everywhere] {
                let window = fragments(&placed, &faces, &k, w, h, mask);
                assert_eq!(
                    bits(&window),
                    bits(&whole_grid(&placed, &faces, &k, w, h, mask)),
                    "at {dx} m, {dz} m"
                );
            }
            let seen = fragments(&placed, &faces, &k, w, h, &everywhere).len();
            let across_an_edge = dx.abs() > 3.0;
            assert!(
                seen > 20 && (seen < 120 || !across_an_edge),
                "{seen} fragments of the body in view at {dx} m"
            );
        }
        let behind: Vec<DVec3> = vertices.iter().map(|&v| v - DVec3::new(0.0, 0.0, 10.0)).collect();
        let k = Intrinsics { fx: 78.0, fy: 78.0, cx: 80.0, cy: 45.0 };
        assert!(fragments(&behind, &faces, &k, w, h, &everywhere).is_empty(), "nothing behind the camera");
    }
}
