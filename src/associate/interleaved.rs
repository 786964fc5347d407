//! After stitching: two tracks whose ends interleave are one person. The later track starts a
//! few poses before the earlier one ends (or in the frame it ends), and taken in frame order the
//! poses of the two go on from one to the next as one person's do. The online tracker handed
//! that person back and forth: at a turn a pose unlike the track's prediction (the velocity has
//! just reversed) starts a new track, and the next pose, like the old one again, goes back to
//! the old track. The stitch cannot join them (its ends do not follow each other in time, and
//! their velocities disagree at a turn); here what decides is that the poses, in the order they
//! were seen, each lie on the one before (their boxes overlap: [`MIN_LINK_IOU`]), and that the
//! colours agree. A frame with a pose in both is one person posed twice: the two poses must be of
//! one size ([`MAX_SHARED_HEIGHT_RATIO`]) and lie on each other (their boxes grown by
//! [`SHARED_MARGIN`]); the joined track keeps the earlier track's pose there.
//!
//! On the street clip a bald man who walks up the street and turns at its far end was two
//! people: his track held frames 41–163, 165 and 166, the new one 164 and 167–343. And a man
//! standing by the sign board was two: his track ended at frame 60, where he was posed twice, and
//! the other pose of that frame began the track that holds him after it.

use super::AssociateConfig;
use super::appearance;
use super::in_gap::colours;
use super::poses::{Keypoints, extent, extent_area};
use super::tracker::{TrackRecord, oriented, oriented_similarity};
use crate::perceive::nms::{Bbox, iou};

/// At most this many poses lie in the interleaved stretch (the later track's before the earlier
/// one's end, and the earlier one's after the later one's start): a few frames of hand-over, not
/// two people seen in turns.
const MAX_INTERLEAVED_POSES: usize = 4;

/// Consecutive poses of the interleaved stretch must overlap this much (their confident
/// keypoints' boxes, intersection over union). Not the tracker's keypoint similarity: the pose
/// that started the later track is the one the tracker found unlike its person (on the street
/// clip 0.12–0.20 against the 0.2 it asks), while its box still lies on theirs (IoU 0.33–0.66).
const MIN_LINK_IOU: f64 = 0.3;

/// The two poses of a frame both tracks have must be about one size (the taller's keypoint box
/// at most this many times the other's height): someone near the camera walking in front of
/// another is taller in the picture.
const MAX_SHARED_HEIGHT_RATIO: f64 = 1.25;

/// The two poses of a shared frame are compared by their keypoints' boxes grown by this fraction
/// of their height on each side (as perception follows a person's box: the keypoints stop at the
/// eyes and the ankles, and a side view's are a few pixels wide).
const SHARED_MARGIN: f64 = 0.1;

/// `tracks` with every pair whose ends interleave (see the module documentation) joined, and how
/// many joins that made; `window` is the colour window in detections.
pub(super) fn join_interleaved(
    mut tracks: Vec<TrackRecord>,
    config: &AssociateConfig,
    window: usize,
) -> (Vec<TrackRecord>, usize) {
    let mut joins = 0;
    // Each join may make another possible (a third piece); a handful of passes at most.
    while let Some((a, b, mirror)) = (0..tracks.len())
        .flat_map(|a| (0..tracks.len()).map(move |b| (a, b)))
        .filter(|&(a, b)| a != b)
        .find_map(|(a, b)| interleave(&tracks[a], &tracks[b], config, window).map(|m| (a, b, m)))
    {
        let later = tracks.remove(b);
        let a = if b < a { a - 1 } else { a };
        merge(&mut tracks[a], later, mirror);
        joins += 1;
    }
    (tracks, joins)
}

