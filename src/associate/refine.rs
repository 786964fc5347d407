//! Per person, after matching: smoothed keypoints, keypoints and bodies for the frames without
//! an observation, and the robust shape β̂.

use crate::filter::{OneEuroParams, one_euro_forward_backward};

use super::bodies::Observed;
use super::poses::Keypoints;

/// Per frame keypoints: in observed frames the confident keypoints smoothed (coordinates as
/// fractions of the image size, the filter's reference scale, with the step 1/fps), the others
/// and every confidence as observed. In frames without an observation, positions are
/// interpolated from the nearest observed frames (held beyond the first and the last) with
/// confidence 0: a guess to draw and to start from, never an observation.
pub(crate) fn keypoint_sequence(
    observed: &Observed,
    size: (u32, u32),
    fps: f64,
    joint_confidence: f32,
    filter: Option<OneEuroParams>,
) -> Vec<Keypoints> {
    let frames = observed.len();
    let mut out: Vec<Keypoints> =
        observed.iter().map(|o| o.as_ref().map_or([[0.0, 0.0, 0.0]; 17], |(_, k)| *k)).collect();
    if let Some(params) = filter {
        let scale = [f64::from(size.0), f64::from(size.1)];
        for joint in 0..17 {
            let valid: Vec<bool> = observed
                .iter()
                .map(|o| o.as_ref().is_some_and(|(_, k)| k[joint][2] > joint_confidence))
                .collect();
            if !valid.iter().any(|&v| v) {
                continue;
            }
            for (axis, &scale) in scale.iter().enumerate() {
                let signal: Vec<f64> = out.iter().map(|k| f64::from(k[joint][axis]) / scale).collect();
                let smoothed = one_euro_forward_backward(&signal, Some(&valid), 1.0 / fps, params);
                for (t, value) in smoothed.into_iter().enumerate().filter(|&(t, _)| valid[t]) {
                    out[t][joint][axis] = (value * scale) as f32;
                }
            }
        }
    }
    let seen: Vec<usize> = (0..frames).filter(|&t| observed[t].is_some()).collect();
    for t in (0..frames).filter(|&t| observed[t].is_none()) {
        let after = seen.partition_point(|&s| s < t);
        let guess = match (after.checked_sub(1).map(|i| seen[i]), seen.get(after).copied()) {
            (Some(a), Some(b)) => lerp(&out[a], &out[b], (t - a) as f32 / (b - a) as f32),
            (Some(a), None) => out[a],
            (None, Some(b)) => out[b],
            (None, None) => [[0.0; 3]; 17],
        };
        out[t] = guess.map(|[x, y, _]| [x, y, 0.0]);
    }
    out
}

fn lerp(a: &Keypoints, b: &Keypoints, f: f32) -> Keypoints {
    std::array::from_fn(|j| [a[j][0] + f * (b[j][0] - a[j][0]), a[j][1] + f * (b[j][1] - a[j][1]), 0.0])
}

/// For every frame, the frame whose body to use: itself when it has one, else the nearest frame
/// that has one (the earlier on a tie); `None` throughout when none has.
pub(crate) fn nearest_with_body(has_body: &[bool]) -> Vec<Option<usize>> {
    let frames = has_body.len();
    let mut previous = vec![None; frames];
    let mut last = None;
    for t in 0..frames {
        if has_body[t] {
            last = Some(t);
        }
        previous[t] = last;
    }
    let mut next = None;
    let mut out = vec![None; frames];
    for t in (0..frames).rev() {
        if has_body[t] {
            next = Some(t);
        }
        out[t] = match (previous[t], next) {
            (Some(p), Some(n)) => Some(if t - p <= n - t { p } else { n }),
            (p, n) => p.or(n),
        };
    }
    out
}

/// The geometric median of `samples` (Weiszfeld's iteration from the coordinate-wise mean): the
/// point minimising the summed Euclidean distance, so a minority of wild regressor outputs
/// cannot pull it away. `None` for no samples.
pub(crate) fn geometric_median(samples: &[Vec<f32>]) -> Option<Vec<f32>> {
    let first = samples.first()?;
    let dim = first.len();
    let n = samples.len() as f64;
    let mut m: Vec<f64> =
        (0..dim).map(|i| samples.iter().map(|s| f64::from(s[i])).sum::<f64>() / n).collect();
    for _ in 0..100 {
        let mut numerator = vec![0.0; dim];
        let mut denominator = 0.0;
        for s in samples {
            let d = s.iter().zip(&m).map(|(&a, b)| (f64::from(a) - b).powi(2)).sum::<f64>().sqrt();
            // A sample at the current estimate would divide by zero; 1e-9 keeps it the winner.
            let w = 1.0 / d.max(1e-9);
            for (acc, &a) in numerator.iter_mut().zip(s) {
                *acc += w * f64::from(a);
            }
            denominator += w;
        }
        let next: Vec<f64> = numerator.iter().map(|v| v / denominator).collect();
        let step = next.iter().zip(&m).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        m = next;
        if step < 1e-7 {
            break;
        }
    }
    Some(m.into_iter().map(|v| v as f32).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_frame_with_a_body_prefers_the_earlier_on_ties() {
        let has = [false, true, false, false, false, true, false];
        let got = nearest_with_body(&has);
        assert_eq!(got, vec![Some(1), Some(1), Some(1), Some(1), Some(5), Some(5), Some(5)]);
        assert_eq!(nearest_with_body(&[false, false]), vec![None, None]);
    }

    #[test]
    fn geometric_median_ignores_a_minority_of_outliers() {
        let mut samples = vec![vec![1.0, 2.0]; 7];
        samples.push(vec![100.0, -50.0]);
        samples.push(vec![90.0, 40.0]);
        let m = geometric_median(&samples).unwrap();
        assert!((m[0] - 1.0).abs() < 1e-3 && (m[1] - 2.0).abs() < 1e-3, "{m:?}");
        assert_eq!(geometric_median(&[]), None);
    }

    #[test]
    fn unobserved_frames_are_interpolated_with_zero_confidence() {
        let pose = |x: f32| -> Keypoints { [[x, 2.0 * x, 0.9]; 17] };
        let observed: Observed = vec![Some((0, pose(10.0))), None, None, Some((0, pose(40.0))), None];
        let k = keypoint_sequence(&observed, (100, 100), 25.0, 0.5, None);
        assert_eq!(k[1][0], [20.0, 40.0, 0.0]);
        assert_eq!(k[2][5], [30.0, 60.0, 0.0]);
        assert_eq!(k[4][0], [40.0, 80.0, 0.0]);
        assert_eq!(k[3][0], [40.0, 80.0, 0.9]);
    }
}
