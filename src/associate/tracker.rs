//! The 2D pose tracker: online, frame by frame; then tracks are split where their colours change
//! for good (`appearance`) and stitched (`stitch`).
//!
//! Per frame:
//! 1. a pose carrying a tracker id that a track already holds continues that track (the pose
//!    model's own tracker is trusted, even across long gaps);
//! 2. the other poses and the tracks that are still alive (unseen for at most
//!    `max_gap_frames`) are paired by Hungarian assignment on a keypoint similarity to each
//!    track's constant-velocity prediction, gated by `min_similarity`; a pair after a gap is a
//!    re-association (an occlusion bridged);
//! 3. every pose left over starts a track, unless it duplicates a pose of this frame already
//!    matched or started (two detections of one person).
//!
//! Then tracks are split where their colours change for good (the online pass went on with
//! someone else after a crossing) and where they resume after frames unseen on other legs (it
//! bridged the gap to someone else), fragments of a pose or two that lie on a longer track's poses
//! are dropped as second detections of that person (`without_duplicate_fragments`), tracks are
//! stitched where an end and a later start agree (`stitch`), and a short track seen only in
//! another's gap, where that one would have been, is moved into it (`in_gap`).
//!
//! The similarity is COCO's object keypoint similarity made confidence-aware:
//!
//! ```text
//! OKS = Σ_j w_j · exp(−d_j² / (2 · a · (g · k_j)²)) / Σ_j w_j,   k_j = 2σ_j,  w_j = min(c_j, ĉ_j)
//! ```
//!
//! over keypoints confident in both the prediction and the pose; d_j is the pixel distance, a the
//! area of the track's keypoint extent (pixels², a slowly decaying maximum over its recent poses,
//! so a partly hidden pose does not shrink it at once), σ_j COCO's per-keypoint sigmas, and g =
//! 1 + growth · (frames unseen) widens the tolerance while the prediction drifts through a gap.
//! g only widens the gate: a pair weighs OKS / g², the peak of a wider likelihood being lower,
//! so a track unseen for a while never outbids a fresh one (two tracks would otherwise take
//! turns on one person). The similarity is left/right-swap tolerant: it is the larger of the
//! pose's and its mirror image's (detectors swap the sides of a pose now and then), and the
//! track goes on with the pose in the orientation that matched.

use std::collections::HashMap;

use super::AssociateConfig;
use super::appearance::{self, Appearance};
use super::assign::assign;
use super::poses::{Candidate, Keypoints, extent, extent_area};
use super::stitch::stitch;
use crate::perceive::nms::{Bbox, iou};

/// COCO's per-keypoint sigmas (the spread of human annotators), COCO-17 order.
const COCO_SIGMAS: [f64; 17] = [
    0.026, 0.025, 0.025, 0.035, 0.035, 0.079, 0.079, 0.072, 0.072, 0.062, 0.062, 0.107, 0.107, 0.087, 0.087,
    0.089, 0.089,
];

/// COCO-17 with left and right exchanged.
const MIRROR: [usize; 17] = [0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15];

/// The mirrored pose must beat the pose as detected by this much similarity to count as a
/// left/right swap (side views are about as similar either way and stay as detected).
const SWAP_MARGIN: f64 = 0.05;

/// A keypoint unseen for more frames than this is left out of a track's prediction (its last
/// position says little any more).
const TEMPLATE_AGE: usize = 15;

/// What the tracker found for one track.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct TrackRecord {
    /// (frame, index of the pose in that frame's `poses`), in frame order.
    pub detections: Vec<(usize, usize)>,
    /// Per detection: the pose's keypoints, mirrored back if the detector swapped left and right.
    pub keypoints: Vec<Keypoints>,
    /// Per detection: whether the pose was mirrored (a left/right swap of the detector).
    pub mirrored: Vec<bool>,
    /// Per detection: the pose's colours, when perception described them.
    pub appearances: Vec<Option<Appearance>>,
    /// The pose model's tracker ids seen on this track, in order of first appearance.
    pub source_tracks: Vec<u64>,
    /// How often the track was re-joined after frames unseen.
    pub gaps_bridged: usize,
}

/// The tracks, ordered by their first frame, and the poses dropped as duplicates.
pub(crate) struct Tracking {
    pub tracks: Vec<TrackRecord>,
    pub duplicates: usize,
    /// How many splits the colours made.
    pub colour_splits: usize,
}

