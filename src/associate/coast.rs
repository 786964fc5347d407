//! A person the detector misses in the last (or first) frames of the clip is carried to its end
//! (or back to its start) while they would still be in the picture.
//!
//! Inside the clip a burst of misses is bridged: the person is seen again after it, and the fit
//! fills the frames between. At the clip's ends there is no "after": a person last seen a few
//! frames before the end, in the middle of the picture, was missed, not gone — on issue #14's
//! hard scenes (bursts of 4–15 frames at 30 fps) most of the true person-frames no track covered
//! were such endings. So a person last seen at most `coast_seconds` before the end is carried on
//! by their velocity over their last poses to the end, frame by frame while at least half of
//! their confident keypoints would still be inside the picture; the first seen likewise back to
//! the start. The frames carried stay unobserved (`PersonFrame::valid` false, keypoints at
//! confidence 0, the nearest body filled in): the fit leaves them out, nothing having been seen
//! there, and the result continues the solved person into them at their solved velocity
//! (`fit::carry_to_ends`), flagged unobserved, with score 0. Someone walking out of the picture
//! is carried only until they would leave it, and someone who vanishes mid-clip is not carried
//! at all.

use super::AssociateConfig;
use super::bodies::Observed;
use super::poses::Keypoints;
use super::tracker::mean_displacement;

/// Poses before the end (after the start) whose motion gives the velocity carried.
const VELOCITY_FRAMES: usize = 10;

/// The frames the velocity must span to be carried (a step or two is a pose's jitter).
const MIN_VELOCITY_FRAMES: usize = 3;

/// How many frames the person is carried before their first pose and after their last (at most
/// to the clip's start and end); the keypoints of those frames are set to the carried ones, at
/// confidence 0. `keypoints` are the person's smoothed keypoints of every frame.
pub(super) fn carry(
    observed: &Observed,
    keypoints: &mut [Keypoints],
    size: (u32, u32),
    fps: f64,
    config: &AssociateConfig,
) -> (usize, usize) {
    let reach = (config.coast_seconds * fps).round().max(0.0) as usize;
    let seen: Vec<usize> = (0..observed.len()).filter(|&t| observed[t].is_some()).collect();
    let (Some(&first), Some(&last)) = (seen.first(), seen.last()) else {
        return (0, 0);
    };
    let frames = observed.len();
    let after = if frames - 1 - last <= reach {
        let window: Vec<usize> = seen.iter().rev().take(VELOCITY_FRAMES).rev().copied().collect();
        carried(keypoints, &window, last, (last + 1..frames).collect(), size, config.joint_confidence)
    } else {
        0
    };
    let before = if first <= reach {
        let window: Vec<usize> = seen.iter().take(VELOCITY_FRAMES).copied().collect();
        carried(keypoints, &window, first, (0..first).rev().collect(), size, config.joint_confidence)
    } else {
        0
    };
    (before, after)
}

/// Carries the pose of frame `from` into `into` (frames in order away from it) by the velocity
/// over the seen frames `window`; returns how many it carried before the person would leave the
/// picture.
fn carried(
    keypoints: &mut [Keypoints],
    window: &[usize],
    from: usize,
    into: Vec<usize>,
    (width, height): (u32, u32),
    threshold: f32,
) -> usize {
    let (a, b) = (window[0], window[window.len() - 1]);
    let velocity = match mean_displacement(&keypoints[a], &keypoints[b], threshold) {
        Some([dx, dy]) if b - a >= MIN_VELOCITY_FRAMES => [dx / (b - a) as f64, dy / (b - a) as f64],
        _ => [0.0, 0.0],
    };
    let pose = keypoints[from];
    let confident = pose.iter().filter(|k| k[2] > threshold).count();
    let mut count = 0;
    for t in into {
        let steps = t as f64 - from as f64;
        let moved: Keypoints =
            pose.map(|[x, y, c]| [x + (velocity[0] * steps) as f32, y + (velocity[1] * steps) as f32, c]);
        let inside = moved
            .iter()
            .filter(|k| k[2] > threshold)
            .filter(|k| (0.0..width as f32).contains(&k[0]) && (0.0..height as f32).contains(&k[1]))
            .count();
        if confident == 0 || 2 * inside < confident {
            break;
        }
        keypoints[t] = moved.map(|[x, y, _]| [x, y, 0.0]);
        count += 1;
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walker(x: f32) -> Keypoints {
        std::array::from_fn(|j| [x + 2.0 * (j % 3) as f32, 100.0 + 10.0 * j as f32, 0.9])
    }

    /// Seen in `seen` frames of `frames`, walking right at `speed` px a frame from x = 100.
    fn track(frames: usize, seen: std::ops::Range<usize>, speed: f32) -> (Observed, Vec<Keypoints>) {
        let observed: Observed =
            (0..frames).map(|t| seen.contains(&t).then(|| (0, walker(100.0 + speed * t as f32)))).collect();
        let keypoints = observed.iter().map(|o| o.map_or([[0.0; 3]; 17], |(_, k)| k)).collect();
        (observed, keypoints)
    }

    #[test]
    fn a_person_missed_in_the_last_frames_is_carried_to_the_end_by_their_velocity() {
        let config = AssociateConfig::default();
        let (observed, mut keypoints) = track(90, 0..80, 3.0);
        assert_eq!(carry(&observed, &mut keypoints, (960, 540), 30.0, &config), (0, 10));
        let last = keypoints[89][0];
        assert!((last[0] - (100.0 + 3.0 * 89.0)).abs() < 1e-3, "on at their speed: {last:?}");
        assert_eq!(last[2], 0.0, "carried keypoints are not observations");
    }

    #[test]
    fn nobody_is_carried_out_of_the_picture_or_from_the_middle_of_the_clip() {
        let config = AssociateConfig::default();
        // Walking out at the right edge (x = 100 + 10·t reaches 960 at t = 86).
        let (observed, mut keypoints) = track(90, 0..80, 10.0);
        let (_, after) = carry(&observed, &mut keypoints, (960, 540), 30.0, &config);
        assert!((5..10).contains(&after), "carried until half the keypoints leave: {after}");
        // Last seen a second before the end: they left, or were lost; not carried.
        let (observed, mut keypoints) = track(90, 0..60, 3.0);
        let before = keypoints.clone();
        assert_eq!(carry(&observed, &mut keypoints, (960, 540), 30.0, &config), (0, 0));
        assert_eq!(keypoints, before);
    }

    #[test]
    fn a_person_missed_in_the_first_frames_is_carried_back_to_the_start() {
        let config = AssociateConfig::default();
        let (observed, mut keypoints) = track(90, 6..90, 3.0);
        assert_eq!(carry(&observed, &mut keypoints, (960, 540), 30.0, &config), (6, 0));
        assert!((keypoints[0][0][0] - 100.0).abs() < 1e-3, "{:?}", keypoints[0][0]);
        let off = AssociateConfig { coast_seconds: 0.0, ..config };
        let (observed, mut keypoints) = track(90, 6..90, 3.0);
        assert_eq!(carry(&observed, &mut keypoints, (960, 540), 30.0, &off), (0, 0));
    }
}