/// Whether `later` continues `earlier` through interleaved ends, and whether its poses are
/// mirrored to `earlier`'s (the detector's sides, as the tracker keeps them per track).
fn interleave(
    earlier: &TrackRecord,
    later: &TrackRecord,
    config: &AssociateConfig,
    window: usize,
) -> Option<bool> {
    let (start, end) = (later.detections.first()?.0, earlier.detections.last()?.0);
    let first = earlier.detections.first()?.0;
    if !(first < start && start <= end && end < later.detections.last()?.0) {
        return None;
    }
    let earlier_after = earlier.detections.iter().filter(|d| d.0 >= start).count();
    let later_before = later.detections.iter().filter(|d| d.0 <= end).count();
    if earlier_after + later_before > MAX_INTERLEAVED_POSES {
        return None;
    }
    // A frame in both must be one person posed twice: two poses of one size (and, below, lying
    // on each other).
    let height = |k: &Keypoints| extent(k, config.joint_confidence).map(|b| f64::from(b[3] - b[1]));
    for (d, k) in later.detections.iter().zip(&later.keypoints).take_while(|(d, _)| d.0 <= end) {
        if let Ok(e) = earlier.detections.binary_search_by_key(&d.0, |e| e.0) {
            let (a, b) = (height(&earlier.keypoints[e])?, height(k)?);
            if a.max(b) > MAX_SHARED_HEIGHT_RATIO * a.min(b) {
                return None;
            }
        }
    }
    // The colours of the earlier track before the hand-over and of the later one after it.
    let before = earlier.detections.iter().position(|d| d.0 >= start)?;
    let after = later.detections.iter().position(|d| d.0 > end)?;
    if let (Some(a), Some(b)) =
        (colours(&earlier.appearances, before - 1, window), colours(&later.appearances, after, window))
        && appearance::distance_apart(&a, &b) > config.appearance_change
    {
        return None;
    }
    // The later track's sides against the earlier one's: its first pose against the earlier
    // track's last pose before it.
    let last_before = &earlier.keypoints[before - 1];
    let area = extent_area(last_before, config.joint_confidence);
    let (_, mirror) = oriented_similarity(last_before, &later.keypoints[0], area, 1.0, config);
    // In frame order from the earlier track's last pose before the later one starts to the
    // later one's first after the earlier one ends, each pose must overlap the one before it.
    let mut stretch: Vec<(usize, Keypoints)> = earlier.detections[before - 1..]
        .iter()
        .zip(&earlier.keypoints[before - 1..])
        .map(|(d, k)| (d.0, *k))
        .chain(
            later.detections[..=after]
                .iter()
                .zip(&later.keypoints[..=after])
                .map(|(d, k)| (d.0, oriented(k, mirror))),
        )
        .collect();
    stretch.sort_by_key(|&(frame, _)| frame);
    let boxes: Option<Vec<(usize, Bbox)>> = stretch
        .iter()
        .map(|(frame, k)| extent(k, config.joint_confidence).map(|b| (*frame, b.map(f64::from))))
        .collect();
    boxes?
        .windows(2)
        .all(|pair| {
            let ((f0, a), (f1, b)) = (pair[0], pair[1]);
            // Two poses of one frame are compared with a margin: a side view's keypoints are a
            // few pixels wide, and two poses of one person a few pixels apart (on the street clip
            // the two of the man by the sign board lie 11 px apart on a 12-px wide body, their
            // heads on each other).
            let (a, b) = if f0 == f1 { (grown(a), grown(b)) } else { (a, b) };
            iou(&a, &b) >= MIN_LINK_IOU
        })
        .then_some(mirror)
}

/// A keypoint box grown on every side by [`SHARED_MARGIN`] of its height.
fn grown(b: Bbox) -> Bbox {
    let margin = SHARED_MARGIN * (b[3] - b[1]);
    [b[0] - margin, b[1] - margin, b[2] + margin, b[3] + margin]
}