struct Track {
    record: TrackRecord,
    /// Per keypoint, its last confident observation (confidence 0 if none) and the frame it
    /// was seen in: the person as last seen, also the parts that are hidden now.
    template: Keypoints,
    seen: [usize; 17],
    last_frame: usize,
    /// Image motion of the whole pose, pixels per frame.
    velocity: [f64; 2],
}

impl Track {
    fn start(frame: usize, candidate: &Candidate, config: &AssociateConfig) -> Self {
        let mut track = Self {
            record: TrackRecord::default(),
            template: [[0.0; 3]; 17],
            seen: [frame; 17],
            last_frame: frame,
            velocity: [0.0; 2],
        };
        track.remember(frame, &candidate.keypoints, config);
        track.push(frame, candidate, false);
        track
    }

    fn frames_unseen(&self, frame: usize) -> usize {
        frame - self.last_frame - 1
    }

    fn tolerance(&self, frame: usize, config: &AssociateConfig) -> f64 {
        1.0 + config.gap_tolerance_growth * self.frames_unseen(frame) as f64
    }

    /// Every keypoint seen within `TEMPLATE_AGE` frames, moved on by the velocity to `frame`.
    fn predict(&self, frame: usize) -> Keypoints {
        std::array::from_fn(|j| {
            let [x, y, c] = self.template[j];
            let age = frame - self.seen[j];
            if age > TEMPLATE_AGE {
                return [x, y, 0.0];
            }
            let steps = age as f64;
            [x + (self.velocity[0] * steps) as f32, y + (self.velocity[1] * steps) as f32, c]
        })
    }

    fn remember(&mut self, frame: usize, keypoints: &Keypoints, config: &AssociateConfig) {
        for (j, k) in keypoints.iter().enumerate().filter(|(_, k)| k[2] > config.joint_confidence) {
            self.template[j] = *k;
            self.seen[j] = frame;
        }
    }

    fn update(&mut self, frame: usize, candidate: &Candidate, mirror: bool, config: &AssociateConfig) {
        let keypoints = oriented(&candidate.keypoints, mirror);
        // Per keypoint seen before, its motion since, over the frames since.
        let (mut motion, mut n) = ([0.0; 2], 0usize);
        for (j, (k, t)) in keypoints.iter().zip(&self.template).enumerate() {
            if k[2] > config.joint_confidence && t[2] > config.joint_confidence {
                let steps = (frame - self.seen[j]) as f64;
                motion[0] += f64::from(k[0] - t[0]) / steps;
                motion[1] += f64::from(k[1] - t[1]) / steps;
                n += 1;
            }
        }
        if n > 0 {
            let measured = motion.map(|m| m / n as f64);
            // The first measurement replaces the initial guess of "still".
            let m = if self.record.detections.len() == 1 { 0.0 } else { config.velocity_momentum };
            self.velocity = [0, 1].map(|i| m * self.velocity[i] + (1.0 - m) * measured[i]);
        }
        if frame - self.last_frame > 1 {
            self.record.gaps_bridged += 1;
        }
        self.remember(frame, &keypoints, config);
        self.last_frame = frame;
        self.push(frame, candidate, mirror);
    }

    fn push(&mut self, frame: usize, candidate: &Candidate, mirror: bool) {
        self.record.detections.push((frame, candidate.index));
        self.record.keypoints.push(oriented(&candidate.keypoints, mirror));
        self.record.mirrored.push(mirror);
        self.record.appearances.push(candidate.appearance);
        if let Some(id) = candidate.source_track
            && !self.record.source_tracks.contains(&id)
        {
            self.record.source_tracks.push(id);
        }
    }
}

