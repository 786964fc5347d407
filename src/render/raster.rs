//! Z-buffered rasterisation of triangle meshes through a pinhole camera: per pixel the nearest
//! surface's depth, the label of the mesh it belongs to and the triangle. The synthetic scenes
//! render their truth with it, the overlay export its bodies and the depth term its fragments.
//!
//! Conventions: camera frame OpenCV (x right, y down, z forward), metres; pixel (i, j) has its
//! centre at (i + 0.5, j + 0.5) and the intrinsics are for the raster's own size (scale them for a
//! working resolution). Depth is the camera z, interpolated perspective-correctly (1/z is linear
//! in screen space). Triangles with a vertex closer than `NEAR_M` are skipped rather than clipped:
//! nothing in mocap's scenes comes that close to the camera.

use glam::DVec3;

use super::pixels::centres;
use crate::video::Intrinsics;

pub const NEAR_M: f64 = 0.05;
/// The label of pixels no mesh covers.
pub const NO_LABEL: u16 = 0;

/// One mesh to draw: camera-frame vertices, triangles, and the label its pixels get.
pub struct Mesh<'a> {
    pub vertices: &'a [DVec3],
    pub faces: &'a [[u32; 3]],
    pub label: u16,
}

/// The rendered buffers, row-major [height, width], of the image or of a window of it whose
/// top-left pixel is (`x0`, `y0`).
#[derive(Debug, Clone)]
pub struct Raster {
    pub x0: usize,
    pub y0: usize,
    pub width: usize,
    pub height: usize,
    /// Camera z of the nearest surface, metres; +∞ where nothing was drawn.
    pub depth: Vec<f64>,
    pub label: Vec<u16>,
    /// Index of the covering triangle within its mesh (`u32::MAX` where nothing was drawn).
    pub triangle: Vec<u32>,
}

impl Raster {
    pub fn new(width: usize, height: usize) -> Self {
        Self::window(0, 0, width, height)
    }

    /// The `width` × `height` pixels of an image from (`x0`, `y0`) on: each pixel gets what it
    /// gets in the whole image's raster, bit for bit.
    pub fn window(x0: usize, y0: usize, width: usize, height: usize) -> Self {
        let n = width * height;
        Self {
            x0,
            y0,
            width,
            height,
            depth: vec![f64::INFINITY; n],
            label: vec![NO_LABEL; n],
            triangle: vec![u32::MAX; n],
        }
    }

