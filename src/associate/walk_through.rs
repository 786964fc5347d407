//! The stitch for a person who walked behind something thin (a post, a sign, a lamp).
//!
//! The keypoint similarity of [`super::tracker`]'s stitching fails there for a reason of its
//! own: a pose half hidden by the occluder is not a smaller pose but a wrong one (on the street
//! clip a man's nose comes down 40 px in his last three frames before a sign post), so the
//! track's end, its velocity and its scale all point the wrong way, and the whole person
//! reappears a few frames later looking like someone else. What the occluder does not change
//! is where the person stands and how they walk: the feet go on along a straight line at a
//! walking speed. So a track whose end (or a track whose start) shows a pose cut short is also
//! joined to a start (end) when, over a short gap,
//! - both sides walk, at velocities that agree in direction and speed,
//! - their feet, each carried half the gap on by its own velocity, meet,
//! - and their heights agree,
//!
//! all measured on the window's poses that the occluder did not cut short. The rule is limited
//! to cut-short ends on purpose: two people walking side by side also share a line and a speed,
//! and nothing here could tell them apart.

use super::poses::Keypoints;

/// COCO-17 ankles: the feet point is their mean.
const ANKLES: [usize; 2] = [15, 16];

/// A pose whose vertical extent is below this fraction of the window's median height is cut
/// short (by an occluder, or the detector's guess at a half-hidden body).
pub(crate) const CUT_SHORT: f64 = 0.85;

/// How many poses nearest the track's end (start) are looked at for one cut short.
const CUT_SHORT_POSES: usize = 3;

/// Least confident keypoints for a pose's vertical extent to be its height.
const MIN_KEYPOINTS_FOR_HEIGHT: usize = 5;

/// Below this speed (fraction of the height per frame) a person is standing, not walking
/// through: a walk at 1.3 m/s is about 3 % of a 1.7 m person's height per frame at 25 fps.
const MIN_WALKING_SPEED: f64 = 0.01;

/// The heights of the two sides may differ by this factor (the person nears or leaves the
/// camera during the gap; the detector's extent varies by about 10 %).
const MAX_HEIGHT_RATIO: f64 = 1.25;

/// Scale of the feet's miss where the two sides meet, as a fraction of the height.
const FEET_SIGMA: f64 = 0.2;

/// Scale of the velocities' difference, as a fraction of the faster one's speed.
const VELOCITY_SIGMA: f64 = 0.3;

/// How one end of a track walks, from the poses the occluder left whole.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Stride {
    /// The track's first (for a start) or last (for an end) frame.
    pub frame: usize,
    /// The feet's line evaluated at `frame`, pixels.
    pub feet: [f64; 2],
    /// Pixels per frame, forward in time.
    pub velocity: [f64; 2],
    /// The median vertical extent of the window's poses, pixels.
    pub height: f64,
    /// Whether one of the poses nearest the end is cut short.
    pub cut_short: bool,
}

/// The stride of a window of detections (`frames[i]`, `poses[i]`, in frame order), at its last
/// frame (`at_end`) or its first. `None` when the window has too few whole poses with feet
/// (three, over at least two frames) to draw a line.
pub(crate) fn stride(frames: &[usize], poses: &[Keypoints], threshold: f32, at_end: bool) -> Option<Stride> {
    let heights: Vec<Option<f64>> = poses.iter().map(|k| height(k, threshold)).collect();
    let mut known: Vec<f64> = heights.iter().flatten().copied().collect();
    if known.is_empty() {
        return None;
    }
    known.sort_by(f64::total_cmp);
    let median = known[known.len() / 2];
    let is_cut = |h: &Option<f64>| h.is_some_and(|h| h < CUT_SHORT * median);
    let nearest: Vec<&Option<f64>> = if at_end {
        heights.iter().rev().take(CUT_SHORT_POSES).collect()
    } else {
        heights.iter().take(CUT_SHORT_POSES).collect()
    };
    let cut_short = nearest.into_iter().any(is_cut);
    let samples: Vec<(f64, [f64; 2])> = frames
        .iter()
        .zip(poses)
        .zip(&heights)
        .filter(|(_, h)| h.is_some() && !is_cut(h))
        .filter_map(|((&t, k), _)| feet(k, threshold).map(|p| (t as f64, p)))
        .collect();
    let span = samples.last()?.0 - samples.first()?.0;
    if samples.len() < 3 || span < 2.0 {
        return None;
    }
    let frame = if at_end { *frames.last()? } else { *frames.first()? };
    let (feet, velocity) = line_at(&samples, frame as f64);
    Some(Stride { frame, feet, velocity, height: median, cut_short })
}

