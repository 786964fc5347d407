//! The metric scale of a scene with depth, anchored: a gauge move, not an energy.
//!
//! Everyone's size, their translations and the depth ranges times one factor k explain the same
//! picture and the same normalised disparity: the 2D, silhouette and depth terms cannot tell the
//! scene's size. Left free, it goes wherever the terms that carry metres (speed, slip, contact)
//! and the median-scale pin balance — on scenes nobody tuned for, everyone 5–15 % small (issue
//! #14). So the fit fixes it: at the start and whenever the scene is rebuilt (and once more at the
//! end), the whole state is moved along that direction to the adults' likeliest size, each a
//! woman or a man of their sex's mean stature (`fit::floor::stature_gauge`; the adults chosen from
//! the current heights by the same adults-and-children mixture as the stature prior without
//! depth, `fit::floor::adults`). The move changes none of
//! the picture terms and keeps each person's size relative to the others, which stays the depth's
//! and the 2D evidence's; no weight that carries units can then shrink or grow everyone.
//! `--disable stature` switches it off (the scene's size then floats as before), `--camera-height`
//! is only used without depth.

use super::layout::{Layout, scale_variable};
use super::problem::Problem;
use crate::fit::floor::stature_gauge;

/// The largest single move, either way: a scene whose adults come out 40 % off is left to the
/// terms rather than jumped (a start that wrong is a broken start, not a gauge).
const MAX_FACTOR: f64 = 1.4;

/// Moves `x` along the gauge direction to the adults' likeliest size under the prior; returns
/// the factor applied (1 when there is nobody to measure).
pub fn anchor(problem: &Problem<'_>, x: &mut [f64]) -> f64 {
    let layout = &problem.layout;
    let heights: Vec<f64> = (0..problem.people.len())
        .map(|n| super::layout::scale(x[layout.scale(n)]) * problem.model.height_m(&x[layout.betas(n)]))
        .collect();
    let Some(k) = stature_gauge(&heights) else { return 1.0 };
    let k = k.clamp(1.0 / MAX_FACTOR, MAX_FACTOR);
    if !k.is_finite() || (k - 1.0).abs() < 1e-12 {
        return 1.0;
    }
    apply(layout, problem.people.iter().map(|p| p.frames.len()), problem.obs.meta.num_frames, k, x);
    k
}

/// Everyone k times larger and k times farther, and the depth ranges k times deeper.
fn apply(layout: &Layout, frames: impl Iterator<Item = usize>, num_frames: usize, k: f64, x: &mut [f64]) {
    for (n, count) in frames.enumerate() {
        x[layout.scale(n)] += scale_variable(k);
        for i in 0..count {
            let o = layout.frame(n, i) + 72;
            for v in &mut x[o..o + 3] {
                *v *= k;
            }
        }
    }
    for t in 0..num_frames {
        let ((near, far), _) = layout.range_of(x, t);
        layout.set_range(x, t, k * near, k * far);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_move_scales_sizes_translations_and_ranges_together() {
        let layout = Layout::new([2, 1], 3, 2);
        let mut x: Vec<f64> = (0..layout.len).map(|i| 0.01 * i as f64).collect();
        layout.set_range(&mut x, 0, 2.0, 9.0);
        layout.set_range(&mut x, 1, 1.5, 12.0);
        let before = x.clone();
        apply(&layout, [2, 1].into_iter(), 2, 1.25, &mut x);
        let s = |x: &[f64], n: usize| super::super::layout::scale(x[layout.scale(n)]);
        for n in 0..2 {
            assert!((s(&x, n) / s(&before, n) - 1.25).abs() < 1e-12);
            assert_eq!(x[layout.betas(n)], before[layout.betas(n)], "shape untouched");
        }
        let t0 = layout.translation(&before, 0, 1);
        assert!((layout.translation(&x, 0, 1) - 1.25 * t0).length() < 1e-12);
        assert_eq!(x[layout.pose(0, 1)], before[layout.pose(0, 1)], "pose untouched");
        let ((near, far), _) = layout.range_of(&x, 1);
        assert!((near - 1.875).abs() < 1e-9 && (far - 15.0).abs() < 1e-9, "{near} {far}");
    }
}