/// Tracks the candidate poses of every frame (`frames[t]`, at `fps`): the online pass, the
/// splits where a track's colours change, then stitching.
pub(crate) fn track(frames: &[Vec<Candidate>], config: &AssociateConfig, fps: f64) -> Tracking {
    let mut tracks: Vec<Track> = Vec::new();
    let mut by_source: HashMap<u64, usize> = HashMap::new();
    let mut duplicates = 0;
    for (frame, candidates) in frames.iter().enumerate() {
        let mut track_taken = vec![false; tracks.len()];
        // (track, candidate, mirrored)
        let mut pairs: Vec<(usize, usize, bool)> = Vec::new();
        let mut open: Vec<usize> = Vec::new();

        // 1. Tracker ids from the pose model. Should several poses of one frame name the same
        //    track (a pose-model glitch), the one most like the track's prediction takes it.
        let mut claims: HashMap<usize, Vec<usize>> = HashMap::new();
        for (k, candidate) in candidates.iter().enumerate() {
            match candidate.source_track.and_then(|id| by_source.get(&id)) {
                Some(&t) => claims.entry(t).or_default().push(k),
                None => open.push(k),
            }
        }
        for (t, claimants) in claims {
            let track = &tracks[t];
            let predicted = track.predict(frame);
            let area = extent_area(&predicted, config.joint_confidence);
            let likeness =
                |&k: &usize| oriented_similarity(&predicted, &candidates[k].keypoints, area, 1.0, config);
            let best = claimants
                .iter()
                .copied()
                .max_by(|a, b| likeness(a).0.total_cmp(&likeness(b).0).then(b.cmp(a)));
            for k in claimants {
                if Some(k) == best {
                    track_taken[t] = true;
                    pairs.push((t, k, likeness(&k).1));
                } else {
                    open.push(k);
                }
            }
        }
        open.sort_unstable();

        // 2. Hungarian assignment of the rest to the live tracks.
        let live: Vec<usize> = (0..tracks.len())
            .filter(|&t| !track_taken[t] && tracks[t].frames_unseen(frame) <= config.max_gap_frames)
            .collect();
        let scored: Vec<Vec<(f64, bool)>> = live
            .iter()
            .map(|&t| {
                let track = &tracks[t];
                let predicted = track.predict(frame);
                let area = extent_area(&predicted, config.joint_confidence);
                let tolerance = track.tolerance(frame, config);
                open.iter()
                    .map(|&k| {
                        let (s, mirror) = oriented_similarity(
                            &predicted,
                            &candidates[k].keypoints,
                            area,
                            tolerance,
                            config,
                        );
                        (if s >= config.min_similarity { s / (tolerance * tolerance) } else { 0.0 }, mirror)
                    })
                    .collect()
            })
            .collect();
        let weights: Vec<Vec<f64>> = scored.iter().map(|row| row.iter().map(|w| w.0).collect()).collect();
        for (row, column) in assign(&weights).into_iter().enumerate() {
            if let Some(column) = column {
                pairs.push((live[row], open[column], scored[row][column].1));
            }
        }
        let mut candidate_taken = vec![false; candidates.len()];
        for &(_, k, _) in &pairs {
            candidate_taken[k] = true;
        }

        // Updates after all predictions were made from the previous frame's state.
        let mut present: Vec<(Keypoints, f64)> = Vec::new();
        for (t, k, mirror) in pairs {
            tracks[t].update(frame, &candidates[k], mirror, config);
            let keypoints = oriented(&candidates[k].keypoints, mirror);
            present.push((keypoints, extent_area(&keypoints, config.joint_confidence)));
            // An id keeps the track it first named: a second pose with the same id in one
            // frame (a pose-model glitch) must not take it over.
            if let Some(id) = candidates[k].source_track {
                by_source.entry(id).or_insert(t);
            }
        }

        // 3. Births, but not of a second detection of someone already present.
        for (_, candidate) in candidates.iter().enumerate().filter(|&(k, _)| !candidate_taken[k]) {
            let duplicate = candidate.source_track.is_none()
                && present.iter().any(|(keypoints, area)| {
                    oriented_similarity(keypoints, &candidate.keypoints, *area, 1.0, config).0
                        >= config.duplicate_similarity
                });
            if duplicate {
                duplicates += 1;
                continue;
            }
            if let Some(id) = candidate.source_track {
                by_source.entry(id).or_insert(tracks.len());
            }
            present.push((candidate.keypoints, extent_area(&candidate.keypoints, config.joint_confidence)));
            tracks.push(Track::start(frame, candidate, config));
        }
    }
    let window = ((config.appearance_window_seconds * fps).round() as usize).max(appearance::MIN_WINDOW);
    let tracks_before = tracks.len();
    let records: Vec<TrackRecord> =
        tracks.into_iter().flat_map(|t| split_where_colours_change(t.record, window, config)).collect();
    let colour_splits = records.len() - tracks_before;
    let (records, doubles) = without_duplicate_fragments(records, config);
    let tracks = super::in_gap::fill_gaps(stitch(records, config, window, fps), config, window);
    let (mut tracks, handed_over) = super::interleaved::join_interleaved(tracks, config, window);
    if handed_over > 0 {
        log::debug!("{handed_over} tracks joined where the tracker had handed one person back and forth");
    }
    if config.unswap_left_right {
        let turned: usize = tracks.iter_mut().map(|t| super::sides::vote_sides(t, fps)).sum();
        if turned > 0 {
            log::debug!(
                "{turned} poses take the sides most poses of their second have (a turn while unseen, not a swap)"
            );
        }
    }
    Tracking { tracks, duplicates: duplicates + doubles, colour_splits }
}

