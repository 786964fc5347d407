//! The 2D pose tracker: online, frame by frame, one track per person.
//!
//! Per frame:
//! 1. a pose carrying a tracker id that a track already holds continues that track (the pose
//!    model's own tracker is trusted, even across long gaps);
//! 2. the other poses and the tracks that are still alive (unseen for at most
//!    `max_gap_frames`) are paired by Hungarian assignment on a keypoint similarity to each
//!    track's constant-velocity prediction, gated by `min_similarity`; a pair after a gap is a
//!    re-association (an occlusion bridged);
//! 3. every pose left over starts a track.
//!
//! The similarity is COCO's object keypoint similarity made confidence-aware:
//!
//! ```text
//! OKS = Σ_j w_j · exp(−d_j² / (2 · a · (g · k_j)²)) / Σ_j w_j,   k_j = 2σ_j,  w_j = min(c_j, ĉ_j)
//! ```
//!
//! over keypoints confident in both the prediction and the pose; d_j is the pixel distance, a the
//! area of the track's keypoint extent (pixels²), σ_j COCO's per-keypoint sigmas, and g =
//! 1 + growth · (frames unseen) widens the tolerance while the prediction drifts through a gap.

use std::collections::HashMap;

use super::AssociateConfig;
use super::assign::assign;
use super::poses::{Candidate, Keypoints, extent_area};

/// COCO's per-keypoint sigmas (the spread of human annotators), COCO-17 order.
const COCO_SIGMAS: [f64; 17] = [
    0.026, 0.025, 0.025, 0.035, 0.035, 0.079, 0.079, 0.072, 0.072, 0.062, 0.062, 0.107, 0.107, 0.087, 0.087,
    0.089, 0.089,
];

/// What the tracker found for one track.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct TrackRecord {
    /// (frame, index of the pose in that frame's `poses`), in frame order.
    pub detections: Vec<(usize, usize)>,
    /// The pose model's tracker ids seen on this track, in order of first appearance.
    pub source_tracks: Vec<u64>,
    /// How often the track was re-joined after frames unseen.
    pub gaps_bridged: usize,
}

struct Track {
    record: TrackRecord,
    last: Keypoints,
    last_frame: usize,
    /// Image motion of the whole pose, pixels per frame.
    velocity: [f64; 2],
}

impl Track {
    fn start(frame: usize, candidate: &Candidate) -> Self {
        let mut track = Self {
            record: TrackRecord { detections: Vec::new(), source_tracks: Vec::new(), gaps_bridged: 0 },
            last: candidate.keypoints,
            last_frame: frame,
            velocity: [0.0; 2],
        };
        track.record.detections.push((frame, candidate.index));
        track.note_source(candidate.source_track);
        track
    }

    fn frames_unseen(&self, frame: usize) -> usize {
        frame - self.last_frame - 1
    }

    /// The last pose moved on by the velocity to `frame`.
    fn predict(&self, frame: usize) -> Keypoints {
        let steps = (frame - self.last_frame) as f64;
        let (dx, dy) = ((self.velocity[0] * steps) as f32, (self.velocity[1] * steps) as f32);
        self.last.map(|[x, y, c]| [x + dx, y + dy, c])
    }

    fn update(&mut self, frame: usize, candidate: &Candidate, config: &AssociateConfig) {
        let steps = (frame - self.last_frame) as f64;
        if let Some([dx, dy]) = mean_displacement(&self.last, &candidate.keypoints, config.joint_confidence) {
            let measured = [dx / steps, dy / steps];
            // The first measurement replaces the initial guess of "still".
            let m = if self.record.detections.len() == 1 { 0.0 } else { config.velocity_momentum };
            self.velocity = [0, 1].map(|i| m * self.velocity[i] + (1.0 - m) * measured[i]);
        }
        if steps > 1.0 {
            self.record.gaps_bridged += 1;
        }
        self.last = candidate.keypoints;
        self.last_frame = frame;
        self.record.detections.push((frame, candidate.index));
        self.note_source(candidate.source_track);
    }

    fn note_source(&mut self, source: Option<u64>) {
        if let Some(id) = source
            && !self.record.source_tracks.contains(&id)
        {
            self.record.source_tracks.push(id);
        }
    }
}

/// Tracks the candidate poses of every frame (`frames[t]`), returning every track, short ones
/// included, ordered by their first frame.
pub(crate) fn track(frames: &[Vec<Candidate>], config: &AssociateConfig) -> Vec<TrackRecord> {
    let mut tracks: Vec<Track> = Vec::new();
    let mut by_source: HashMap<u64, usize> = HashMap::new();
    for (frame, candidates) in frames.iter().enumerate() {
        let mut track_taken = vec![false; tracks.len()];
        let mut pairs: Vec<(usize, usize)> = Vec::new();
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
            let area = extent_area(&track.last, config.joint_confidence);
            let likeness = |&k: &usize| similarity(&predicted, &candidates[k].keypoints, area, 1.0, config);
            let best =
                claimants.iter().copied().max_by(|a, b| likeness(a).total_cmp(&likeness(b)).then(b.cmp(a)));
            for k in claimants {
                if Some(k) == best {
                    track_taken[t] = true;
                    pairs.push((t, k));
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
        let weights: Vec<Vec<f64>> = live
            .iter()
            .map(|&t| {
                let track = &tracks[t];
                let predicted = track.predict(frame);
                let area = extent_area(&track.last, config.joint_confidence);
                let tolerance = 1.0 + config.gap_tolerance_growth * track.frames_unseen(frame) as f64;
                open.iter()
                    .map(|&k| {
                        let s = similarity(&predicted, &candidates[k].keypoints, area, tolerance, config);
                        if s >= config.min_similarity { s } else { 0.0 }
                    })
                    .collect()
            })
            .collect();
        let mut candidate_taken = vec![false; candidates.len()];
        for (row, column) in assign(&weights).into_iter().enumerate() {
            if let Some(column) = column {
                pairs.push((live[row], open[column]));
            }
        }
        for &(_, k) in &pairs {
            candidate_taken[k] = true;
        }

        // Updates after all predictions were made from the previous frame's state.
        for (t, k) in pairs {
            tracks[t].update(frame, &candidates[k], config);
            // An id keeps the track it first named: a second pose with the same id in one
            // frame (a pose-model glitch) must not take it over.
            if let Some(id) = candidates[k].source_track {
                by_source.entry(id).or_insert(t);
            }
        }

        // 3. Births.
        for (_, candidate) in candidates.iter().enumerate().filter(|&(k, _)| !candidate_taken[k]) {
            if let Some(id) = candidate.source_track {
                by_source.entry(id).or_insert(tracks.len());
            }
            tracks.push(Track::start(frame, candidate));
        }
    }
    tracks.into_iter().map(|t| t.record).collect()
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
fn mean_displacement(from: &Keypoints, to: &Keypoints, threshold: f32) -> Option<[f64; 2]> {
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

    fn pose_at(x: f32, y: f32) -> Keypoints {
        std::array::from_fn(|j| [x + 3.0 * j as f32, y + 10.0 * j as f32, 0.9])
    }

    fn candidate(index: usize, x: f32, source: Option<u64>) -> Candidate {
        Candidate { index, keypoints: pose_at(x, 100.0), source_track: source }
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
        let tracks = track(&frames, &c);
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
        let tracks = track(&frames, &c);
        assert_eq!(tracks.len(), 2);
        assert_eq!(tracks[0].detections, vec![(0, 0), (1, 0), (2, 1), (3, 0), (4, 0), (5, 0)]);
        assert_eq!(tracks[1].detections, vec![(2, 0)]);
    }
}