/// How well `end` and a later `start` are one person walking through an occluder, in [0, 1]
/// (compared with the keypoint similarity's `min_similarity` by the caller); 0 unless one side
/// is cut short, both walk, and their heights agree.
pub(crate) fn similarity(end: &Stride, start: &Stride) -> f64 {
    if start.frame <= end.frame || !(end.cut_short || start.cut_short) {
        return 0.0;
    }
    let ratio = end.height / start.height;
    if !(1.0 / MAX_HEIGHT_RATIO..=MAX_HEIGHT_RATIO).contains(&ratio) {
        return 0.0;
    }
    let height = end.height.max(start.height);
    let (end_speed, start_speed) = (norm(end.velocity), norm(start.velocity));
    if end_speed.min(start_speed) < MIN_WALKING_SPEED * height {
        return 0.0;
    }
    let half_gap = (start.frame - end.frame) as f64 / 2.0;
    let miss = norm([0, 1].map(|i| {
        (end.feet[i] + end.velocity[i] * half_gap) - (start.feet[i] - start.velocity[i] * half_gap)
    })) / height;
    let disagreement = norm([0, 1].map(|i| end.velocity[i] - start.velocity[i])) / end_speed.max(start_speed);
    (-0.5 * (miss / FEET_SIGMA).powi(2)).exp() * (-0.5 * (disagreement / VELOCITY_SIGMA).powi(2)).exp()
}

/// The vertical extent of the confident keypoints, when there are enough of them.
fn height(keypoints: &Keypoints, threshold: f32) -> Option<f64> {
    let ys: Vec<f32> = keypoints.iter().filter(|k| k[2] > threshold).map(|k| k[1]).collect();
    if ys.len() < MIN_KEYPOINTS_FOR_HEIGHT {
        return None;
    }
    let (lo, hi) = ys.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &y| (lo.min(y), hi.max(y)));
    Some(f64::from(hi - lo))
}

/// The mean of the confident ankles.
fn feet(keypoints: &Keypoints, threshold: f32) -> Option<[f64; 2]> {
    let seen: Vec<[f64; 2]> = ANKLES
        .iter()
        .map(|&j| keypoints[j])
        .filter(|k| k[2] > threshold)
        .map(|k| [f64::from(k[0]), f64::from(k[1])])
        .collect();
    (!seen.is_empty()).then(|| {
        let n = seen.len() as f64;
        [seen.iter().map(|p| p[0]).sum::<f64>() / n, seen.iter().map(|p| p[1]).sum::<f64>() / n]
    })
}

/// The least-squares line through `(t, p)` samples (at least two distinct `t`): its point at
/// `at` and its slope.
fn line_at(samples: &[(f64, [f64; 2])], at: f64) -> ([f64; 2], [f64; 2]) {
    let n = samples.len() as f64;
    let mean_t = samples.iter().map(|s| s.0).sum::<f64>() / n;
    let var_t: f64 = samples.iter().map(|s| (s.0 - mean_t).powi(2)).sum();
    let fit = |i: usize| {
        let mean_p = samples.iter().map(|s| s.1[i]).sum::<f64>() / n;
        let slope = samples.iter().map(|s| (s.0 - mean_t) * (s.1[i] - mean_p)).sum::<f64>() / var_t;
        (mean_p + slope * (at - mean_t), slope)
    };
    let ((x, vx), (y, vy)) = (fit(0), fit(1));
    ([x, y], [vx, vy])
}