/// A track of at most this many poses can be a second detection of someone another track holds.
const MAX_DUPLICATE_POSES: usize = 2;
/// A fragment's pose and another track's pose of the same frame whose confident keypoints' boxes
/// overlap by this much are one person.
const DUPLICATE_IOU: f64 = 0.5;

/// The records without the fragments (at most [`MAX_DUPLICATE_POSES`] poses) that lie, in every
/// frame they have, on a pose of a longer track ([`DUPLICATE_IOU`]), and how many poses those had.
/// They are one person detected twice — MoveNet's pose and a pose from a crop of the same person
/// — that the online pass's keypoint test (`duplicate_similarity`) let through because one of the
/// two was cut short (on the street clip a woman's pose 40 px tall beside her 50-px one). Left in,
/// the stitch joins such a fragment across seconds and the fit fills a double of its person in
/// between.
fn without_duplicate_fragments(
    records: Vec<TrackRecord>,
    config: &AssociateConfig,
) -> (Vec<TrackRecord>, usize) {
    let boxes = |r: &TrackRecord| -> Vec<Option<Bbox>> {
        r.keypoints.iter().map(|k| extent(k, config.joint_confidence).map(|b| b.map(f64::from))).collect()
    };
    // Per frame, the boxes of the longer tracks' poses.
    let mut held: HashMap<usize, Vec<Bbox>> = HashMap::new();
    for r in records.iter().filter(|r| r.detections.len() > MAX_DUPLICATE_POSES) {
        for (&(frame, _), b) in r.detections.iter().zip(boxes(r)) {
            held.entry(frame).or_default().extend(b);
        }
    }
    let doubled = |r: &TrackRecord| {
        r.detections.len() <= MAX_DUPLICATE_POSES
            && r.detections.iter().zip(boxes(r)).all(|(&(frame, _), b)| {
                b.is_some_and(|b| {
                    held.get(&frame).is_some_and(|o| o.iter().any(|o| iou(&b, o) >= DUPLICATE_IOU))
                })
            })
    };
    let (doubles, kept): (Vec<TrackRecord>, Vec<TrackRecord>) = records.into_iter().partition(doubled);
    (kept, doubles.iter().map(|r| r.detections.len()).sum())
}

/// The track in pieces at the detections where its colours change for good
/// ([`appearance::change_points`]) and where it resumes after frames unseen on other legs
/// ([`appearance::gap_change_points`]): the online pass went on with someone else there.
fn split_where_colours_change(
    record: TrackRecord,
    window: usize,
    config: &AssociateConfig,
) -> Vec<TrackRecord> {
    let frames: Vec<usize> = record.detections.iter().map(|d| d.0).collect();
    let mut points = appearance::change_points(&record.appearances, window, config.appearance_change);
    points.extend(appearance::gap_change_points(
        &record.appearances,
        &frames,
        window,
        config.appearance_change,
    ));
    points.sort_unstable();
    points.dedup();
    if points.is_empty() {
        return vec![record];
    }
    let bounds: Vec<usize> =
        std::iter::once(0).chain(points).chain(std::iter::once(record.detections.len())).collect();
    bounds
        .windows(2)
        .map(|w| {
            let range = w[0]..w[1];
            let detections = record.detections[range.clone()].to_vec();
            let gaps_bridged = detections.windows(2).filter(|d| d[1].0 - d[0].0 > 1).count();
            TrackRecord {
                detections,
                keypoints: record.keypoints[range.clone()].to_vec(),
                mirrored: record.mirrored[range.clone()].to_vec(),
                appearances: record.appearances[range].to_vec(),
                source_tracks: record.source_tracks.clone(),
                gaps_bridged,
            }
        })
        .collect()
}

/// The pose with left and right exchanged.
pub(super) fn mirrored(keypoints: &Keypoints) -> Keypoints {
    std::array::from_fn(|j| keypoints[MIRROR[j]])
}

