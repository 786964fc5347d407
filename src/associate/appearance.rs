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

/// How unlike two descriptors' legs are: the distance of their second halves, each taken as a
/// histogram of its own (a half with nothing in it — a median of scattered frames — tells
/// nothing and counts 0). Trousers look the same from the front and the back, while a person
/// turning round shows the other side of their jacket (at one turn on the street clip 0.28 for
/// the torso alone, 0.16 for the whole descriptor, 0.03 for the legs); and under alike dark
/// jackets the legs are what differs, which the whole descriptor's [`distance`] halves (on the
/// street clip at frame 60, a man in a black coat and a man in jeans: 0.22 for the whole, 0.35
/// for the legs).
pub(crate) fn legs_distance(a: &Appearance, b: &Appearance) -> f64 {
    let legs = APPEARANCE_BINS / 2..APPEARANCE_BINS;
    let (sa, sb): (f32, f32) = (a[legs.clone()].iter().sum(), b[legs.clone()].iter().sum());
    if sa <= 0.0 || sb <= 0.0 {
        return 0.0;
    }
    let overlap: f64 = a[legs.clone()]
        .iter()
        .zip(&b[legs])
        .map(|(&x, &y)| (f64::from(x / sa) * f64::from(y / sb)).sqrt())
        .sum();
    (1.0 - overlap).clamp(0.0, 1.0)
}

/// How unlike two stretches of one person's poses seen apart in time are (two tracks' ends, a
/// track moved into another's gap, tracks handed over): the larger of the whole descriptors'
/// [`distance`] and the legs' ([`legs_distance`]). Nothing but motion and colours links them, so
/// other trousers under an alike jacket are someone else too.
pub(crate) fn distance_apart(a: &Appearance, b: &Appearance) -> f64 {
    distance(a, b).max(legs_distance(a, b))
}

/// The detections (indices, ascending) where a track resumes after frames unseen
/// (`frames[i]` more than one after `frames[i - 1]`) on other legs than before: the medians of
/// the `window` described poses on either side (at least [`MIN_WINDOW`] each) differ by more
/// than `threshold` in [`legs_distance`]. The online pass bridged the gap to someone else: the
/// person it followed walked on unseen, and another, standing where the prediction had carried
/// the track, was taken for them. (Not the whole descriptor: across a gap the person may have
/// turned round, which [`change_points`] allows for.)
pub(crate) fn gap_change_points(
    appearances: &[Option<Appearance>],
    frames: &[usize],
    window: usize,
    threshold: f64,
) -> Vec<usize> {
    let window = window.max(MIN_WINDOW);
    let other_legs = |i: usize| {
        let before: Vec<&Appearance> = appearances[..i].iter().rev().flatten().take(window).collect();
        let after: Vec<&Appearance> = appearances[i..].iter().flatten().take(window).collect();
        match (median(&before), median(&after)) {
            (Some(b), Some(a)) if before.len() >= MIN_WINDOW && after.len() >= MIN_WINDOW => {
                legs_distance(&b, &a) > threshold
            }
            _ => false,
        }
    };
    (1..frames.len()).filter(|&i| frames[i] > frames[i - 1] + 1 && other_legs(i)).collect()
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

    /// A descriptor with the torso and the legs spread over bins as given (bin of 12, share of
    /// the part).
    pub(crate) fn described(torso: &[(usize, f32)], legs: &[(usize, f32)]) -> Appearance {
        let mut a = [0.0; APPEARANCE_BINS];
        for (offset, part) in [(0, torso), (12, legs)] {
            for &(bin, share) in part {
                a[offset + bin] = 0.5 * share;
            }
        }
        a
    }

    #[test]
    fn the_legs_tell_apart_other_trousers_under_alike_jackets() {
        let (jeans, coat) = (dressed(0, 5), described(&[(0, 1.0)], &[(5, 0.35), (8, 0.65)]));
        // The legs share √0.35 of their colours: 0.41 apart; the whole descriptor half that.
        assert!((legs_distance(&jeans, &coat) - (1.0 - 0.35f64.sqrt())).abs() < 1e-6);
        assert!((distance(&jeans, &coat) - 0.5 * (1.0 - 0.35f64.sqrt())).abs() < 1e-6);
        assert!((distance_apart(&jeans, &coat) - legs_distance(&jeans, &coat)).abs() < 1e-12);
        // Another jacket over the same trousers: the legs alike, the whole descriptor not.
        let turned = dressed(3, 5);
        assert!(legs_distance(&jeans, &turned).abs() < 1e-6);
        assert!((distance_apart(&jeans, &turned) - 0.5).abs() < 1e-6);
        // Legs with nothing in them (a median of scattered frames) say nothing.
        assert_eq!(legs_distance(&jeans, &described(&[(0, 1.0)], &[])), 0.0);
    }

    #[test]
    fn a_track_is_split_where_it_resumes_after_a_gap_on_other_legs() {
        let (jeans, coat) = (dressed(0, 5), described(&[(0, 1.0)], &[(5, 0.35), (8, 0.65)]));
        // Frames 0–19, unseen 20–27, then 28–47 in the other trousers.
        let frames: Vec<usize> = (0..20).chain(28..48).collect();
        let colours = |after: Appearance| -> Vec<Option<Appearance>> {
            (0..40).map(|i| Some(if i < 20 { jeans } else { after })).collect()
        };
        assert_eq!(gap_change_points(&colours(coat), &frames, 8, 0.25), vec![20]);
        // The same trousers after the gap (the person turned round: another side of the jacket),
        // or the change without a gap: no split here.
        assert!(gap_change_points(&colours(dressed(3, 5)), &frames, 8, 0.25).is_empty());
        let seen_throughout: Vec<usize> = (0..40).collect();
        assert!(gap_change_points(&colours(coat), &seen_throughout, 8, 0.25).is_empty());
        // Too few described poses after the gap to judge.
        let mut few = colours(coat);
        few[22..].iter_mut().for_each(|a| *a = None);
        assert!(gap_change_points(&few, &frames, 8, 0.25).is_empty());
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
