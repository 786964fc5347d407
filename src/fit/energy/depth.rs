//! E_depth = λ (M(log z_rendered) − M(log D̃))²: for one person in one frame, the mean log-depth of
//! their rendered body against the mean log of the scene depth from the disparity map, over the
//! pixels both their eroded mask and their rendering cover. D̃ is eq. 3:
//! 1/D̃ = d̂ (1/z_near − 1/z_far) + 1/z_far. Comparing means of logs makes the term blind to the
//! disparity map's per-pixel errors and sensitive to what matters: how far the person is, which
//! fixes their size (a body half as large at half the distance projects the same).
//!
//! The rendering is a hard z-buffer (`crate::render::raster`), rasterised once per evaluation into
//! fragments (pixel, triangle, barycentric weights). As in the reference (pytorch3d with
//! perspective_correct = False) a fragment's depth is the barycentric blend of its vertices'
//! depths; the gradient flows through those depths, not through coverage changes. Differences to
//! the reference: no +0.2 m offset on the rendered depth, and the mean over |M| pixels rather than
//! |M| + 1.

use glam::DVec3;

use super::{FrameAt, FrameGradient, PersonFrameTerm, Scope, Term};
use crate::render::fragments::{Fragment, fragments};

/// Fewer covered mask pixels than this and the term sits out the frame.
pub const MIN_PIXELS: usize = 8;

/// The gradient of the term with respect to the depth range.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RangeGradient {
    pub z_near: f64,
    pub z_far: f64,
}

/// Value for one person-frame; adds dE/dV (camera z only) into `d_vertices` and dE/d(z range)
/// into `d_range`. `disparity[k]` is the frame's normalised disparity at `fragments[k]`'s pixel
/// (a body covers a few hundred pixels of the map at most, so only those are read).
#[allow(clippy::too_many_arguments)]
pub fn energy(
    fragments: &[Fragment],
    vertices: &[DVec3],
    faces: &[[u32; 3]],
    disparity: &[f32],
    z_near: f64,
    z_far: f64,
    weight: f64,
    d_vertices: &mut [DVec3],
    d_range: &mut RangeGradient,
) -> f64 {
    assert_eq!(fragments.len(), disparity.len(), "one disparity per fragment");
    if fragments.len() < MIN_PIXELS {
        return 0.0;
    }
    let n = fragments.len() as f64;
    let mut rendered = 0.0;
    let mut target = 0.0;
    let mut depths = Vec::with_capacity(fragments.len());
    for (f, &d) in fragments.iter().zip(disparity) {
        let tri = faces[f.triangle as usize];
        let z: f64 = (0..3).map(|i| f64::from(f.weights[i]) * vertices[tri[i] as usize].z).sum();
        let z = z.max(1e-3);
        depths.push(z);
        rendered += z.ln();
        let d = f64::from(d);
        let inverse = d / z_near + (1.0 - d) / z_far;
        target -= inverse.ln();
    }
    rendered /= n;
    target /= n;
    let gap = rendered - target;
    let e = 2.0 * weight * gap / n;
    for ((f, z), &d) in fragments.iter().zip(&depths).zip(disparity) {
        let tri = faces[f.triangle as usize];
        for i in 0..3 {
            d_vertices[tri[i] as usize].z += e * f64::from(f.weights[i]) / z;
        }
        let d = f64::from(d);
        let inverse = d / z_near + (1.0 - d) / z_far;
        // target = −mean log(inverse); d target/dz_near = mean d / (z_near² · inverse).
        d_range.z_near -= e * d / (z_near * z_near * inverse);
        d_range.z_far -= e * (1.0 - d) / (z_far * z_far * inverse);
    }
    weight * gap * gap
}

/// The term in the fit's registry: the person's eroded mask against the frame's disparity, on
/// the depth grid; the fragments are re-rasterised when the optimiser asks.
pub struct Depth;

impl Term for Depth {
    fn name(&self) -> &'static str {
        "depth"
    }
    fn default_weight(&self) -> f64 {
        0.05
    }
    fn scope(&self) -> Scope<'_> {
        Scope::PersonFrame(self)
    }
    fn deviations(&self) -> &'static [&'static str] {
        &[
            "no +0.2 m offset on rendered depth; masked means over |M| pixels",
            "where the people's feet give a floor, E_depth's weight is lowered (x0.2 by default; provenance.weights has the weight used): feet on the floor fix each person's distance along their ray, and the depth map's errors vary across the picture",
        ]
    }
}