fn norm(v: [f64; 2]) -> f64 {
    v[0].hypot(v[1])
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A walker of `height` pixels seen from the side, feet at `(x, y)`; `cut` pixels taken off
    /// the top half (the head and shoulders pushed down, as the detector draws a body half
    /// hidden by a post).
    pub(crate) fn walker(x: f32, y: f32, height: f32, cut: f32) -> Keypoints {
        // (dx, dy) per COCO-17 keypoint as fractions of the height, feet at 0.
        const SHAPE: [[f32; 2]; 17] = [
            [0.02, -1.0],
            [0.03, -1.02],
            [0.01, -1.02],
            [0.04, -1.0],
            [-0.02, -1.0],
            [0.08, -0.82],
            [-0.08, -0.82],
            [0.1, -0.6],
            [-0.1, -0.6],
            [0.1, -0.4],
            [-0.1, -0.4],
            [0.06, -0.48],
            [-0.06, -0.48],
            [0.06, -0.24],
            [-0.06, -0.24],
            [0.06, 0.0],
            [-0.06, 0.0],
        ];
        SHAPE.map(|[dx, dy]| {
            let lowered = if dy < -0.5 { cut } else { 0.0 };
            [x + dx * height, y + dy * height + lowered, 0.9]
        })
    }

    fn walk(
        frames: std::ops::Range<usize>,
        x0: f32,
        speed: f32,
        cut_last: &[f32],
    ) -> (Vec<usize>, Vec<Keypoints>) {
        let frames: Vec<usize> = frames.collect();
        let n = frames.len();
        let poses = frames
            .iter()
            .enumerate()
            .map(|(i, &t)| {
                let from_end = n - 1 - i;
                let cut = cut_last.get(from_end).copied().unwrap_or(0.0);
                walker(x0 + speed * t as f32, 300.0, 70.0, cut)
            })
            .collect();
        (frames, poses)
    }

    #[test]
    fn a_stride_is_drawn_through_the_whole_poses_only() {
        // Walking 2.5 px a frame; the last two poses lose 20 and 40 px off the top.
        let (frames, poses) = walk(10..20, 100.0, 2.5, &[40.0, 20.0]);
        let s = stride(&frames, &poses, 0.5, true).unwrap();
        assert_eq!(s.frame, 19);
        assert!(s.cut_short);
        assert!((s.velocity[0] - 2.5).abs() < 1e-9 && s.velocity[1].abs() < 1e-9, "{:?}", s.velocity);
        assert!((s.feet[0] - (100.0 + 2.5 * 19.0)).abs() < 1e-6, "{:?}", s.feet);
        assert!((s.height - 1.02 * 70.0).abs() < 1e-3, "{}", s.height);
        // Whole poses: not cut short; the start of a window is where a start is measured.
        let (frames, poses) = walk(30..40, 100.0, 2.5, &[]);
        let s = stride(&frames, &poses, 0.5, false).unwrap();
        assert_eq!(s.frame, 30);
        assert!(!s.cut_short);
        assert!((s.feet[0] - 175.0).abs() < 1e-6);
        // Too few whole poses with feet: no line.
        let (frames, mut poses) = walk(0..3, 100.0, 2.5, &[]);
        poses[1][15][2] = 0.0;
        poses[1][16][2] = 0.0;
        assert_eq!(stride(&frames, &poses, 0.5, true), None);
    }

    #[test]
    fn a_walk_through_needs_a_cut_a_shared_line_one_velocity_and_one_height() {
        let (frames, poses) = walk(10..20, 100.0, 2.5, &[40.0, 20.0, 10.0]);
        let end = stride(&frames, &poses, 0.5, true).unwrap();
        let (frames, poses) = walk(25..35, 100.0, 2.5, &[]);
        let start = stride(&frames, &poses, 0.5, false).unwrap();
        assert!(similarity(&end, &start) > 0.99, "{}", similarity(&end, &start));
        // Not an end cut short (nor the start): the rule does not apply.
        assert_eq!(similarity(&Stride { cut_short: false, ..end.clone() }, &start), 0.0);
        // Walking the other way.
        let back = Stride { velocity: [-2.5, 0.0], ..start.clone() };
        assert!(similarity(&end, &back) < 0.01);
        // Three times as fast.
        let fast = Stride { velocity: [7.5, 0.0], ..start.clone() };
        assert!(similarity(&end, &fast) < 0.1);
        // Half a height off the line.
        let off = Stride { feet: [start.feet[0], start.feet[1] + 35.0], ..start.clone() };
        assert!(similarity(&end, &off) < 0.1);
        // A head taller, or standing still.
        assert_eq!(similarity(&end, &Stride { height: 100.0, ..start.clone() }), 0.0);
        assert_eq!(similarity(&end, &Stride { velocity: [0.3, 0.0], ..start.clone() }), 0.0);
        // Earlier than the end.
        assert_eq!(similarity(&start, &end), 0.0);
    }
}
