//! The soft silhouette of a mesh: α(p) = S(δ(p) · d(p)² / σ), S the logistic sigmoid, where d(p)
//! is the distance in pixels from the pixel centre to the outline of the union of the body's
//! projected triangles ([`super::outline`], [`super::distance`]) and δ = +1 inside that union, −1
//! outside; σ in px² of the grid.
//!
//! This is SoftRas's per-triangle D = S(δ d² / σ) applied to the silhouette polygon as one shape
//! instead of to each triangle: for a single triangle the two are the same. SoftRas's aggregate
//! α = 1 − Π_k (1 − D_k) over every triangle depends on how finely the body is meshed: outside the
//! outline hundreds of small triangles each add a little coverage and inside it every triangle
//! edge is a dip. On the open body (26 692 triangles) at 1/8 resolution with σ = 1 px² its α > ½
//! region is ~2 px fatter all round than the body (IoU 0.39 with the hard silhouette; 0.44 on a
//! 2 600-triangle decimation), which a fit would pay for by shrinking the person or pushing them
//! away. The outline's own distance has neither problem: α = ½ exactly on the hard silhouette's
//! boundary whatever the mesh.
//!
//! Beyond d² = 9σ the sigmoid is cut off (α exactly 0 or 1, no gradient) and rescaled,
//! α = (S − S(−9)) / (1 − 2 S(−9)), so that the value stays continuous at the cut; the outline's
//! window and its distance band reach that far and no further.

use glam::DVec3;

use super::edges::MeshEdges;
use super::outline::Outline;
use crate::video::Intrinsics;

/// The sigmoid is cut off at |d²/σ| = CUTOFF: S(−9) ≈ 1.2e-4.
pub(super) const CUTOFF: f64 = 9.0;

/// The cut-off, rescaled sigmoid of x = δ d²/σ and its derivative.
pub(crate) fn soft(x: f64) -> (f64, f64) {
    let floor = 1.0 / (1.0 + CUTOFF.exp());
    let scale = 1.0 / (1.0 - 2.0 * floor);
    if x <= -CUTOFF {
        return (0.0, 0.0);
    }
    if x >= CUTOFF {
        return (1.0, 0.0);
    }
    let s = 1.0 / (1.0 + (-x).exp());
    ((s - floor) * scale, s * (1.0 - s) * scale)
}

/// The soft silhouette α of a mesh on the `width` × `height` grid of `k`, row-major, in [0, 1].
pub fn alpha(
    vertices: &[DVec3],
    mesh: &MeshEdges,
    k: &Intrinsics,
    width: usize,
    height: usize,
    sigma_px2: f64,
) -> Vec<f64> {
    let outline = Outline::new(vertices, mesh, k, width, height, sigma_px2, None);
    let mut out = vec![0.0; width * height];
    for wy in 0..outline.h {
        for wx in 0..outline.w {
            let slot = wy * outline.w + wx;
            let inside = outline.covered[slot];
            let d2 = outline.nearest_d2[slot];
            let value = if d2.is_finite() {
                soft(if inside { d2 } else { -d2 } / sigma_px2).0
            } else if inside {
                1.0
            } else {
                0.0
            };
            out[(outline.y0 + wy) * width + outline.x0 + wx] = value;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::test_meshes::{SQUARE, hard, posed_open_body, square};

    #[test]
    fn a_flat_square_is_covered_inside_and_empty_outside() {
        // 80 px per metre at z = 2: the square spans x ∈ [28, 68], y ∈ [16, 56], on pixel borders.
        let (w, h) = (96, 72);
        let k = Intrinsics { fx: 80.0, fy: 80.0, cx: 48.0, cy: 36.0 };
        let vertices = square(0.0, 0.0, 1.0);
        let mesh = MeshEdges::new(&SQUARE);
        let a = alpha(&vertices, &mesh, &k, w, h, 1.0);
        for y in 0..h {
            for x in 0..w {
                // Signed distance of the pixel centre to the square's outline, px (> 0 inside).
                let (cx, cy) = (x as f64 + 0.5, y as f64 + 0.5);
                let inside = (cx - 28.0).min(68.0 - cx).min(cy - 16.0).min(56.0 - cy);
                let value = a[y * w + x];
                if inside > 3.0 {
                    // Including along the diagonal, where SoftRas would dip to 0.75.
                    assert_eq!(value, 1.0, "({x}, {y})");
                } else if inside < -3.0 * 2f64.sqrt() {
                    assert_eq!(value, 0.0, "({x}, {y})");
                } else if inside == 0.5 {
                    assert!((value - soft(0.25).0).abs() < 1e-12, "({x}, {y}): {value}");
                } else if inside == -0.5 && (20.0..52.0).contains(&cy) {
                    assert!((value - soft(-0.25).0).abs() < 1e-12, "({x}, {y}): {value}");
                }
            }
        }
    }

    #[test]
    fn the_silhouette_does_not_depend_on_how_finely_it_is_meshed() {
        // The square of the test above as 2 triangles and as 2 · 12² (a 13 × 13 vertex lattice).
        let (w, h) = (96, 72);
        let k = Intrinsics { fx: 80.0, fy: 80.0, cx: 48.3, cy: 36.1 };
        let coarse = square(0.0, 0.0, 1.0);
        let n = 12;
        let fine: Vec<DVec3> = (0..=n)
            .flat_map(|j| {
                (0..=n).map(move |i| DVec3::new(i as f64 / n as f64 - 0.5, j as f64 / n as f64 - 0.5, 2.0))
            })
            .collect();
        let at = |i: u32, j: u32| j * (n + 1) + i;
        let faces: Vec<[u32; 3]> = (0..n)
            .flat_map(|j| {
                (0..n).flat_map(move |i| {
                    [[at(i, j), at(i + 1, j), at(i + 1, j + 1)], [at(i, j), at(i + 1, j + 1), at(i, j + 1)]]
                })
            })
            .collect();
        let a = alpha(&coarse, &MeshEdges::new(&SQUARE), &k, w, h, 1.0);
        let b = alpha(&fine, &MeshEdges::new(&faces), &k, w, h, 1.0);
        let worst = a.iter().zip(&b).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-12, "{worst}");
        assert!(a.iter().any(|&v| v > 0.1 && v < 0.9));
    }

    #[test]
    fn the_open_body_agrees_with_its_hard_raster() {
        let (vertices, faces, k) = posed_open_body();
        let (w, h) = (160, 90);
        let mesh = MeshEdges::new(&faces);
        let covered = hard(&vertices, &faces, &k, w, h);
        let a = alpha(&vertices, &mesh, &k, w, h, 1.0);
        let both = covered.iter().zip(&a).filter(|&(&c, &a)| c && a > 0.5).count();
        let either = covered.iter().zip(&a).filter(|&(&c, &a)| c || a > 0.5).count();
        assert!(both > 100, "{both} pixels");
        let iou = both as f64 / either as f64;
        assert!(iou > 0.9, "IoU {iou}");
    }
}