impl PersonFrameTerm for Depth {
    fn add(&self, at: &FrameAt<'_>, weight: f64, value: &mut f64, grad: &mut FrameGradient<'_>) {
        let problem = at.problem;
        let (Some(kg), Some((gw, gh)), Some(disparity)) = (&problem.k_grid, problem.grid, &problem.obs.depth)
        else {
            return;
        };
        let Some(mask) = &problem.people[at.person].masks[at.index] else {
            return;
        };
        let (vertices, faces) = (&at.body.vertices, &problem.subset.faces);
        let frags = match at.kept_fragments {
            Some(kept) => kept,
            None => {
                let clock = std::time::Instant::now();
                let fresh =
                    grad.fresh_fragments.insert(fragments(vertices, faces, kg, gw, gh, &mask.to_bools()));
                *grad.raster_seconds += clock.elapsed().as_secs_f64();
                fresh
            }
        };
        let values = disparity.sample(at.frame, frags.iter().map(|f| f.pixel as usize));
        let ((zn, zf), _) = problem.layout.range_of(at.x, at.frame);
        let d_range = grad.range.insert(RangeGradient::default());
        *value += energy(frags, vertices, faces, &values, zn, zf, weight, grad.vertices, d_range);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::video::Intrinsics;

    /// A small tilted quad in front of the camera, and a disparity map.
    fn setup() -> (Vec<DVec3>, Vec<[u32; 3]>, Intrinsics, Vec<f32>) {
        let vertices = vec![
            DVec3::new(-0.5, -0.5, 3.0),
            DVec3::new(0.5, -0.5, 3.2),
            DVec3::new(0.5, 0.5, 3.4),
            DVec3::new(-0.5, 0.5, 3.1),
        ];
        let faces = vec![[0, 1, 2], [0, 2, 3]];
        let k = Intrinsics { fx: 30.0, fy: 30.0, cx: 16.0, cy: 12.0 };
        let disparity: Vec<f32> = (0..32 * 24).map(|i| ((i * 7) % 100) as f32 / 99.0).collect();
        (vertices, faces, k, disparity)
    }

    #[test]
    fn gradient_matches_finite_differences_with_fragments_held() {
        let (vertices, faces, k, disparity) = setup();
        let mask: Vec<bool> = (0..32 * 24).map(|i| i % 5 != 0).collect();
        let frags = fragments(&vertices, &faces, &k, 32, 24, &mask);
        assert!(frags.len() > 20, "{} fragments", frags.len());
        let disparity: Vec<f32> = frags.iter().map(|f| disparity[f.pixel as usize]).collect();
        let (zn, zf) = (1.5, 9.0);
        let mut dv = vec![DVec3::ZERO; 4];
        let mut dr = RangeGradient::default();
        energy(&frags, &vertices, &faces, &disparity, zn, zf, 0.05, &mut dv, &mut dr);
        let value = |v: &[DVec3], zn: f64, zf: f64| {
            energy(
                &frags,
                v,
                &faces,
                &disparity,
                zn,
                zf,
                0.05,
                &mut [DVec3::ZERO; 4],
                &mut RangeGradient::default(),
            )
        };
        let h = 1e-6;
        for i in 0..4 {
            let (mut p, mut m) = (vertices.clone(), vertices.clone());
            p[i].z += h;
            m[i].z -= h;
            let numeric = (value(&p, zn, zf) - value(&m, zn, zf)) / (2.0 * h);
            assert!((dv[i].z - numeric).abs() < 1e-9, "vertex {i}: {} vs {numeric}", dv[i].z);
        }
        let numeric = (value(&vertices, zn + h, zf) - value(&vertices, zn - h, zf)) / (2.0 * h);
        assert!((dr.z_near - numeric).abs() < 1e-9, "{} vs {numeric}", dr.z_near);
        let numeric = (value(&vertices, zn, zf + h) - value(&vertices, zn, zf - h)) / (2.0 * h);
        assert!((dr.z_far - numeric).abs() < 1e-9, "{} vs {numeric}", dr.z_far);
    }

    #[test]
    fn a_body_at_the_scene_depth_costs_nothing() {
        let (vertices, faces, k, _) = setup();
        // A disparity whose eq.-3 depth is exactly the rendered depth at every fragment.
        let mask = vec![true; 32 * 24];
        let frags = fragments(&vertices, &faces, &k, 32, 24, &mask);
        let (zn, zf) = (2.0, 6.0);
        let mut disparity = vec![0.0f32; 32 * 24];
        for f in &frags {
            let tri = faces[f.triangle as usize];
            let z: f64 = (0..3).map(|i| f64::from(f.weights[i]) * vertices[tri[i] as usize].z).sum();
            disparity[f.pixel as usize] = ((1.0 / z - 1.0 / zf) / (1.0 / zn - 1.0 / zf)) as f32;
        }
        let disparity: Vec<f32> = frags.iter().map(|f| disparity[f.pixel as usize]).collect();
        let e = energy(
            &frags,
            &vertices,
            &faces,
            &disparity,
            zn,
            zf,
            1.0,
            &mut [DVec3::ZERO; 4],
            &mut RangeGradient::default(),
        );
        assert!(e < 1e-12, "{e}");
        // Twice as far, the same body costs (log 2)².
        let far: Vec<DVec3> = vertices.iter().map(|v| *v * 2.0).collect();
        let e = energy(
            &frags,
            &far,
            &faces,
            &disparity,
            zn,
            zf,
            1.0,
            &mut [DVec3::ZERO; 4],
            &mut RangeGradient::default(),
        );
        assert!((e - 2f64.ln().powi(2)).abs() < 1e-5, "{e}");
    }
}
