//! Observation models: what the four networks would report about a rendered frame. Each takes a
//! noise `level` (0 = exact, 1 = the default, realistic) and a random stream; every parameter is
//! stated where it is used and summarised in README ("Synthetic scenes").

use glam::{DMat3, DVec3};
use ndarray::Array2;

use super::rng::Rng;
use crate::body::rotation::{axis_angle, rodrigues};
use crate::observe::{BodyCamera, BodyEstimate, CameraOrigin, Instance, Pose2d};

/// COCO-17 left/right pairs (swapped together by a left/right confusion).
const LR_PAIRS: [(usize, usize); 8] = [(1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12), (13, 14), (15, 16)];

/// Monocular depth: the true inverse depth, then
/// * a random per-frame affine change a·x + b (a = e^{0.15·N}, b = 0.1·N·mean): networks are
///   affine-invariant, so this cancels in the normalisation below, as it does for real outputs;
/// * a per-frame gamma x^(1 + 0.08·N): the part that does not cancel, i.e. temporal inconsistency;
/// * pixel noise N(0, (0.01·range)²);
/// * a Gaussian blur of σ = 0.7 px (at the working resolution): soft depth edges;
///
/// all scaled by `level`, then min-max normalised to [0, 1] (1 = nearest).
pub fn disparity(depth_m: &[f64], width: usize, height: usize, level: f64, rng: &mut Rng) -> Array2<f32> {
    let mut x: Vec<f64> = depth_m.iter().map(|&z| 1.0 / z).collect();
    if level > 0.0 {
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let a = (0.15 * level * rng.normal()).exp();
        let b = 0.1 * level * rng.normal() * mean;
        let (lo, hi) = min_max(&x);
        let gamma = 1.0 + 0.08 * level * rng.normal();
        let range = hi - lo;
        for v in &mut x {
            let unit = (*v - lo) / range;
            *v = a * (lo + range * unit.powf(gamma)) + b + 0.01 * level * a * range * rng.normal();
        }
        x = blur(&x, width, height, 0.7 * level);
    }
    let (lo, hi) = min_max(&x);
    let span = (hi - lo).max(1e-12);
    Array2::from_shape_fn((height, width), |(r, c)| ((x[r * width + c] - lo) / span).clamp(0.0, 1.0) as f32)
}

fn min_max(x: &[f64]) -> (f64, f64) {
    x.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| (lo.min(v), hi.max(v)))
}

/// Separable Gaussian blur with clamped borders.
fn blur(x: &[f64], width: usize, height: usize, sigma: f64) -> Vec<f64> {
    if sigma < 0.05 {
        return x.to_vec();
    }
    let radius = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f64> =
        (-radius..=radius).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp()).collect();
    let norm: f64 = kernel.iter().sum();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; src.len()];
        for r in 0..height {
            for c in 0..width {
                let mut acc = 0.0;
                for (k, w) in kernel.iter().enumerate() {
                    let o = k as isize - radius;
                    let (rr, cc) = if horizontal {
                        (r, (c as isize + o).clamp(0, width as isize - 1) as usize)
                    } else {
                        ((r as isize + o).clamp(0, height as isize - 1) as usize, c)
                    };
                    acc += w * src[rr * width + cc];
                }
                out[r * width + c] = acc / norm;
            }
        }
        out
    };
    pass(&pass(x, true), false)
}

/// Where a keypoint stands with respect to the camera and the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Visibility {
    Visible,
    /// Behind something else in the picture.
    Occluded,
    OutOfFrame,
}