pub(super) fn oriented(keypoints: &Keypoints, mirror: bool) -> Keypoints {
    if mirror { mirrored(keypoints) } else { *keypoints }
}

/// The similarity of `pose` to `predicted` as detected or left/right mirrored, whichever is
/// clearly higher (see [`SWAP_MARGIN`]), and whether it is the mirrored one.
pub(crate) fn oriented_similarity(
    predicted: &Keypoints,
    pose: &Keypoints,
    area_px2: f64,
    tolerance: f64,
    config: &AssociateConfig,
) -> (f64, bool) {
    let direct = similarity(predicted, pose, area_px2, tolerance, config);
    let swapped = similarity(predicted, &mirrored(pose), area_px2, tolerance, config);
    if swapped > direct + SWAP_MARGIN { (swapped, true) } else { (direct, false) }
}

/// The confidence-aware OKS of the module documentation; 0 with fewer than two keypoints
/// confident in both.
pub(crate) fn similarity(
    predicted: &Keypoints,
    pose: &Keypoints,
    area_px2: f64,
    tolerance: f64,
    config: &AssociateConfig,
) -> f64 {
    let threshold = config.joint_confidence;
    let (mut sum, mut weight, mut shared) = (0.0, 0.0, 0);
    for (j, (p, q)) in predicted.iter().zip(pose).enumerate() {
        if p[2] <= threshold || q[2] <= threshold {
            continue;
        }
        let d2 = f64::from(p[0] - q[0]).powi(2) + f64::from(p[1] - q[1]).powi(2);
        let k = 2.0 * COCO_SIGMAS[j] * tolerance;
        let w = f64::from(p[2].min(q[2]));
        sum += w * (-d2 / (2.0 * area_px2 * k * k)).exp();
        weight += w;
        shared += 1;
    }
    if shared < 2 { 0.0 } else { sum / weight }
}

/// Mean motion (pixels) of the keypoints confident in both poses.
pub(super) fn mean_displacement(from: &Keypoints, to: &Keypoints, threshold: f32) -> Option<[f64; 2]> {
    let (mut dx, mut dy, mut n) = (0.0, 0.0, 0usize);
    for (a, b) in from.iter().zip(to) {
        if a[2] > threshold && b[2] > threshold {
            dx += f64::from(b[0] - a[0]);
            dy += f64::from(b[1] - a[1]);
            n += 1;
        }
    }
    (n > 0).then(|| [dx / n as f64, dy / n as f64])
}

#[cfg(test)]
mod tests {
    use super::*;

    const FPS: f64 = 30.0;

    fn pose_at(x: f32, y: f32) -> Keypoints {
        std::array::from_fn(|j| [x + 3.0 * j as f32, y + 10.0 * j as f32, 0.9])
    }

    fn candidate(index: usize, x: f32, source: Option<u64>) -> Candidate {
        Candidate { index, keypoints: pose_at(x, 100.0), source_track: source, appearance: None }
    }

    #[test]
    fn similarity_is_one_for_the_same_pose_and_falls_with_distance() {
        let c = AssociateConfig::default();
        let p = pose_at(0.0, 0.0);
        let area = extent_area(&p, c.joint_confidence);
        assert!((similarity(&p, &p, area, 1.0, &c) - 1.0).abs() < 1e-12);
        let near = similarity(&p, &pose_at(5.0, 0.0), area, 1.0, &c);
        let far = similarity(&p, &pose_at(50.0, 0.0), area, 1.0, &c);
        assert!(1.0 > near && near > far && far > 0.0, "{near} {far}");
        // A wider tolerance forgives more.
        assert!(similarity(&p, &pose_at(50.0, 0.0), area, 2.0, &c) > far);
        // Unconfident keypoints do not count.
        let mut blind = pose_at(0.0, 0.0);
        blind.iter_mut().skip(1).for_each(|k| k[2] = 0.1);
        assert_eq!(similarity(&p, &blind, area, 1.0, &c), 0.0);
    }