    /// Draws meshes into the buffers, keeping the nearest surface per pixel.
    pub fn draw(&mut self, camera: &Intrinsics, meshes: &[Mesh<'_>]) {
        for mesh in meshes {
            let projected: Vec<Option<(f64, f64, f64)>> = mesh
                .vertices
                .iter()
                .map(|p| {
                    (p.z > NEAR_M)
                        .then(|| (camera.fx * p.x / p.z + camera.cx, camera.fy * p.y / p.z + camera.cy, p.z))
                })
                .collect();
            for (t, face) in mesh.faces.iter().enumerate() {
                let [Some(a), Some(b), Some(c)] = face.map(|i| projected[i as usize]) else {
                    continue;
                };
                self.triangle(a, b, c, mesh.label, t as u32);
            }
        }
    }

    fn triangle(&mut self, a: (f64, f64, f64), b: (f64, f64, f64), c: (f64, f64, f64), label: u16, id: u32) {
        // Most of a body's triangles are under a pixel across and hold no pixel centre: that is
        // decided first, before their area.
        let xs = centres(a.0.min(b.0).min(c.0), a.0.max(b.0).max(c.0), self.x0, self.width);
        if xs.is_empty() {
            return;
        }
        let ys = centres(a.1.min(b.1).min(c.1), a.1.max(b.1).max(c.1), self.y0, self.height);
        if ys.is_empty() {
            return;
        }
        let area = (b.0 - a.0) * (c.1 - a.1) - (c.0 - a.0) * (b.1 - a.1);
        if area.abs() < 1e-12 {
            return;
        }
        let (inv_a, inv_b, inv_c) = (1.0 / a.2, 1.0 / b.2, 1.0 / c.2);
        for py in ys {
            let y = (self.y0 + py) as f64 + 0.5;
            for px in xs.clone() {
                let x = (self.x0 + px) as f64 + 0.5;
                // Barycentric weights (sign-independent of the winding: both sides are drawn).
                let l0 = ((b.0 - x) * (c.1 - y) - (c.0 - x) * (b.1 - y)) / area;
                let l1 = ((c.0 - x) * (a.1 - y) - (a.0 - x) * (c.1 - y)) / area;
                let l2 = 1.0 - l0 - l1;
                if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                    continue;
                }
                let z = 1.0 / (l0 * inv_a + l1 * inv_b + l2 * inv_c);
                let i = py * self.width + px;
                if z < self.depth[i] {
                    self.depth[i] = z;
                    self.label[i] = label;
                    self.triangle[i] = id;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plane_renders_its_exact_depth_and_nearer_meshes_win() {
        let camera = Intrinsics { fx: 50.0, fy: 50.0, cx: 32.0, cy: 24.0 };
        // A wall at z = 4 filling the view, and a small square at z = 2 in front of it.
        let wall = [
            DVec3::new(-10.0, -10.0, 4.0),
            DVec3::new(10.0, -10.0, 4.0),
            DVec3::new(10.0, 10.0, 4.0),
            DVec3::new(-10.0, 10.0, 4.0),
        ];
        let square = [
            DVec3::new(-0.2, -0.2, 2.0),
            DVec3::new(0.2, -0.2, 2.0),
            DVec3::new(0.2, 0.2, 2.0),
            DVec3::new(-0.2, 0.2, 2.0),
        ];
        let faces = [[0, 1, 2], [0, 2, 3]];
        let mut raster = Raster::new(64, 48);
        raster.draw(
            &camera,
            &[
                Mesh { vertices: &wall, faces: &faces, label: 1 },
                Mesh { vertices: &square, faces: &faces, label: 2 },
            ],
        );
        assert!(raster.depth.iter().all(|&z| z.is_finite()));
        // The square spans ±0.2·50/2 = ±5 px around the centre.
        let at = |x: usize, y: usize| (raster.depth[y * 64 + x], raster.label[y * 64 + x]);
        assert_eq!(at(32, 24), (2.0, 2));
        assert_eq!(at(0, 0), (4.0, 1));
        assert_eq!(at(37, 24).1, 1, "just outside the square");
        assert_eq!(at(36, 24).1, 2, "just inside");
        let covered = raster.label.iter().filter(|&&l| l == 2).count();
        assert_eq!(covered, 100, "a 10 x 10 px square");
    }

    #[test]
    fn depth_is_perspective_correct_on_a_slanted_plane() {
        let camera = Intrinsics { fx: 40.0, fy: 40.0, cx: 20.0, cy: 20.0 };
        // The floor-like plane y = 1 (below the camera), from z = 1 to z = 20.
        let plane = [
            DVec3::new(-20.0, 1.0, 1.0),
            DVec3::new(20.0, 1.0, 1.0),
            DVec3::new(20.0, 1.0, 20.0),
            DVec3::new(-20.0, 1.0, 20.0),
        ];
        let mut raster = Raster::new(40, 40);
        raster.draw(&camera, &[Mesh { vertices: &plane, faces: &[[0, 1, 2], [0, 2, 3]], label: 1 }]);
        for py in 21..40 {
            let v = py as f64 + 0.5;
            // A ray through row v meets y = 1 at z = fy / (v − cy).
            let expected = 40.0 / (v - 20.0);
            if expected < 20.0 {
                let z = raster.depth[py * 40 + 20];
                assert!((z - expected).abs() < 1e-9 * expected, "row {py}: {z} vs {expected}");
            }
        }
    }
}