/// A 2D pose detector's output for one person, or `None` when it misses them:
/// * coordinates: the exact projection plus N(0, σ²), σ = 1.2 % of the person's image height
///   (doubled for occluded joints);
/// * confidence: 0.92 ± 0.04 for visible joints, a quarter of that when occluded, 0 out of frame;
///   3 % of joints drop out (confidence 0);
/// * 2 % of poses have left and right swapped; 3 % of people are missed;
///
/// probabilities and σ scaled by `level`. A person with fewer than 4 visible joints is missed.
/// Heavy tails on top (`outliers` > 0; no random draws otherwise, so the default scenes stay as
/// they are): that share of the visible keypoints is moved, confidence unchanged, by 10–30 % of
/// the person's image height in a random direction — a limb found on a neighbour or on the
/// background, the errors a squared 2D loss follows and a robust one should not.
pub fn pose(
    projected: &[[f64; 2]],
    visibility: &[Visibility],
    level: f64,
    outliers: f64,
    rng: &mut Rng,
) -> Option<Pose2d> {
    let visible = visibility.iter().filter(|v| **v == Visibility::Visible).count();
    if visible < 4 || rng.chance(0.03 * level) {
        return None;
    }
    let (y_lo, y_hi) =
        projected.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[1]), hi.max(p[1])));
    let sigma = 0.012 * level * (y_hi - y_lo).max(1.0);
    let mut keypoints: Vec<[f32; 3]> = projected
        .iter()
        .zip(visibility)
        .map(|(p, v)| {
            let (scale, confidence) = match v {
                Visibility::Visible => (1.0, (0.92 + 0.04 * level * rng.normal()).clamp(0.05, 1.0)),
                Visibility::Occluded => (2.0, 0.25 * (0.92 + 0.04 * level * rng.normal()).clamp(0.05, 1.0)),
                Visibility::OutOfFrame => (1.0, 0.0),
            };
            let confidence = if level == 0.0 && *v == Visibility::Visible { 1.0 } else { confidence };
            let confidence = if rng.chance(0.03 * level) { 0.0 } else { confidence };
            let x = p[0] + sigma * scale * rng.normal();
            let y = p[1] + sigma * scale * rng.normal();
            [x as f32, y as f32, confidence as f32]
        })
        .collect();
    // Before any left/right swap, while keypoint j is still joint j (its visibility).
    if outliers > 0.0 {
        let height = (y_hi - y_lo).max(1.0);
        for (k, v) in keypoints.iter_mut().zip(visibility) {
            if *v == Visibility::Visible && rng.chance(outliers) {
                let angle = std::f64::consts::TAU * rng.uniform();
                let length = height * (0.1 + 0.2 * rng.uniform());
                k[0] += (length * angle.cos()) as f32;
                k[1] += (length * angle.sin()) as f32;
            }
        }
    }
    if rng.chance(0.02 * level) {
        for (l, r) in LR_PAIRS {
            keypoints.swap(l, r);
        }
    }
    let bbox = keypoint_box(&keypoints)?;
    let used: Vec<f32> = keypoints.iter().map(|k| k[2]).filter(|c| *c > 0.0).collect();
    let score = used.iter().sum::<f32>() / used.len() as f32;
    Some(Pose2d { keypoints, bbox, score, track: None })
}

/// The box around the confident keypoints, padded by 10 %.
pub fn keypoint_box(keypoints: &[[f32; 3]]) -> Option<[f32; 4]> {
    let used: Vec<&[f32; 3]> = keypoints.iter().filter(|k| k[2] > 0.0).collect();
    if used.is_empty() {
        return None;
    }
    let (mut x0, mut y0, mut x1, mut y1) =
        (f32::INFINITY, f32::INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY);
    for k in used {
        x0 = x0.min(k[0]);
        y0 = y0.min(k[1]);
        x1 = x1.max(k[0]);
        y1 = y1.max(k[1]);
    }
    let (px, py) = (0.1 * (x1 - x0) + 2.0, 0.1 * (y1 - y0) + 2.0);
    Some([x0 - px, y0 - py, x1 + px, y1 + py])
}

