//! Left and right as the detector labelled them, wherever the tracker's mirroring lasts.
//!
//! The tracker mirrors a pose back when its mirror image is clearly more like the track's
//! prediction: the detector swapped the sides of that pose. A detector does that to a pose now
//! and then, for a frame or a few. But a person who turns round while unseen (in a burst of
//! misses, or between two stitched tracks) comes back as the mirror image of how they left — a
//! body seen from the back projects its left where it showed its right from the front — and
//! the tracker mirrors them, and every pose after, for the rest of the track. The fit must then
//! turn the body inside out to follow them (hard `captured` seed 5: an adult flew 15 m off).
//! A detector's swaps are a minority of any second of video, so where most of a track's poses
//! within [`WINDOW_SECONDS`] either side of a pose are mirrored, the track, not the detector, has
//! its sides the wrong way round there: those poses keep the detector's sides, and the few it
//! did not mirror there (the detector's own swaps, seen against the turned track) are mirrored.
//! A track that began on a swapped pose, and so is mirrored throughout, is set right the same way.

use super::tracker::{TrackRecord, mirrored};

/// Half the window of the vote, seconds: a detector's burst of swaps shorter than this stays
/// mirrored back; a longer run of mirrored poses is a turn (a walking turn takes about half a
/// second).
pub const WINDOW_SECONDS: f64 = 0.5;

/// `track` (at `fps`) with its poses' sides decided by the vote of the module documentation.
/// Returns how many poses changed sides.
pub(crate) fn vote_sides(track: &mut TrackRecord, fps: f64) -> usize {
    let reach = (WINDOW_SECONDS * fps).round() as usize;
    let frames: Vec<usize> = track.detections.iter().map(|d| d.0).collect();
    let turned: Vec<bool> = frames
        .iter()
        .map(|&f| {
            let lo = frames.partition_point(|&g| g + reach < f);
            let hi = frames.partition_point(|&g| g <= f + reach);
            2 * track.mirrored[lo..hi].iter().filter(|&&m| m).count() > hi - lo
        })
        .collect();
    for (k, _) in turned.iter().enumerate().filter(|(_, t)| **t) {
        track.keypoints[k] = mirrored(&track.keypoints[k]);
        track.mirrored[k] = !track.mirrored[k];
    }
    turned.iter().filter(|&&t| t).count()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(mirrored_at: &[bool]) -> TrackRecord {
        let n = mirrored_at.len();
        let mut keypoints = vec![[[0.0f32; 3]; 17]; n];
        for (k, pose) in keypoints.iter_mut().enumerate() {
            // Left keypoints at x = 1, right at x = 2, as the detector gave them; mirrored back
            // where flagged.
            for (j, p) in pose.iter_mut().enumerate() {
                let left = j > 0 && j % 2 == 1;
                *p = [if left { 1.0 } else { 2.0 }, k as f32, 1.0];
            }
            if mirrored_at[k] {
                *pose = mirrored(pose);
            }
        }
        TrackRecord {
            detections: (0..n).map(|k| (k, 0)).collect(),
            keypoints,
            mirrored: mirrored_at.to_vec(),
            ..Default::default()
        }
    }

    #[test]
    fn a_swap_of_a_few_frames_stays_mirrored_back_and_a_turn_keeps_the_detectors_sides() {
        // 30 fps: a swap of 3 frames (0.1 s); the person unseen on frames 20–29 and mirrored
        // from frame 30 on (a turn), but for the detector's own swap at frame 40.
        let mut flags = vec![false; 70];
        flags[5..8].iter_mut().for_each(|f| *f = true);
        flags[20..].iter_mut().for_each(|f| *f = true);
        flags[30] = false;
        let seen: Vec<(usize, usize)> = (0..20).chain(30..80).map(|f| (f, 0)).collect();
        let mut t = track(&flags);
        t.detections = seen.clone();
        let before = t.keypoints.clone();
        assert_eq!(vote_sides(&mut t, 30.0), 50);
        assert!(t.mirrored[5..8].iter().all(|&m| m), "a short swap stays corrected");
        assert_eq!(t.keypoints[6], before[6]);
        assert!(t.mirrored[20..].iter().enumerate().all(|(k, &m)| m == (k == 10)));
        assert_eq!(t.keypoints[50][1][0], 1.0, "the detector's left is left again");
        assert_eq!(t.keypoints[30][1][0], 2.0, "and its one swap among them mirrored back");
        // At 10 fps the same 3 frames are 0.3 s: still a swap.
        let mut slow = track(&flags);
        slow.detections = seen;
        assert_eq!(vote_sides(&mut slow, 10.0), 50);
        assert!(slow.mirrored[5..8].iter().all(|&m| m));
    }

    #[test]
    fn the_window_is_video_time_across_a_gap() {
        // Seen on frames 0–19 as detected, unseen 20–39, mirrored from 40 on: every pose keeps
        // the detector's sides, the ones before the gap too.
        let mut flags = vec![false; 20];
        flags.extend(vec![true; 20]);
        let mut t = track(&flags);
        t.detections = (0..20).chain(40..60).map(|f| (f, 0)).collect();
        assert_eq!(vote_sides(&mut t, 30.0), 20);
        assert!(t.mirrored.iter().all(|&m| !m));
    }
}
