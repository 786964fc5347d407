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
/// * a Gaussian blur of σ = `blur_px` (0.7 px by default, at the working resolution): soft depth
///   edges;
///
/// all scaled by `level`, then min-max normalised to [0, 1] (1 = nearest).
pub fn disparity(
    depth_m: &[f64],
    width: usize,
    height: usize,
    level: f64,
    blur_px: f64,
    rng: &mut Rng,
) -> Array2<f32> {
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
        x = blur(&x, width, height, blur_px * level);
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

/// The `--hard` scenes' observation errors, on top of the default ones: what a detector and a
/// depth network do on footage nobody tuned them for. Each is a function of the scene's seed and
/// the frame, so frames can be made in any order.
pub mod hard {
    use super::super::rng::{Purpose, Rng};

    /// Frames between the knots of a keypoint's wandering error.
    const DRIFT_KNOT_FRAMES: usize = 10;
    /// Frames between the knots of the disparity's error field.
    const FIELD_KNOT_FRAMES: usize = 30;
    /// Frames per window that may hold one burst of misses.
    const BURST_WINDOW_FRAMES: usize = 30;

    fn smoothstep(w: f64) -> f64 {
        w * w * (3.0 - 2.0 * w)
    }

    /// A keypoint's slowly wandering error, in units of the person's image height: N(0, 1.5 %²)
    /// per axis at knots 10 frames apart, smoothly interpolated between — an error that persists
    /// for a third of a second, as a detector's does on a limb it reads wrong, so that averaging
    /// neighbouring frames does not remove it.
    pub fn drift(seed: u64, person: usize, keypoint: usize, t: usize) -> [f64; 2] {
        let knot = |k: usize| {
            let mut rng =
                Rng::stream(seed, Purpose::KeypointDrift, &[person as u64, keypoint as u64, k as u64]);
            [0.015 * rng.normal(), 0.015 * rng.normal()]
        };
        let k = t / DRIFT_KNOT_FRAMES;
        let w = smoothstep((t % DRIFT_KNOT_FRAMES) as f64 / DRIFT_KNOT_FRAMES as f64);
        let (a, b) = (knot(k), knot(k + 1));
        [a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1])]
    }

    /// Whether the detector misses the person in frame `t` as part of a burst: each 30-frame
    /// window holds one burst with probability 0.3, of 4–15 frames from a uniform start (so a
    /// burst may run into the next window).
    pub fn in_miss_burst(seed: u64, person: usize, t: usize) -> bool {
        let burst = |window: usize| {
            let mut rng = Rng::stream(seed, Purpose::MissBurst, &[person as u64, window as u64]);
            let happens = rng.chance(0.3);
            let start = window * BURST_WINDOW_FRAMES + (rng.uniform() * BURST_WINDOW_FRAMES as f64) as usize;
            let length = 4 + (rng.uniform() * 12.0) as usize;
            happens.then_some(start..start + length)
        };
        let window = t / BURST_WINDOW_FRAMES;
        let in_window = |w: usize| burst(w).is_some_and(|r| r.contains(&t));
        in_window(window) || (window > 0 && in_window(window - 1))
    }

    /// The depth network's multiplicative error field for frame `t` on a `width`×`height` grid:
    /// 1 + 0.05·g, g a sum of three plane waves of 0.5–1.5 cycles across the picture with
    /// weights summing to 1 (|g| ≤ 1), drawn at knots 30 frames apart and blended between, so the
    /// error is smooth in space and slow in time — the part of a monocular depth's error that
    /// normalising per frame does not remove.
    pub fn depth_field(seed: u64, t: usize, width: usize, height: usize) -> Vec<f64> {
        type Wave = (f64, f64, f64, f64);
        let waves = |k: usize| -> Vec<Wave> {
            let mut rng = Rng::stream(seed, Purpose::DepthField, &[k as u64]);
            let raw: Vec<Wave> = (0..3)
                .map(|_| {
                    let cycles = rng.range(0.5, 1.5);
                    let angle = rng.range(0.0, std::f64::consts::TAU);
                    (
                        rng.uniform() + 0.2,
                        cycles * angle.cos(),
                        cycles * angle.sin(),
                        rng.range(0.0, std::f64::consts::TAU),
                    )
                })
                .collect();
            let total: f64 = raw.iter().map(|w| w.0).sum();
            raw.into_iter().map(|(a, fx, fy, phase)| (a / total, fx, fy, phase)).collect()
        };
        let k = t / FIELD_KNOT_FRAMES;
        let w = smoothstep((t % FIELD_KNOT_FRAMES) as f64 / FIELD_KNOT_FRAMES as f64);
        let (a, b) = (waves(k), waves(k + 1));
        let g = |waves: &[Wave], u: f64, v: f64| -> f64 {
            waves
                .iter()
                .map(|(amp, fx, fy, phase)| amp * (std::f64::consts::TAU * (fx * u + fy * v) + phase).cos())
                .sum()
        };
        let mut field = Vec::with_capacity(width * height);
        for r in 0..height {
            for c in 0..width {
                let (u, v) = (c as f64 / width as f64, r as f64 / height as f64);
                field.push(1.0 + 0.05 * ((1.0 - w) * g(&a, u, v) + w * g(&b, u, v)));
            }
        }
        field
    }

    /// The shape space `foreign_betas` are recorded in (meta.json's regressor record).
    pub const FOREIGN_SHAPE_SPACE: &str = "mocap-synth-foreign";

    /// A regressor from another shape space: the coefficients it reports are the person's (pulled
    /// towards adults, as `regressor_betas` does) mixed by a fixed rotation, so that read as the
    /// body model's β they describe somebody else — what an SMPL regressor's β are to the open
    /// body.
    pub fn foreign_betas(betas: &[f32]) -> Vec<f32> {
        // A fixed rotation: Householder reflections of two fixed vectors (an orthogonal mix that
        // keeps the coefficients' spread).
        let n = betas.len();
        let mut out: Vec<f64> = betas.iter().map(|&b| f64::from(b)).collect();
        for (k, offset) in [(1.0, 0.3), (2.0, 1.1)] {
            let v: Vec<f64> = (0..n).map(|i| (k * i as f64 + offset).sin()).collect();
            let norm2: f64 = v.iter().map(|x| x * x).sum();
            let dot: f64 = out.iter().zip(&v).map(|(x, y)| x * y).sum();
            for (x, y) in out.iter_mut().zip(&v) {
                *x -= 2.0 * dot / norm2 * y;
            }
        }
        out.into_iter().map(|b| b as f32).collect()
    }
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
    Some(Pose2d::detected(keypoints, bbox, score))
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
    Pose2d::detected(keypoints, bbox, 0.3)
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
    fn hard_keypoint_errors_wander_slowly_at_their_size() {
        let series: Vec<Vec<f64>> =
            (0..40).map(|j| (0..300).map(|t| hard::drift(3, 1, j, t)[0]).collect()).collect();
        let all: Vec<f64> = series.iter().flatten().copied().collect();
        let sd = (all.iter().map(|x| x * x).sum::<f64>() / all.len() as f64).sqrt();
        // Smoothstep blending of independent knots shrinks the spread between them a little.
        assert!((0.010..0.016).contains(&sd), "{sd}");
        let correlation = |lag: usize| {
            let (mut xy, mut xx) = (0.0, 0.0);
            for s in &series {
                for t in 0..s.len() - lag {
                    xy += s[t] * s[t + lag];
                    xx += s[t] * s[t];
                }
            }
            xy / xx
        };
        assert!(correlation(1) > 0.9, "next frame {}", correlation(1));
        assert!(correlation(30).abs() < 0.2, "a second later {}", correlation(30));
        assert_eq!(hard::drift(3, 1, 5, 17), hard::drift(3, 1, 5, 17));
        assert_ne!(hard::drift(3, 1, 5, 17), hard::drift(3, 2, 5, 17));
    }

    #[test]
    fn hard_misses_come_in_bursts() {
        let missed: Vec<bool> = (0..3000).map(|t| hard::in_miss_burst(9, 0, t)).collect();
        let share = missed.iter().filter(|m| **m).count() as f64 / missed.len() as f64;
        // 0.3 bursts of 9.5 frames on average per 30 frames.
        assert!((0.06..0.14).contains(&share), "{share}");
        let mut runs = Vec::new();
        let mut run = 0;
        for m in &missed {
            if *m {
                run += 1;
            } else if run > 0 {
                runs.push(run);
                run = 0;
            }
        }
        assert!(runs.len() > 10 && runs.iter().all(|&r| r >= 4), "{runs:?}");
    }

    #[test]
    fn the_hard_depth_field_is_smooth_slow_and_within_five_per_cent() {
        let (w, h) = (80, 45);
        let a = hard::depth_field(4, 0, w, h);
        let b = hard::depth_field(4, 1, w, h);
        let later = hard::depth_field(4, 45, w, h);
        let (lo, hi) = min_max(&a);
        assert!(lo >= 0.95 && hi <= 1.05 && hi - lo > 0.02, "{lo} {hi}");
        let step =
            a.chunks(w).flat_map(|row| row.windows(2).map(|p| (p[1] - p[0]).abs())).fold(0.0, f64::max);
        assert!(step < 0.01, "neighbouring pixels differ by {step}");
        let frame_to_frame = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        let over_time = a.iter().zip(&later).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        assert!(frame_to_frame < 0.005 && over_time > 0.01, "{frame_to_frame} {over_time}");
    }

    #[test]
    fn foreign_betas_keep_their_size_and_mean_someone_else() {
        let betas: Vec<f32> = (0..10).map(|i| (i as f32 * 0.7).cos()).collect();
        let foreign = hard::foreign_betas(&betas);
        let norm = |v: &[f32]| v.iter().map(|x| x * x).sum::<f32>().sqrt();
        let cos =
            betas.iter().zip(&foreign).map(|(a, b)| a * b).sum::<f32>() / (norm(&betas) * norm(&foreign));
        assert!((norm(&betas) - norm(&foreign)).abs() < 1e-4 && cos < 0.8, "cos {cos}");
    }

    #[test]
    fn exact_disparity_is_the_normalised_inverse_depth() {
        let depth = [1.0, 2.0, 4.0, 8.0];
        let d = disparity(&depth, 2, 2, 0.0, 0.7, &mut Rng::new(1, &[]));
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