/// A false detection: a person-sized cluster of low-confidence keypoints somewhere in the image.
pub fn false_pose(width: u32, height: u32, rng: &mut Rng) -> Pose2d {
    let (w, h) = (f64::from(width), f64::from(height));
    let (cx, cy) = (rng.range(0.1, 0.9) * w, rng.range(0.3, 0.8) * h);
    let size = rng.range(0.1, 0.3) * h;
    let keypoints: Vec<[f32; 3]> = (0..17)
        .map(|_| {
            [
                (cx + size * 0.3 * rng.normal()) as f32,
                (cy + size * 0.5 * rng.normal()) as f32,
                rng.range(0.15, 0.45) as f32,
            ]
        })
        .collect();
    let bbox = keypoint_box(&keypoints).expect("every keypoint has a confidence");
    Pose2d { keypoints, bbox, score: 0.3, track: None }
}

/// A regressor's pose: the true θ (camera frame) with a random rotation of N(0, (12°·level)²) on
/// every joint and N(0, (6°·level)²) on the global orientation, drawn anew every frame (the
/// jitter of per-frame regressors).
pub fn regressor_pose(truth: &[f64], level: f64, rng: &mut Rng) -> Vec<f32> {
    let mut out = Vec::with_capacity(truth.len());
    for j in 0..truth.len() / 3 {
        let r = rodrigues(DVec3::from_slice(&truth[3 * j..3 * j + 3]));
        let sigma_deg = if j == 0 { 6.0 } else { 12.0 };
        let axis = DVec3::new(rng.normal(), rng.normal(), rng.normal()).normalize_or(DVec3::X);
        let angle = (sigma_deg * level * rng.normal()).to_radians();
        let noisy: DMat3 = rodrigues(axis * angle) * r;
        let aa = if level == 0.0 { DVec3::from_slice(&truth[3 * j..3 * j + 3]) } else { axis_angle(&noisy) };
        out.extend(aa.to_array().map(|v| v as f32));
    }
    out
}

/// A regressor's shape: SMPL regressors are trained on adults, so the true β is pulled 80 % of
/// the way towards the adult mean (a child comes out adult-sized), plus N(0, 0.1²) per
/// coefficient; both scaled by `level` (the pull saturates at level 1).
pub fn regressor_betas(truth: &[f64], adult_mean: &[f64], level: f64, rng: &mut Rng) -> Vec<f32> {
    let pull = 0.8 * level.min(1.0);
    truth
        .iter()
        .zip(adult_mean)
        .map(|(b, a)| (b + pull * (a - b) + 0.1 * level * rng.normal()) as f32)
        .collect()
}

/// The ROMP weak-perspective camera a regressor would output for its own body: (s, tx, ty)
/// fitted by least squares so that its pelvis-relative joints X (metres, camera axes) land on the
/// person's 2D keypoints: u = M/2·(s·X + tx) + W/2, v = M/2·(s·Y + ty) + H/2, M = max(W, H).
/// When the regressor's body is larger than the person (a child given adult β), s comes out
/// smaller, i.e. the person is placed too far away — exactly ROMP's failure on children.
pub fn weak_perspective(
    joints_rel: &[DVec3],
    keypoints: &[[f64; 2]],
    weights: &[f64],
    width: u32,
    height: u32,
) -> Option<BodyCamera> {
    let m = f64::from(width.max(height));
    let half = m / 2.0;
    // Unknowns (s, tx, ty): normal equations of the residuals half·s·X + half·tx + W/2 − u (and y).
    let mut ata = [[0.0f64; 3]; 3];
    let mut atb = [0.0f64; 3];
    for ((x, k), &w) in joints_rel.iter().zip(keypoints).zip(weights) {
        if w <= 0.0 {
            continue;
        }
        for (row, target) in [
            ([half * x.x, half, 0.0], k[0] - f64::from(width) / 2.0),
            ([half * x.y, 0.0, half], k[1] - f64::from(height) / 2.0),
        ] {
            for i in 0..3 {
                for j in 0..3 {
                    ata[i][j] += w * row[i] * row[j];
                }
                atb[i] += w * row[i] * target;
            }
        }
    }
    let [s, tx, ty] = solve3(ata, atb)?;
    (s > 0.0 && s.is_finite()).then_some(BodyCamera::WeakPerspective {
        s: s as f32,
        tx: tx as f32,
        ty: ty as f32,
        origin: CameraOrigin::Pelvis,
    })
}

fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let m = DMat3::from_cols_array_2d(&a).transpose();
    if m.determinant().abs() < 1e-12 {
        return None;
    }
    Some((m.inverse() * DVec3::from_array(b)).to_array())
}

/// Builds a regressor body record.
pub fn body(pose: Vec<f32>, betas: Vec<f32>, camera: BodyCamera, bbox: [f32; 4], score: f32) -> BodyEstimate {
    BodyEstimate { pose, betas, camera, bbox, score, pose_index: None }
}

/// Instance masks from the rendered person labels (`person_of_label`): each visible person one
/// instance, then boundary noise — each instance eroded or dilated by one pixel with probability
/// 0.3·level each — and, with probability 0.05·level, split into two instances at a random row
/// (segmenters do split people). Returns the label map and the instances (boxes in original
/// pixels, `to_original` = original pixels per mask pixel).
pub fn masks(
    people: &[Option<usize>],
    width: usize,
    height: usize,
    to_original: f64,
    level: f64,
    rng: &mut Rng,
) -> (Array2<u8>, Vec<Instance>) {
    let count = people.iter().flatten().max().map_or(0, |m| m + 1);
    let mut grids: Vec<Vec<bool>> =
        (0..count).map(|n| people.iter().map(|p| *p == Some(n)).collect()).collect();
    for grid in &mut grids {
        if rng.chance(0.3 * level) {
            *grid = morph(grid, width, height, false);
        } else if rng.chance(0.3 * level) {
            *grid = morph(grid, width, height, true);
        }
    }
    let mut pieces: Vec<Vec<bool>> = Vec::new();
    for grid in grids {
        let rows: Vec<usize> =
            (0..height).filter(|r| grid[r * width..(r + 1) * width].iter().any(|&b| b)).collect();
        if rows.is_empty() {
            continue;
        }
        if rows.len() > 6 && rng.chance(0.05 * level) {
            let cut = rows[rows.len() / 3 + (rng.uniform() * (rows.len() / 3) as f64) as usize];
            let upper: Vec<bool> = grid.iter().enumerate().map(|(i, &b)| b && i / width < cut).collect();
            let lower: Vec<bool> = grid.iter().enumerate().map(|(i, &b)| b && i / width >= cut).collect();
            pieces.push(upper);
            pieces.push(lower);
        } else {
            pieces.push(grid);
        }
    }
    let mut labels = Array2::<u8>::zeros((height, width));
    let mut instances = Vec::new();
    for grid in pieces.iter().filter(|g| g.iter().any(|&b| b)).take(255) {
        let label = (instances.len() + 1) as u8;
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for (i, _) in grid.iter().enumerate().filter(|(_, b)| **b) {
            let (r, c) = (i / width, i % width);
            // Later (nearer-listed) instances do not overwrite earlier ones' pixels.
            if labels[[r, c]] == 0 {
                labels[[r, c]] = label;
            }
            x0 = x0.min(c);
            y0 = y0.min(r);
            x1 = x1.max(c + 1);
            y1 = y1.max(r + 1);
        }
        let s = to_original as f32;
        instances.push(Instance {
            bbox: [x0 as f32 * s, y0 as f32 * s, x1 as f32 * s, y1 as f32 * s],
            score: 0.95,
        });
    }
    (labels, instances)
}

