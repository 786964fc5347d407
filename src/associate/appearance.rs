//! Telling people apart by their colours (the descriptor of `perceive::appearance`: per pose, a
//! histogram of the torso's and the legs' colours).
//!
//! One frame's descriptor is noisy — a patch on an occluder, a swung arm, a shadow — so
//! association compares medians over a window of frames (`appearance_window_seconds`), and only
//! to veto: colours that clearly differ (`appearance_change`) split a track where they change for
//! good (the online pass followed someone else after a crossing) and keep two tracks from being
//! stitched. Alike colours prove nothing (dark coats and jeans are everywhere), so they never
//! join anything by themselves.

use crate::observe::APPEARANCE_BINS;

/// One pose's descriptor: torso bins, then legs bins, each half summing to 0.5.
pub(crate) type Appearance = [f32; APPEARANCE_BINS];

/// Least descriptors a window needs for its median to stand for the person.
pub(crate) const MIN_WINDOW: usize = 3;

/// How unlike two descriptors are: one minus their Bhattacharyya coefficient, in [0, 1] (0 for
/// the same histogram, 1 for colours that share no bin).
pub(crate) fn distance(a: &Appearance, b: &Appearance) -> f64 {
    let overlap: f64 = a.iter().zip(b).map(|(&x, &y)| (f64::from(x) * f64::from(y)).sqrt()).sum();
    (1.0 - overlap).clamp(0.0, 1.0)
}

/// The bin-wise median of `samples`, each half rescaled to 0.5 again; `None` when empty.
pub(crate) fn median(samples: &[&Appearance]) -> Option<Appearance> {
    if samples.is_empty() {
        return None;
    }
    let mut out = [0.0f32; APPEARANCE_BINS];
    let mut column = Vec::with_capacity(samples.len());
    for (bin, value) in out.iter_mut().enumerate() {
        column.clear();
        column.extend(samples.iter().map(|s| s[bin]));
        column.sort_by(f32::total_cmp);
        let n = column.len();
        *value = if n % 2 == 1 { column[n / 2] } else { 0.5 * (column[n / 2 - 1] + column[n / 2]) };
    }
    for half in out.chunks_mut(APPEARANCE_BINS / 2) {
        let sum: f32 = half.iter().sum();
        if sum > 0.0 {
            half.iter_mut().for_each(|v| *v *= 0.5 / sum);
        }
    }
    Some(out)
}

/// The bin-wise mean of `samples` (not empty).
fn mean(samples: &[&Appearance]) -> Appearance {
    let mut out = [0.0f32; APPEARANCE_BINS];
    for sample in samples {
        out.iter_mut().zip(sample.iter()).for_each(|(o, v)| *o += v);
    }
    out.map(|v| v / samples.len() as f32)
}

/// The detections (indices into `appearances`, ascending) at which a track's colours change for
/// good: where the medians of the `window` descriptors before and after differ the most, if by
/// more than `threshold`, and again within each side. Detections without a descriptor are
/// skipped; a track with fewer than two windows' worth has none.
pub(crate) fn change_points(appearances: &[Option<Appearance>], window: usize, threshold: f64) -> Vec<usize> {
    let seen: Vec<(usize, &Appearance)> =
        appearances.iter().enumerate().filter_map(|(i, a)| a.as_ref().map(|a| (i, a))).collect();
    let mut points = Vec::new();
    split_seen(&seen, window.max(MIN_WINDOW), threshold, &mut points);
    points.sort_unstable();
    points
}

fn split_seen(seen: &[(usize, &Appearance)], window: usize, threshold: f64, points: &mut Vec<usize>) {
    if seen.len() < 2 * window {
        return;
    }
    let descriptors: Vec<&Appearance> = seen.iter().map(|s| s.1).collect();
    let distances: Vec<f64> = (window..=seen.len() - window)
        .map(|p| match (median(&descriptors[p - window..p]), median(&descriptors[p..p + window])) {
            (Some(before), Some(after)) => distance(&before, &after),
            _ => 0.0,
        })
        .collect();
    // Medians saturate: around a clean change the largest distance holds for a run of split
    // points, so within that run the change is where the windows' means differ most (a mean
    // moves with every frame, peaking at the change itself).
    let largest = distances.iter().copied().fold(0.0, f64::max);
    let best = (0..distances.len())
        .filter(|&i| distances[i] >= largest - 1e-9)
        .map(|i| i + window)
        .max_by(|&p, &q| {
            let of_means =
                |p: usize| distance(&mean(&descriptors[p - window..p]), &mean(&descriptors[p..p + window]));
            of_means(p).total_cmp(&of_means(q)).then(q.cmp(&p))
        })
        .map(|p| (largest, p));
    if let Some((d, p)) = best
        && d > threshold
    {
        points.push(seen[p].0);
        split_seen(&seen[..p], window, threshold, points);
        split_seen(&seen[p..], window, threshold, points);
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A descriptor with all of the torso in `torso_bin` and all of the legs in `legs_bin` (of 12).
    pub(crate) fn dressed(torso_bin: usize, legs_bin: usize) -> Appearance {
        let mut a = [0.0; APPEARANCE_BINS];
        a[torso_bin] = 0.5;
        a[12 + legs_bin] = 0.5;
        a
    }

    #[test]
    fn distance_is_zero_for_the_same_colours_and_one_for_none_shared() {
        let red_blue = dressed(0, 5);
        assert!(distance(&red_blue, &red_blue).abs() < 1e-6);
        assert!((distance(&red_blue, &dressed(3, 8)) - 1.0).abs() < 1e-6);
        // The same trousers, another top: half.
        assert!((distance(&red_blue, &dressed(3, 5)) - 0.5).abs() < 1e-6);
    }

    #[test]
    fn the_median_ignores_a_minority_of_spoiled_frames() {
        let (a, b) = (dressed(0, 5), dressed(3, 8));
        let m = median(&[&a, &b, &a, &a, &b]).unwrap();
        assert!(distance(&m, &a) < 1e-6, "{m:?}");
        assert_eq!(median(&[]), None);
    }

    #[test]
    fn a_track_is_split_where_its_colours_change_for_good_not_at_a_spoiled_frame() {
        let (a, b) = (dressed(0, 5), dressed(9, 9));
        // 20 frames of a, two spoiled by b, a missing descriptor, then 15 frames of b.
        let mut track: Vec<Option<Appearance>> = (0..20).map(|_| Some(a)).collect();
        track[6] = Some(b);
        track[12] = Some(b);
        track[15] = None;
        track.extend((0..15).map(|_| Some(b)));
        assert_eq!(change_points(&track, 8, 0.25), vec![20]);
        // And back again: two change points.
        track.extend((0..12).map(|_| Some(a)));
        assert_eq!(change_points(&track, 8, 0.25), vec![20, 35]);
        // One person throughout, or too short a track to judge.
        assert!(change_points(&vec![Some(a); 40], 8, 0.25).is_empty());
        assert!(change_points(&track[..15], 8, 0.25).is_empty());
        // Colours that differ by less than the threshold do not split.
        let near = dressed(0, 4);
        let mixed: Vec<Option<Appearance>> = (0..40).map(|i| Some(if i < 20 { a } else { near })).collect();
        assert!(distance(&a, &near) > 0.25);
        assert_eq!(change_points(&mixed, 8, 0.6), Vec::<usize>::new());
    }
}
