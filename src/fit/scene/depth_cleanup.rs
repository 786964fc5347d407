//! Cleanup of the median depth map (steps 3 and 4 of [`super`]): the pixels on depth
//! discontinuities, which would put points in mid-air, and the filling of the map's holes.

use rayon::prelude::*;

use super::SceneConfig;

/// Step 3: true where a seen pixel is on a depth discontinuity (see [`SceneConfig::edge_step`]
/// and [`SceneConfig::edge_residual`]).
pub(super) fn discontinuities(
    depth: &[f32],
    seen: &[bool],
    width: usize,
    height: usize,
    config: &SceneConfig,
) -> Vec<bool> {
    let at = |u: isize, v: isize| -> Option<f32> {
        let inside = u >= 0 && v >= 0 && (u as usize) < width && (v as usize) < height;
        let i = if inside { v as usize * width + u as usize } else { 0 };
        (inside && seen[i]).then(|| depth[i])
    };
    let (step, residual) = (config.edge_step as f32, config.edge_residual as f32);
    (0..width * height)
        .into_par_iter()
        .map(|i| {
            if !seen[i] {
                return false;
            }
            let (u, v) = ((i % width) as isize, (i / width) as isize);
            let d = depth[i];
            let q = 1.0 / d;
            [(1, 0), (0, 1)].into_iter().any(|(du, dv)| {
                let side = |s: isize| (at(u + s * du, v + s * dv), at(u + 2 * s * du, v + 2 * s * dv));
                let (a, b) = (side(-1), side(1));
                // A large depth ratio to a neighbour.
                let jump = [a.0, b.0].into_iter().flatten().any(|n| (n / d).ln().abs() > step);
                // No one-sided linear extrapolation of inverse depth reaches this pixel; with only
                // one neighbour on a side, that neighbour's value stands in for the line.
                let predictions = [a, b].map(|s| match s {
                    (Some(n1), Some(n2)) => Some(2.0 / n1 - 1.0 / n2),
                    (Some(n1), None) => Some(1.0 / n1),
                    _ => None,
                });
                // A pixel with no neighbour along this axis has no evidence against it.
                let unexplained = predictions.iter().any(Option::is_some)
                    && !predictions.iter().flatten().any(|p| (p - q).abs() <= residual * q);
                jump || unexplained
            })
        })
        .collect()
}

/// Step 4: fills every pixel of `depth` where `keep` is false with the median of the kept or
/// already-filled pixels in a `window` × `window` window, pass after pass (each pass reads
/// the previous one's result, so the order of pixels does not matter) until nothing changes.
pub(super) fn fill_holes(depth: &mut [f32], keep: &[bool], width: usize, height: usize, window: usize) {
    let r = (window / 2).max(1) as isize;
    let mut known = keep.to_vec();
    let mut todo: Vec<usize> = (0..width * height).filter(|&i| !known[i]).collect();
    if todo.len() == width * height {
        return;
    }
    while !todo.is_empty() {
        let filled: Vec<Option<f32>> = todo
            .par_iter()
            .map_init(Vec::new, |values: &mut Vec<f32>, &i| {
                let (u, v) = ((i % width) as isize, (i / width) as isize);
                values.clear();
                for y in (v - r).max(0)..(v + r + 1).min(height as isize) {
                    for x in (u - r).max(0)..(u + r + 1).min(width as isize) {
                        let j = y as usize * width + x as usize;
                        if known[j] {
                            values.push(depth[j]);
                        }
                    }
                }
                if values.is_empty() {
                    return None;
                }
                let n = values.len();
                let (lower, mid, _) = values.select_nth_unstable_by(n / 2, f32::total_cmp);
                let hi = *mid;
                Some(if n % 2 == 1 {
                    hi
                } else {
                    0.5 * (hi + lower.iter().copied().fold(f32::MIN, f32::max))
                })
            })
            .collect();
        let mut rest = Vec::with_capacity(todo.len());
        for (&i, value) in todo.iter().zip(&filled) {
            match value {
                Some(d) => depth[i] = *d,
                None => rest.push(i),
            }
        }
        if rest.len() == todo.len() {
            break;
        }
        for (&i, value) in todo.iter().zip(&filled) {
            known[i] |= value.is_some();
        }
        todo = rest;
    }
}

#[cfg(test)]
mod tests {
    use glam::DVec3;

    use crate::fit::scene::SceneConfig;
    use crate::fit::scene::cloud::SceneCloud;
    use crate::fit::scene::test_room::{fit_ranges, off_surface, raw, synthetic};

    #[test]
    fn edge_cleanup_removes_flying_pixels_and_keeps_the_planes() {
        let s = synthetic();
        let to_world = |p: DVec3| s.rig.world_to_camera().transpose() * p + s.rig.position();
        let worst =
            |cloud: &SceneCloud| cloud.points.iter().map(|p| off_surface(to_world(*p))).fold(0.0, f64::max);
        let clean = SceneCloud::build(&s.obs, &fit_ranges(&s), &s.k, &SceneConfig::default()).unwrap();
        let raw = SceneCloud::build(&s.obs, &fit_ranges(&s), &s.k, &raw()).unwrap();
        let (clean_worst, raw_worst) = (worst(&clean), worst(&raw));
        assert!(raw_worst > 0.3, "without cleanup pixels mixing the box and the wall float: {raw_worst} m");
        assert!(clean_worst < 0.03, "a point {clean_worst} m off the room's surfaces");
        // Only the outline of the box goes: the floor up to the wall, the wall and the creases stay.
        let (kept, seen) = (clean.points.len(), raw.points.len());
        assert!(kept as f64 > 0.96 * seen as f64, "kept {kept} of {seen} pixels");
        assert!(clean.kept.iter().zip(&clean.seen).all(|(k, s)| !*k || *s));
    }
}