    #[test]
    fn source_ids_are_kept_and_a_new_id_rejoins_by_similarity() {
        let c = AssociateConfig::default();
        let frames: Vec<Vec<Candidate>> = (0..10)
            .map(|t| {
                // Person 7 at x≈100 gets a new id (8) from frame 5 on; person 3 far away.
                let id = if t < 5 { 7 } else { 8 };
                vec![candidate(0, 100.0 + t as f32, Some(id)), candidate(1, 600.0, Some(3))]
            })
            .collect();
        let tracks = track(&frames, &c, FPS).tracks;
        assert_eq!(tracks.len(), 2);
        assert_eq!(tracks[0].source_tracks, vec![7, 8]);
        assert_eq!(tracks[0].detections.len(), 10);
        assert_eq!(tracks[1].source_tracks, vec![3]);
    }

    #[test]
    fn a_duplicated_id_does_not_steal_the_track() {
        let c = AssociateConfig::default();
        let mut frames: Vec<Vec<Candidate>> =
            (0..6).map(|t| vec![candidate(0, 100.0 + t as f32, Some(7))]).collect();
        // Frame 2: a ghost far away carries the same id, listed first.
        frames[2] = vec![candidate(0, 900.0, Some(7)), candidate(1, 102.0, Some(7))];
        let tracks = track(&frames, &c, FPS).tracks;
        assert_eq!(tracks.len(), 2);
        assert_eq!(tracks[0].detections, vec![(0, 0), (1, 0), (2, 1), (3, 0), (4, 0), (5, 0)]);
        assert_eq!(tracks[1].detections, vec![(2, 0)]);
    }

    /// A pose facing the camera: its left on the image's right, so mirroring moves keypoints.
    fn facing(x: f32) -> Keypoints {
        std::array::from_fn(|j| {
            let side = if j == 0 {
                0.0
            } else if j % 2 == 1 {
                1.0
            } else {
                -1.0
            };
            [x + 20.0 * side, 100.0 + 12.0 * j as f32, 0.9]
        })
    }

    #[test]
    fn a_left_right_swapped_pose_still_matches_and_is_mirrored_back() {
        let c = AssociateConfig::default();
        let p = facing(100.0);
        let area = extent_area(&p, c.joint_confidence);
        assert!(similarity(&p, &mirrored(&p), area, 1.0, &c) < c.min_similarity);
        assert_eq!(oriented_similarity(&p, &mirrored(&p), area, 1.0, &c), (1.0, true));
        let frames: Vec<Vec<Candidate>> = (0..8)
            .map(|t| {
                let k = facing(100.0 + t as f32);
                let k = if t == 4 { mirrored(&k) } else { k };
                vec![Candidate { index: 0, keypoints: k, source_track: None, appearance: None }]
            })
            .collect();
        let tracks = track(&frames, &c, FPS).tracks;
        assert_eq!(tracks.len(), 1);
        assert_eq!(tracks[0].mirrored, vec![false, false, false, false, true, false, false, false]);
        assert_eq!(tracks[0].keypoints[4], facing(104.0));
    }

    #[test]
    fn tracks_broken_by_an_odd_pose_are_stitched_and_duplicates_start_none() {
        let c = AssociateConfig::default();
        let frames: Vec<Vec<Candidate>> = (0..40)
            .map(|t| {
                let x = 100.0 + 2.0 * t as f32;
                match t {
                    // Three frames unseen.
                    20..=22 => vec![],
                    // Two detections of the one person.
                    30 => vec![candidate(0, x, None), candidate(1, x + 1.0, None)],
                    _ => vec![candidate(0, x, None)],
                }
            })
            .collect();
        let tracking = track(&frames, &c, FPS);
        assert_eq!(tracking.tracks.len(), 1);
        assert_eq!(tracking.duplicates, 1);
        assert_eq!(tracking.tracks[0].detections.len(), 37);
        // Beyond max_gap_frames the online pass ends the track; stitching joins it again.
        let gap = c.max_gap_frames + 10;
        let frames: Vec<Vec<Candidate>> = (0..40 + gap)
            .map(|t| {
                if (20..20 + gap).contains(&t) { vec![] } else { vec![candidate(0, 100.0 + t as f32, None)] }
            })
            .collect();
        let tracks = track(&frames, &AssociateConfig::default(), FPS).tracks;
        assert_eq!(tracks.len(), 1);
        assert_eq!(tracks[0].gaps_bridged, 1);
        // Not when the two ends disagree.
        let frames: Vec<Vec<Candidate>> = (0..40 + gap)
            .map(|t| match t {
                _ if (20..20 + gap).contains(&t) => vec![],
                _ if t < 20 => vec![candidate(0, 100.0 + t as f32, None)],
                _ => vec![candidate(0, 700.0, None)],
            })
            .collect();
        assert_eq!(track(&frames, &AssociateConfig::default(), FPS).tracks.len(), 2);
    }