/// One step of binary erosion (`grow` = false) or dilation with a 3×3 cross.
fn morph(grid: &[bool], width: usize, height: usize, grow: bool) -> Vec<bool> {
    (0..grid.len())
        .map(|i| {
            let (r, c) = (i / width, i % width);
            let neighbours = [(r.wrapping_sub(1), c), (r + 1, c), (r, c.wrapping_sub(1)), (r, c + 1)];
            let inside = |&(rr, cc): &(usize, usize)| rr < height && cc < width && grid[rr * width + cc];
            if grow {
                grid[i] || neighbours.iter().any(inside)
            } else {
                grid[i] && neighbours.iter().all(inside)
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_disparity_is_the_normalised_inverse_depth() {
        let depth = [1.0, 2.0, 4.0, 8.0];
        let d = disparity(&depth, 2, 2, 0.0, &mut Rng::new(1, &[]));
        // 1/z ∈ {1, .5, .25, .125} → min-max normalised.
        assert_eq!(d[[0, 0]], 1.0);
        assert_eq!(d[[1, 1]], 0.0);
        assert!((d[[0, 1]] - ((0.5 - 0.125) / 0.875) as f32).abs() < 1e-7);
    }

    #[test]
    fn weak_perspective_fit_recovers_a_known_camera() {
        let joints: Vec<DVec3> = (0..17)
            .map(|i| DVec3::new((i as f64 * 0.37).sin() * 0.4, (i as f64 * 0.71).cos() * 0.8, 0.0))
            .collect();
        let (w, h) = (640u32, 360u32);
        let (s, tx, ty) = (0.3, 0.1, -0.05);
        let kp: Vec<[f64; 2]> =
            joints.iter().map(|x| [320.0 * (s * x.x + tx) + 320.0, 320.0 * (s * x.y + ty) + 180.0]).collect();
        let BodyCamera::WeakPerspective { s: fs, tx: ftx, ty: fty, .. } =
            weak_perspective(&joints, &kp, &[1.0; 17], w, h).unwrap()
        else {
            panic!("weak perspective expected");
        };
        assert!(
            (f64::from(fs) - s).abs() < 1e-6
                && (f64::from(ftx) - tx).abs() < 1e-6
                && (f64::from(fty) - ty).abs() < 1e-6
        );
    }

    #[test]
    fn outliers_move_their_share_of_the_visible_keypoints_far_and_keep_their_confidence() {
        // A 200 px tall person, exact otherwise (level 0): every visible keypoint is either where
        // it projects or 20-60 px off; out-of-frame ones never move.
        let projected: Vec<[f64; 2]> =
            (0..17).map(|i| [300.0 + 3.0 * i as f64, 100.0 + 12.5 * i as f64]).collect();
        let mut visibility = vec![Visibility::Visible; 17];
        visibility[16] = Visibility::OutOfFrame;
        let (mut moved, mut visible) = (0usize, 0usize);
        for seed in 0..400 {
            let exact = pose(&projected, &visibility, 0.0, 0.0, &mut Rng::new(seed, &[])).unwrap();
            let heavy = pose(&projected, &visibility, 0.0, 0.2, &mut Rng::new(seed, &[])).unwrap();
            for (j, ((e, h), p)) in exact.keypoints.iter().zip(&heavy.keypoints).zip(&projected).enumerate() {
                assert!((f64::from(e[0]) - p[0]).abs() < 1e-3 && (f64::from(e[1]) - p[1]).abs() < 1e-3);
                assert_eq!(e[2], h[2], "the confidence stays");
                let off = (f64::from(h[0]) - p[0]).hypot(f64::from(h[1]) - p[1]);
                if j == 16 {
                    assert!(off < 1e-3, "an unseen keypoint is not moved");
                    continue;
                }
                visible += 1;
                if off > 1e-3 {
                    // 10-30 % of the 200 px span (f32 rounding aside).
                    assert!((19.9..=60.1).contains(&off), "{off}");
                    moved += 1;
                }
            }
        }
        let share = moved as f64 / visible as f64;
        assert!((0.18..0.22).contains(&share), "{share}");
    }

    #[test]
    fn exact_masks_are_the_rendered_people() {
        let people = [None, Some(0), Some(0), None, Some(1), Some(1)];
        let (labels, instances) = masks(&people, 3, 2, 4.0, 0.0, &mut Rng::new(2, &[]));
        assert_eq!(labels.as_slice().unwrap(), &[0, 1, 1, 0, 2, 2]);
        assert_eq!(instances.len(), 2);
        assert_eq!(instances[1].bbox, [4.0, 4.0, 12.0, 8.0]);
    }
}