/// `later`'s detections put into `earlier`, in frame order, with its sides turned to
/// `earlier`'s where `mirror`; in a frame both have, `earlier`'s pose stays.
fn merge(earlier: &mut TrackRecord, later: TrackRecord, mirror: bool) {
    let mut all: Vec<_> = std::mem::take(&mut earlier.detections)
        .into_iter()
        .zip(std::mem::take(&mut earlier.keypoints))
        .zip(std::mem::take(&mut earlier.mirrored))
        .zip(std::mem::take(&mut earlier.appearances))
        .chain(
            later
                .detections
                .into_iter()
                .zip(later.keypoints.iter().map(|k| oriented(k, mirror)))
                .zip(later.mirrored.into_iter().map(|m| m ^ mirror))
                .zip(later.appearances),
        )
        .collect();
    // Stable: in a frame both have, `earlier`'s pose comes first and is the one kept.
    all.sort_by_key(|(((d, _), _), _)| d.0);
    all.dedup_by_key(|(((d, _), _), _)| d.0);
    for (((detection, keypoints), mirrored), appearance) in all {
        earlier.detections.push(detection);
        earlier.keypoints.push(keypoints);
        earlier.mirrored.push(mirrored);
        earlier.appearances.push(appearance);
    }
    earlier.gaps_bridged = earlier.detections.windows(2).filter(|d| d[1].0 - d[0].0 > 1).count();
    for id in later.source_tracks {
        if !earlier.source_tracks.contains(&id) {
            earlier.source_tracks.push(id);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::associate::appearance::tests::dressed;
    use crate::associate::walk_through::tests::walker;

    /// A 48-px walker's track at `frames`, at x = `x(frame)`, in `colours`.
    fn seen(frames: &[usize], x: impl Fn(usize) -> f32, colours: usize) -> TrackRecord {
        let detections: Vec<(usize, usize)> = frames.iter().map(|&t| (t, 0)).collect();
        let n = detections.len();
        TrackRecord {
            keypoints: detections.iter().map(|&(t, _)| walker(x(t), 200.0, 48.0, 0.0)).collect(),
            detections,
            mirrored: vec![false; n],
            appearances: vec![Some(dressed(colours, 5)); n],
            source_tracks: vec![],
            gaps_bridged: 0,
        }
    }

    /// Someone who walks right to x = 150 at frame 30 and back: `old` frames on one track, the
    /// rest of 0..60 on another.
    fn turn(old: &[usize], x_later: impl Fn(usize) -> f32, colours: usize) -> Vec<TrackRecord> {
        let at = |t: usize| 150.0 - (t as f32 - 30.0).abs();
        let rest: Vec<usize> = (0..60).filter(|t| !old.contains(t)).collect();
        vec![seen(old, at, 2), seen(&rest, x_later, colours)]
    }

    #[test]
    fn a_turn_handed_back_and_forth_is_one_person() {
        let c = AssociateConfig::default();
        let at = |t: usize| 150.0 - (t as f32 - 30.0).abs();
        // Frames 0–29 and 31, 32 on one track; 30 and 33–59 on the other.
        let old: Vec<usize> = (0..30).chain([31, 32]).collect();
        let (joined, joins) = join_interleaved(turn(&old, at, 2), &c, 8);
        assert_eq!((joined.len(), joins), (1, 1));
        assert_eq!(joined[0].detections.iter().map(|d| d.0).collect::<Vec<_>>(), (0..60).collect::<Vec<_>>());
        assert_eq!(joined[0].gaps_bridged, 0);
    }

    /// Someone standing at x = 150: one track on frames 0–30; in frame 30 posed twice, the second
    /// pose `height` px tall and 8 px to the right (a side view 48 px tall is 10 px wide), and
    /// followed on frames 30–59 from that pose, which the next poses bring back to 150.
    fn posed_twice(height: f32) -> Vec<TrackRecord> {
        let earlier = seen(&(0..=30).collect::<Vec<_>>(), |_| 150.0, 2);
        let mut later = seen(&(30..60).collect::<Vec<_>>(), |t| (188.0 - t as f32).max(150.0), 2);
        later.keypoints[0] = walker(158.0, 200.0, height, 0.0);
        vec![earlier, later]
    }

    #[test]
    fn one_person_posed_twice_where_one_track_ends_and_another_begins_is_one() {
        let c = AssociateConfig::default();
        let (joined, joins) = join_interleaved(posed_twice(48.0), &c, 8);
        assert_eq!((joined.len(), joins), (1, 1));
        assert_eq!(joined[0].detections.iter().map(|d| d.0).collect::<Vec<_>>(), (0..60).collect::<Vec<_>>());
        // Frame 30 keeps the earlier track's pose.
        assert_eq!(joined[0].keypoints[30], walker(150.0, 200.0, 48.0, 0.0));
        // Someone taller in the picture (nearer, walking in front): two people.
        assert_eq!(join_interleaved(posed_twice(64.0), &c, 8).1, 0);
    }

    #[test]
    fn tracks_that_are_not_one_person_handed_over_stay_apart() {
        let c = AssociateConfig::default();
        let at = |t: usize| 150.0 - (t as f32 - 30.0).abs();
        let old: Vec<usize> = (0..30).chain([31, 32]).collect();
        // Someone 40 px away, or in other clothes.
        assert_eq!(join_interleaved(turn(&old, |t| at(t) + 40.0, 2), &c, 8).1, 0);
        assert_eq!(join_interleaved(turn(&old, at, 9), &c, 8).1, 0);
        // Handed back and forth for too long: two people seen in turns.
        let long: Vec<usize> = (0..30).chain([31, 33, 35, 37]).collect();
        assert_eq!(join_interleaved(turn(&long, at, 2), &c, 8).1, 0);
        // A frame in both, its two poses apart: two people (the second track's pose of frame 31
        // added, 40 px away).
        let mut tracks = turn(&old, at, 2);
        let both = seen(&[31], |t| at(t) + 40.0, 2);
        tracks[1].detections.insert(1, both.detections[0]);
        tracks[1].keypoints.insert(1, both.keypoints[0]);
        tracks[1].mirrored.insert(1, false);
        tracks[1].appearances.insert(1, both.appearances[0]);
        assert_eq!(join_interleaved(tracks, &c, 8).1, 0);
        // One that ends before the other starts is the stitch's, not this rule's.
        let before: Vec<usize> = (0..30).collect();
        assert_eq!(join_interleaved(turn(&before, at, 2), &c, 8).1, 0);
    }
}