    /// Frames 0–19 a walker (2.5 px a frame), his last three poses cut short by a post (the
    /// detector's head 10, 25, 40 px low), hidden for frames 20–23; from frame 24 a walker at
    /// `speed` on the same line (the same man when `speed` is his).
    fn behind_a_post(speed: f32) -> Vec<Vec<Candidate>> {
        use super::super::walk_through::tests::walker;
        (0..45)
            .map(|t| {
                let cut = match t {
                    17 => 10.0,
                    18 => 25.0,
                    19 => 40.0,
                    _ => 0.0,
                };
                let x = if t < 20 { 100.0 + 2.5 * t as f32 } else { 150.0 + speed * (t as f32 - 20.0) };
                let pose = Candidate {
                    index: 0,
                    keypoints: walker(x, 300.0, 70.0, cut),
                    source_track: None,
                    appearance: None,
                };
                if (20..24).contains(&t) { vec![] } else { vec![pose] }
            })
            .collect()
    }

    #[test]
    fn a_walker_cut_short_by_a_post_is_one_track_and_a_walker_coming_back_is_another() {
        let c = AssociateConfig::default();
        let tracks = track(&behind_a_post(2.5), &c, FPS).tracks;
        assert_eq!(tracks.len(), 1, "{:?}", tracks.iter().map(|t| t.detections.len()).collect::<Vec<_>>());
        assert_eq!(tracks[0].detections.len(), 41);
        // Without the walk-through rule the keypoint similarity alone does not join him.
        let off = AssociateConfig { walk_through_max_gap_frames: 0, ..c.clone() };
        assert_eq!(track(&behind_a_post(2.5), &off, FPS).tracks.len(), 2);
        // Someone walking the other way, or three times as fast, from where he would be.
        assert_eq!(track(&behind_a_post(-2.5), &c, FPS).tracks.len(), 2);
        assert_eq!(track(&behind_a_post(7.5), &c, FPS).tracks.len(), 2);
        // A gap longer than the rule's.
        let far = AssociateConfig { walk_through_max_gap_frames: 3, ..c };
        assert_eq!(track(&behind_a_post(2.5), &far, FPS).tracks.len(), 2);
    }

    /// One walker along x = 100 + 2t, with the colours `colours(t)` (`None`: not described).
    fn walker_in(
        frames: std::ops::Range<usize>,
        colours: impl Fn(usize) -> Option<Appearance>,
    ) -> Vec<Vec<Candidate>> {
        (0..frames.end)
            .map(|t| {
                if !frames.contains(&t) {
                    return vec![];
                }
                let mut c = candidate(0, 100.0 + 2.0 * t as f32, None);
                c.appearance = colours(t);
                vec![c]
            })
            .collect()
    }

    #[test]
    fn a_track_resumed_after_a_gap_on_other_legs_is_two_people() {
        use super::super::appearance::tests::{described, dressed};
        let c = AssociateConfig::default();
        // A dark jacket throughout, unseen on frames 30–37, and after the gap another's trousers:
        // alike enough as a whole not to split a track seen throughout.
        let (jeans, coat) = (dressed(0, 5), described(&[(0, 1.0)], &[(5, 0.35), (8, 0.65)]));
        assert!(appearance::distance(&jeans, &coat) < c.appearance_change);
        let with_gap = |after: Appearance| {
            let mut frames = walker_in(0..80, |t| Some(if t < 30 { jeans } else { after }));
            frames[30..38].iter_mut().for_each(Vec::clear);
            frames
        };
        let tracking = track(&with_gap(coat), &c, FPS);
        assert_eq!((tracking.tracks.len(), tracking.colour_splits), (2, 1));
        assert_eq!(tracking.tracks[1].detections[0].0, 38);
        // The same trousers after the gap (turned round, another side of the jacket shows), or
        // the other trousers seen throughout: one track.
        let turned = described(&[(0, 0.6), (3, 0.4)], &[(5, 1.0)]);
        let tracking = track(&with_gap(turned), &c, FPS);
        assert_eq!((tracking.tracks.len(), tracking.colour_splits), (1, 0));
        let throughout = walker_in(0..80, |t| Some(if t < 30 { jeans } else { coat }));
        assert_eq!(track(&throughout, &c, FPS).tracks.len(), 1);
    }

