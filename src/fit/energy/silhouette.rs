//! E_silhouette = λ / N · Σ_{pixels p not excluded} (α(p) − Ω(p))²: for one person in one frame,
//! their soft rendered silhouette α against their observed mask Ω on the working grid.
//!
//! α is the soft silhouette of [`crate::render::soft_silhouette`] (the sigmoid of the signed
//! squared distance to the mesh's outline, not SoftRas's per-triangle aggregate: see there why),
//! drawn from the outline ([`crate::render::outline`]) and its distance band
//! ([`crate::render::distance`]).
//!
//! **Units and σ.** Pixels of the working grid; σ (`sigma_px2`) in px², default
//! [`DEFAULT_SIGMA_PX2`] = 1: α goes from 0.27 to 0.73 across the outline ±1 px, so the term has a
//! gradient a few pixels either side of it. The reference uses pytorch3d's default σ = 1e-4 in
//! squared NDC units (NDC ±1 over the shorter side), which at 1/8 resolution is 0.2 px², and
//! aggregates only the 4 nearest faces within a 0.2-px blur radius: a nearly hard silhouette with
//! almost no gradient.
//!
//! **Occlusion.** The caller decides which pixels are `excluded`: as in the reference, people are
//! ordered by their current camera depth and each person's term ignores the pixels of nearer
//! people's *observed* masks. `normaliser` is N = (count of not-excluded pixels) + 1, as the
//! reference's Σ(1 − acc) + 1, i.e. nearly the whole grid.
//!
//! **Gradient.** From each pixel's dE/d(d²) through the nearest outline feature's vertices
//! ([`crate::render::distance`]) and the pinhole projection u = fx·x/z + cx, v = fy·y/z + cy. The
//! term is continuous in the vertices (α = ½ on both sides of the outline) and differentiable
//! except where two features are equally near.
//!
//! **Cost.** That of the outline ([`crate::render::outline`]), about 0.16 µs per triangle on the
//! project's 2-core Xeon for the fit's 8-cm render mesh 35 px tall (see the ignored `timing`
//! test), so the fit wants a decimated render mesh, not the full body. With a hard mask the energy
//! places the outline only to within the mask's pixel.

use glam::{DVec2, DVec3};

use super::{FrameAt, FrameGradient, PersonFrameTerm, Scope, Term};
use crate::render::edges::MeshEdges;
use crate::render::outline::{Outline, RimHints};
use crate::render::soft_silhouette::soft;
use crate::video::Intrinsics;

/// The default softness σ, px² (see the module documentation).
pub const DEFAULT_SIGMA_PX2: f64 = 1.0;

/// E_silhouette for one person in one frame; adds dE/dV into `d_vertices`.
///
/// `vertices`: \[V\] camera-frame positions, metres; `mesh`: their triangles' edge table; `k`: the
/// intrinsics of the `width` × `height` working grid; `target`: the person's observed mask and
/// `excluded`: pixels the term ignores (nearer people's masks), both [height, width] row-major;
/// `normaliser`: N, the count of not-excluded pixels + 1; `sigma_px2`: σ, px²
/// ([`DEFAULT_SIGMA_PX2`]); `weight`: λ; `hints`: for a body drawn again and again (a fit's
/// iterations), its [`RimHints`] from its last outline (they speed the outline up and do not
/// change it).
///
/// # Panics
/// If `target` or `excluded` is shorter than `width × height`, or `d_vertices` than `vertices`
/// (the caller sizes them; nothing here comes from user input).
#[allow(clippy::too_many_arguments)]
pub fn energy(
    vertices: &[DVec3],
    mesh: &MeshEdges,
    k: &Intrinsics,
    width: usize,
    height: usize,
    target: &[bool],
    excluded: &[bool],
    normaliser: f64,
    sigma_px2: f64,
    weight: f64,
    hints: Option<&RimHints>,
    d_vertices: &mut [DVec3],
) -> f64 {
    let n = width * height;
    let (target, excluded) = (&target[..n], &excluded[..n]);
    let outline = Outline::new(vertices, mesh, k, width, height, sigma_px2, hints);
    // Outside the window α = 0: each not-excluded mask pixel costs 1. Count the whole grid, then
    // take the window's back out as it is visited.
    // Counted as a sum of 0s and 1s, which the compiler vectorises (a filtered count it does not).
    let mut sum = target.iter().zip(excluded).map(|(&t, &x)| usize::from(t & !x)).sum::<usize>() as f64;
    let scale = weight / normaliser;
    let mut add = |i: u32, g: DVec2| {
        let p = vertices[i as usize];
        let iz = 1.0 / p.z;
        let (gu, gv) = (g.x * k.fx * iz, g.y * k.fy * iz);
        d_vertices[i as usize] += DVec3::new(gu, gv, -(gu * p.x + gv * p.y) * iz);
    };
    for wy in 0..outline.h {
        let row = (outline.y0 + wy) * width + outline.x0;
        for wx in 0..outline.w {
            let pixel = row + wx;
            if excluded[pixel] {
                continue;
            }
            let t = if target[pixel] { 1.0 } else { 0.0 };
            sum -= t;
            let slot = wy * outline.w + wx;
            let inside = outline.covered[slot];
            let d2 = outline.nearest_d2[slot];
            if !d2.is_finite() {
                let a = if inside { 1.0 } else { 0.0 };
                sum += (a - t) * (a - t);
                continue;
            }
            let sign = if inside { 1.0 } else { -1.0 };
            let (a, da) = soft(sign * d2 / sigma_px2);
            sum += (a - t) * (a - t);
            let g2 = scale * 2.0 * (a - t) * da * sign / sigma_px2;
            if g2 != 0.0 {
                let p = DVec2::new((outline.x0 + wx) as f64 + 0.5, (outline.y0 + wy) as f64 + 0.5);
                let piece = outline.pieces[outline.nearest[slot] as usize];
                outline.backward(p, &piece, g2, &mut add);
            }
        }
    }
    scale * sum
}

/// The term in the fit's registry: every `silhouette_frame_stride`-th video frame, people whose
/// mask covers enough of the working grid, the masks of nearer people excluded.
pub struct Silhouette;

impl Term for Silhouette {
    fn name(&self) -> &'static str {
        "silhouette"
    }
    fn default_weight(&self) -> f64 {
        0.1
    }
    fn scope(&self) -> Scope<'_> {
        Scope::PersonFrame(self)
    }
    fn deviations(&self) -> &'static [&'static str] {
        &[
            "the soft silhouette is a sigmoid of the distance to the outline of the union of triangles (not SoftRas' product over faces), edges about a pixel wide, drawn from a coarser mesh on every third frame with its weight tripled",
        ]
    }
}

impl PersonFrameTerm for Silhouette {
    fn add(&self, at: &FrameAt<'_>, weight: f64, value: &mut f64, grad: &mut FrameGradient<'_>) {
        let problem = at.problem;
        let config = problem.config;
        let (Some(kg), Some((gw, gh))) = (&problem.k_grid, problem.grid) else {
            return;
        };
        let stride = config.silhouette_frame_stride.max(1);
        let Some(target) = &problem.people[at.person].silhouettes[at.index] else {
            return;
        };
        if !at.frame.is_multiple_of(stride)
            || (target.count() as f64) < config.silhouette_min_area * (gw * gh) as f64
        {
            return;
        }
        let excluded = problem.nearer_masks(at.x, at.person, at.index, gw * gh);
        let normaliser = excluded.iter().map(|&e| usize::from(!e)).sum::<usize>() as f64 + 1.0;
        *value += energy(
            &at.body.vertices,
            &problem.subset.outline,
            kg,
            gw,
            gh,
            &target.to_bools(),
            &excluded,
            normaliser,
            config.silhouette_sigma_px2,
            weight * stride as f64,
            Some(&problem.people[at.person].outline_hints[at.index]),
            grad.vertices,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::distance::{Feature, distance};
    use crate::render::outline::End;
    use crate::render::test_meshes::{SQUARE, clustered, hard, posed_open_body, posed_render_mesh, square};

    fn grid(w: usize, h: usize, f: impl Fn(usize, usize) -> bool) -> Vec<bool> {
        (0..w * h).map(|i| f(i % w, i / w)).collect()
    }

    /// A few tilted triangles at different depths: two sharing an edge (an interior edge), one
    /// folded back over its neighbour (a rim), one crossing the others.
    fn small_mesh() -> (Vec<DVec3>, Vec<[u32; 3]>) {
        let vertices = vec![
            DVec3::new(-0.40, -0.30, 2.0),
            DVec3::new(0.35, -0.35, 2.3),
            DVec3::new(0.05, 0.40, 2.1),
            DVec3::new(0.50, 0.30, 2.6),
            DVec3::new(-0.10, -0.50, 1.7),
            DVec3::new(0.20, 0.05, 1.6),
            DVec3::new(-0.55, 0.25, 1.9),
            DVec3::new(0.15, -0.10, 2.2),
        ];
        let faces = vec![[0, 1, 2], [1, 3, 2], [4, 5, 6], [2, 3, 7]];
        (vertices, faces)
    }

    #[test]
    fn gradient_matches_central_differences() {
        let (vertices, faces) = small_mesh();
        let mesh = MeshEdges::new(&faces);
        let k = Intrinsics { fx: 30.0, fy: 31.0, cx: 16.2, cy: 12.4 };
        let (w, h) = (32, 24);
        let target = grid(w, h, |x, y| (x as f64 - 14.0).hypot(y as f64 - 13.0) < 6.5);
        let excluded = grid(w, h, |x, y| (20..24).contains(&x) && y < 12);
        let norm = excluded.iter().filter(|&&x| !x).count() as f64 + 1.0;
        let value = |v: &[DVec3], d: &mut [DVec3]| {
            energy(v, &mesh, &k, w, h, &target, &excluded, norm, 1.3, 0.1, None, d)
        };
        let mut grad = vec![DVec3::ZERO; vertices.len()];
        let e = value(&vertices, &mut grad);
        assert!(e > 0.0);
        // The gradient goes through every kind of feature: edge interiors, vertices, crossings.
        let outline = Outline::new(&vertices, &mesh, &k, w, h, 1.3, None);
        let mut kinds = [0; 3];
        for (slot, &d2) in outline.nearest_d2.iter().enumerate() {
            if d2.is_finite() {
                let p = DVec2::new(
                    (outline.x0 + slot % outline.w) as f64 + 0.5,
                    (outline.y0 + slot / outline.w) as f64 + 0.5,
                );
                let piece = outline.pieces[outline.nearest[slot] as usize];
                let (a, b) = (outline.vertex(piece.a), outline.vertex(piece.b));
                kinds[match distance(p, a, b, piece.t0, piece.t1).1 {
                    Feature::Interior => 0,
                    Feature::Start => usize::from(matches!(piece.end0, End::Crossing(..))) + 1,
                    Feature::End => usize::from(matches!(piece.end1, End::Crossing(..))) + 1,
                }] += 1;
            }
        }
        assert!(kinds.iter().all(|&n| n > 5), "pixels nearest to an edge, vertex, crossing: {kinds:?}");
        let hstep = 1e-6;
        for i in 0..vertices.len() {
            for c in 0..3 {
                let (mut p, mut m) = (vertices.clone(), vertices.clone());
                p[i][c] += hstep;
                m[i][c] -= hstep;
                let mut scratch = vec![DVec3::ZERO; vertices.len()];
                let numeric = (value(&p, &mut scratch) - value(&m, &mut scratch)) / (2.0 * hstep);
                let analytic = grad[i][c];
                assert!(
                    (analytic - numeric).abs() < 1e-9 + 1e-5 * numeric.abs(),
                    "vertex {i} axis {c}: {analytic} vs {numeric}"
                );
            }
        }
    }

    #[test]
    fn a_flat_square_costs_its_soft_band_against_its_own_mask() {
        // 80 px per metre at z = 2: the square spans x ∈ [28, 68], y ∈ [16, 56], on pixel borders.
        let (w, h) = (96, 72);
        let k = Intrinsics { fx: 80.0, fy: 80.0, cx: 48.0, cy: 36.0 };
        let vertices = square(0.0, 0.0, 1.0);
        let mesh = MeshEdges::new(&SQUARE);
        // Against its own hard rasterisation only the soft band costs; against the same mask
        // three pixels to the side the mismatched strips cost far more.
        let own = hard(&vertices, &SQUARE, &k, w, h);
        let shifted = hard(&square(3.0 / 80.0 * 2.0, 0.0, 1.0), &SQUARE, &k, w, h);
        let none = vec![false; w * h];
        let norm = (w * h) as f64 + 1.0;
        let e = |target: &[bool]| {
            let mut d = vec![DVec3::ZERO; 4];
            energy(&vertices, &mesh, &k, w, h, target, &none, norm, 1.0, 1.0, None, &mut d) * norm
        };
        let (e_own, e_shifted) = (e(&own), e(&shifted));
        // Per pixel of outline: 2 · ((1 − S(¼))² + (1 − S(9/4))² + …) ≈ 0.40 px.
        assert!(e_own > 0.3 * 160.0 && e_own < 0.45 * 160.0, "{e_own}");
        assert!(e_own < 0.4 * e_shifted, "{e_own} vs {e_shifted}");
    }

    #[test]
    fn gradient_descent_brings_a_square_onto_its_mask() {
        let (w, h) = (64, 48);
        let k = Intrinsics { fx: 80.0, fy: 80.0, cx: 32.0, cy: 24.0 };
        let mesh = MeshEdges::new(&SQUARE);
        let target = hard(&square(0.0, 0.0, 0.5), &SQUARE, &k, w, h);
        let none = vec![false; w * h];
        let norm = (w * h) as f64 + 1.0;
        // Start 3 px right and 2 px up (one pixel is 2.5 cm at z = 2); move the translation only.
        let px = 2.0 / 80.0;
        let mut offset = DVec3::new(3.0 * px, -2.0 * px, 0.0);
        let value = |o: DVec3, d: &mut [DVec3]| {
            energy(&square(o.x, o.y, 0.5), &mesh, &k, w, h, &target, &none, norm, 1.0, 0.1, None, d)
        };
        let e0 = value(offset, &mut [DVec3::ZERO; 4]);
        let mut step = 0.25 * px;
        for _ in 0..80 {
            let mut d = [DVec3::ZERO; 4];
            value(offset, &mut d);
            let g: DVec3 = d.iter().sum();
            let g = DVec3::new(g.x, g.y, 0.0);
            offset -= step * g / g.length();
            step *= 0.96;
        }
        let e1 = value(offset, &mut [DVec3::ZERO; 4]);
        // A hard mask places an outline only to within its pixel: inside one the energy is nearly
        // flat (2 % lower where the outline runs through pixel centres, where S(d²) is flattest).
        assert!(offset.x.abs() < 0.55 * px && offset.y.abs() < 0.55 * px, "still {} px off", offset / px);
        assert!(e1 < 0.5 * e0, "{e1} vs {e0}");
    }

    #[test]
    fn excluded_pixels_change_nothing_under_the_mesh() {
        let (w, h) = (64, 48);
        let k = Intrinsics { fx: 80.0, fy: 80.0, cx: 32.0, cy: 24.0 };
        // A square on the left, and a small triangle on the right under an excluded block.
        let mut vertices = square(-0.3, 0.0, 0.4);
        vertices.extend([
            DVec3::new(0.40, -0.10, 2.0),
            DVec3::new(0.55, -0.05, 2.2),
            DVec3::new(0.45, 0.10, 1.9),
        ]);
        let with = MeshEdges::new(&[[0, 1, 2], [0, 2, 3], [4, 5, 6]]);
        let without = MeshEdges::new(&SQUARE);
        let excluded = grid(w, h, |x, _| x >= 40);
        let norm = excluded.iter().filter(|&&x| !x).count() as f64 + 1.0;
        let target = grid(w, h, |x, y| (x + y) % 3 != 0);
        let mut other = target.clone();
        for (t, &x) in other.iter_mut().zip(&excluded) {
            if x {
                *t = !*t;
            }
        }
        let run = |mesh: &MeshEdges, target: &[bool]| {
            let mut d = vec![DVec3::ZERO; 7];
            let e = energy(&vertices, mesh, &k, w, h, target, &excluded, norm, 1.0, 0.1, None, &mut d);
            (e, d)
        };
        let (e, d) = run(&with, &target);
        assert!(e > 0.0 && d[..4].iter().any(|g| g.length() > 0.0));
        assert_eq!(run(&without, &target), (e, d.clone()));
        assert_eq!(run(&with, &other), (e, d.clone()));
        assert!(d[4..].iter().all(|&g| g == DVec3::ZERO));
    }

    #[test]
    fn gradient_matches_central_differences_on_a_coarse_body() {
        // A clustered open body (non-manifold edges, open edges, folds), 200 px tall so that the
        // run is quick, against a mask one pixel up: the largest gradient entries.
        let (vertices, faces, _) = posed_open_body();
        let (vertices, faces) = clustered(&vertices, &faces, 0.08);
        let mesh = MeshEdges::new(&faces);
        let k = Intrinsics { fx: 160.0, fy: 160.0, cx: 40.0, cy: 60.0 };
        let (w, h) = (80, 120);
        let covered = hard(&vertices, &faces, &k, w, h);
        let target: Vec<bool> = (0..w * h).map(|i| i + w < w * h && covered[i + w]).collect();
        let none = vec![false; w * h];
        let value =
            |v: &[DVec3], d: &mut [DVec3]| energy(v, &mesh, &k, w, h, &target, &none, 1e3, 1.0, 1.0, None, d);
        let mut grad = vec![DVec3::ZERO; vertices.len()];
        value(&vertices, &mut grad);
        let mut entries: Vec<(usize, usize)> =
            (0..vertices.len()).flat_map(|i| (0..3).map(move |c| (i, c))).collect();
        entries.sort_by(|&(i, c), &(j, d)| grad[j][d].abs().total_cmp(&grad[i][c].abs()));
        let hstep = 1e-6;
        let mut scratch = vec![DVec3::ZERO; vertices.len()];
        for &(i, c) in &entries[..40] {
            let (mut p, mut m) = (vertices.clone(), vertices.clone());
            p[i][c] += hstep;
            m[i][c] -= hstep;
            let numeric = (value(&p, &mut scratch) - value(&m, &mut scratch)) / (2.0 * hstep);
            let analytic = grad[i][c];
            assert!(
                (analytic - numeric).abs() < 1e-9 + 1e-5 * numeric.abs(),
                "vertex {i} axis {c}: {analytic} vs {numeric}"
            );
        }
    }

    #[test]
    fn the_open_body_against_its_raster_one_pixel_left_is_pulled_left() {
        let (vertices, faces, k) = posed_open_body();
        let (w, h) = (160, 90);
        let mesh = MeshEdges::new(&faces);
        let covered = hard(&vertices, &faces, &k, w, h);
        // Against the mask one pixel to the left: a finite energy, a finite and non-zero gradient.
        let target: Vec<bool> = (0..w * h).map(|i| i % w + 1 < w && covered[i + 1]).collect();
        let none = vec![false; w * h];
        let mut d = vec![DVec3::ZERO; vertices.len()];
        let e =
            energy(&vertices, &mesh, &k, w, h, &target, &none, (w * h) as f64 + 1.0, 1.0, 0.1, None, &mut d);
        assert!(e.is_finite() && e > 0.0, "{e}");
        assert!(d.iter().all(|g| g.is_finite()));
        // The body is too far right: the gradient moves it left (−x).
        let g: DVec3 = d.iter().sum();
        assert!(g.x > 0.0 && g.x.abs() > 3.0 * g.y.abs(), "{g}");
    }

    /// Microseconds per call on the fit's render mesh (see `posed_render_mesh`), the open body and
    /// a ~2 200-triangle clustering of it (160 × 90, f = 78 px, 4 m).
    /// `cargo test --release --lib silhouette::tests::timing -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn timing() {
        let (vertices, faces, k) = posed_open_body();
        let (w, h) = (160, 90);
        let coarse = clustered(&vertices, &faces, 0.04);
        let (render_vertices, render_faces, render_target) = posed_render_mesh();
        for (name, (vertices, faces)) in [
            ("render mesh", (render_vertices, render_faces)),
            ("open body", (vertices, faces)),
            ("clustered", coarse),
        ] {
            let mesh = MeshEdges::new(&faces);
            let covered = hard(&vertices, &faces, &k, w, h);
            let target: Vec<bool> = if name == "render mesh" {
                render_target.clone()
            } else {
                (0..w * h).map(|i| i % w + 1 < w && covered[i + 1]).collect()
            };
            let none = vec![false; w * h];
            let outline = Outline::new(&vertices, &mesh, &k, w, h, DEFAULT_SIGMA_PX2, None);
            let band = outline.nearest_d2.iter().filter(|d| d.is_finite()).count();
            let mut d = vec![DVec3::ZERO; vertices.len()];
            let mut e = 0.0;
            // Per-call times; the median and the fastest decile resist other work on the machine.
            let mut times: Vec<f64> = (0..if name == "render mesh" { 3000 } else { 300 })
                .map(|_| {
                    let start = std::time::Instant::now();
                    e = energy(
                        &vertices,
                        &mesh,
                        &k,
                        w,
                        h,
                        &target,
                        &none,
                        (w * h) as f64 + 1.0,
                        1.0,
                        0.1,
                        None,
                        &mut d,
                    );
                    start.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            times.sort_by(f64::total_cmp);
            let (median, fast) = (times[times.len() / 2], times[times.len() / 10]);
            println!(
                "{name}: {} vertices, {} faces, {} edges, {} outline pieces, window {}x{}, {band} band px: \
                 {median:.0} us per call (median; fastest decile {fast:.0} us), E = {e:.3e}",
                vertices.len(),
                faces.len(),
                mesh.num_edges(),
                outline.pieces.len(),
                outline.w,
                outline.h,
            );
        }
    }
}