    #[test]
    fn a_track_whose_colours_change_for_good_is_two_people() {
        use super::super::appearance::tests::dressed;
        let c = AssociateConfig::default();
        // Someone in red walks on in blue from frame 40 on: the one track becomes two, at 40.
        let (red, blue) = (dressed(0, 5), dressed(9, 9));
        let changing = walker_in(0..80, |t| Some(if t < 40 { red } else { blue }));
        let tracking = track(&changing, &c, FPS);
        assert_eq!(tracking.colour_splits, 1);
        let tracks = tracking.tracks;
        assert_eq!(tracks.len(), 2);
        assert_eq!(tracks[1].detections[0].0, 40);
        // Without colours, or with the same colours throughout, or a few frames spoiled by an
        // occluder's: one track.
        assert_eq!(track(&walker_in(0..80, |_| None), &c, FPS).tracks.len(), 1);
        assert_eq!(track(&walker_in(0..80, |_| Some(red)), &c, FPS).tracks.len(), 1);
        let spoiled = walker_in(0..80, |t| Some(if (30..34).contains(&t) { blue } else { red }));
        assert_eq!(track(&spoiled, &c, FPS).tracks.len(), 1);
    }

    #[test]
    fn tracks_in_other_clothes_are_not_stitched() {
        use super::super::appearance::tests::dressed;
        let c = AssociateConfig::default();
        let (red, blue) = (dressed(0, 5), dressed(9, 9));
        // Unseen for 40 frames (beyond the online pass's gap), then on along the same line.
        let gap = |colours: &dyn Fn(usize) -> Option<Appearance>| -> Vec<Vec<Candidate>> {
            let mut frames = walker_in(0..110, colours);
            frames[30..70].iter_mut().for_each(|f| f.clear());
            frames
        };
        assert_eq!(track(&gap(&|_| Some(red)), &c, FPS).tracks.len(), 1);
        assert_eq!(track(&gap(&|_| None), &c, FPS).tracks.len(), 1);
        assert_eq!(track(&gap(&|t| Some(if t < 30 { red } else { blue })), &c, FPS).tracks.len(), 2);
        // A single pose after the gap is judged by its one descriptor.
        let fragment = |colours: Appearance| {
            let mut frames = walker_in(0..71, |_| Some(red));
            frames[30..70].iter_mut().for_each(|f| f.clear());
            frames[70][0].appearance = Some(colours);
            frames
        };
        assert_eq!(track(&fragment(red), &c, FPS).tracks.len(), 1);
        assert_eq!(track(&fragment(blue), &c, FPS).tracks.len(), 2);
    }

    #[test]
    fn a_second_detection_cut_short_is_dropped_as_a_duplicate_and_a_neighbour_is_not() {
        use super::super::walk_through::tests::walker;
        let c = AssociateConfig::default();
        // A walker; in frames 10 and 11 a second pose of him with the head 15 px low (a crop's
        // pose beside the pose model's), or someone 60 px to his side.
        let frames = |dx: f32, cut: f32| -> Vec<Vec<Candidate>> {
            (0..30)
                .map(|t| {
                    let x = 100.0 + 2.0 * t as f32;
                    let pose = |index, keypoints| Candidate {
                        index,
                        keypoints,
                        source_track: None,
                        appearance: None,
                    };
                    let mut poses = vec![pose(0, walker(x, 300.0, 70.0, 0.0))];
                    if (10..12).contains(&t) {
                        poses.push(pose(1, walker(x + dx, 300.0, 70.0, cut)));
                    }
                    poses
                })
                .collect()
        };
        let doubled = frames(0.0, 15.0);
        // The keypoint test of the online pass lets it through: the head is too far off.
        let area = extent_area(&doubled[10][0].keypoints, c.joint_confidence);
        assert!(
            similarity(&doubled[10][0].keypoints, &doubled[10][1].keypoints, area, 1.0, &c)
                < c.duplicate_similarity
        );
        let tracking = track(&doubled, &c, FPS);
        assert_eq!(tracking.tracks.len(), 1);
        assert_eq!(tracking.tracks[0].detections.len(), 30);
        assert_eq!(tracking.duplicates, 2);
        let beside = track(&frames(60.0, 15.0), &c, FPS);
        assert_eq!((beside.tracks.len(), beside.duplicates), (2, 0));
    }
}
