//! Association: from per-frame detections to a fixed set of people, each with one record per
//! frame (DESIGN.md §1, "Association"; the reference's §5).
//!
//! ```text
//! poses ─filter─▶ candidates ─track─▶ tracks ─drop short─▶ people
//!                                                 │
//!           bodies ─project, match (pose_index, Hungarian)─▶ per person-frame body, fills, β̂
//!           masks  ─max-vote of confident keypoints──────────▶ per person-frame instances
//!           keypoints ─1€ forward-backward─────────────────▶ smoothed 2D targets
//! ```
//!
//! * `poses`: which 2D poses count (confident keypoints, size);
//! * `tracker`: the tracker (tracker ids, swap-tolerant OKS + constant velocity + Hungarian, gaps,
//!   duplicates), then the splits where a track's colours change;
//! * `stitch`: joining tracks whose end and start agree;
//! * `appearance`: people's colours (from perception), which split a track where they change for
//!   good and veto stitches between unlike ends;
//! * `walk_through`: the stitch for someone who walked behind a post (an end cut short, the
//!   feet on one line at one speed);
//! * `in_gap`: a short track seen only in a longer one's gap, where that person would be, moved
//!   into it;
//! * `sides`: the detector's left and right kept where the tracker's mirroring lasts (a turn
//!   while unseen, not a swap);
//! * `bodies`: projecting regressor bodies with their cameras and matching them to people;
//! * `masks`: instance max-vote and mask morphology;
//! * `refine`: smoothing, filling frames without observations, β̂;
//! * `coast`: a person the detector missed in the clip's last (or first) frames carried to its
//!   end while they would still be in the picture;
//! * [`Tracks`]: the result, `tracks.json` and the summary line.
//!
//! Deviations from the reference, each for a stated bug or limit of it: frames without a 2D pose
//! keep interpolated keypoints with confidence 0 instead of a copy at confidence 0.502 that acts
//! as a real target (its trap 5); filled bodies carry a flag instead of a magic validity 0.51;
//! the 1€ step is a constant 1/fps instead of the growing i/fps (trap 9); the tracker uses a
//! similarity gate instead of accepting a match only below 3·Δt·|velocity| (which never accepts
//! a still person); bodies are matched with a distance gate instead of always.

mod appearance;
mod assign;
pub mod bodies;
mod coast;
mod config;
mod error;
mod in_gap;
mod interleaved;
mod masks;
pub mod poses;
mod refine;
mod sides;
mod stitch;
mod tracker;
mod tracks;
mod walk_through;

pub use bodies::{BodyProjector, ProjectedKeypoints};
pub use config::AssociateConfig;
pub use error::AssociateError;
pub use poses::Keypoints;
pub use tracks::{Counts, Person, PersonCounts, PersonFrame, TRACKS_FORMAT, TRACKS_VERSION, Tracks};

use crate::body::BodyModel;
use crate::observe::Observations;

use bodies::Observed;
use poses::extent;

/// The fewest frames a track must be observed in to be kept: `min_track_fraction` of the video
/// or `min_track_seconds` of it (at `fps`, which the cache check keeps positive), whichever is
/// fewer, and at least one.
fn min_track_frames(config: &AssociateConfig, num_frames: usize, fps: f64) -> usize {
    let of_video = (config.min_track_fraction * num_frames as f64).ceil();
    let of_seconds = (config.min_track_seconds * fps).ceil();
    (of_video.min(of_seconds) as usize).max(1)
}

/// Whether a track is observed in at least `min_track_density` of the frames from its first
/// pose to its last.
fn dense_enough(track: &tracker::TrackRecord, config: &AssociateConfig) -> bool {
    match (track.detections.first(), track.detections.last()) {
        (Some(first), Some(last)) => {
            track.detections.len() as f64 >= config.min_track_density * (last.0 - first.0 + 1) as f64
        }
        _ => false,
    }
}

/// Tracks the people of a video and gives each, per frame, 2D keypoints, a regressor body and
/// mask instances. Bodies and masks may be absent from the cache; 2D poses may not.
pub fn associate(
    obs: &Observations,
    model: &BodyModel,
    config: &AssociateConfig,
) -> Result<Tracks, AssociateError> {
    let num_frames = obs.meta.num_frames;
    check_cache(obs)?;
    let poses: usize = obs.detections.iter().map(|d| d.poses.len()).sum();
    if poses == 0 {
        return Err(AssociateError::NoPoses);
    }

    // 1. Track; keep the tracks seen often enough.
    let (candidates, poses_rejected) = poses::candidates(obs, config)?;
    let tracking = tracker::track(&candidates, config, obs.meta.fps);
    let colour_splits = tracking.colour_splits;
    let (all_tracks, poses_rejected) = (tracking.tracks, poses_rejected + tracking.duplicates);
    let min_frames = min_track_frames(config, num_frames, obs.meta.fps);
    let (kept, short): (Vec<_>, Vec<_>) =
        all_tracks.iter().partition(|t| t.detections.len() >= min_frames && dense_enough(t, config));
    let observed: Vec<Observed> = kept
        .iter()
        .map(|track| {
            let mut frames: Observed = vec![None; num_frames];
            for (i, &(frame, index)) in track.detections.iter().enumerate() {
                // Left/right swaps of the detector mirrored back, if so configured.
                let keypoints = if config.unswap_left_right {
                    track.keypoints[i]
                } else {
                    candidates[frame]
                        .iter()
                        .find(|c| c.index == index)
                        .map_or(track.keypoints[i], |c| c.keypoints)
                };
                frames[frame] = Some((index, keypoints));
            }
            frames
        })
        .collect();

    // 2. Bodies.
    let projector = BodyProjector::new(model, &obs.meta, config)?;
    let (body_matches, bodies_dropped) = bodies::match_bodies(obs, &projector, &observed, config)?;

    // 3. Masks.
    let (instances, instances_dropped) = masks::vote_instances(obs, &observed, config.joint_confidence);

    // 4. Per person: smoothed keypoints, bodies (filled where missing), β̂, masks.
    let people = kept
        .iter()
        .enumerate()
        .map(|(id, track)| person(id, track, &observed[id], &body_matches[id], &instances[id], obs, config))
        .collect();

    let counts = Counts {
        poses,
        poses_rejected,
        tracks: all_tracks.len(),
        tracks_dropped: short.len(),
        poses_in_dropped_tracks: short.iter().map(|t| t.detections.len()).sum(),
        bodies: obs.detections.iter().map(|d| d.bodies.len()).sum(),
        bodies_dropped,
        instances: if obs.masks.is_some() {
            obs.detections.iter().map(|d| d.instances.len()).sum()
        } else {
            0
        },
        instances_dropped,
        colour_splits,
    };
    Ok(Tracks {
        num_frames,
        fps: obs.meta.fps,
        width: obs.meta.width,
        height: obs.meta.height,
        background_erode_px: config.background_erode_px,
        regressor_betas_used: projector.uses_regressor_betas(),
        people,
        counts,
    })
}

/// One person's records from its track, observed poses, matched bodies and mask instances.
fn person(
    id: usize,
    track: &tracker::TrackRecord,
    observed: &Observed,
    matches: &[Option<bodies::BodyMatch>],
    instances: &[Vec<u8>],
    obs: &Observations,
    config: &AssociateConfig,
) -> Person {
    let size = (obs.meta.width, obs.meta.height);
    let mut keypoints = refine::keypoint_sequence(
        observed,
        size,
        obs.meta.fps,
        config.joint_confidence,
        config.keypoint_filter,
    );
    let (carried_before, carried_after) = coast::carry(observed, &mut keypoints, size, obs.meta.fps, config);
    let body_of = |frame: usize| matches[frame].map(|m| &obs.detections[frame].bodies[m.body]);
    let has_body: Vec<bool> = matches.iter().map(Option::is_some).collect();
    // Bodies are filled in only between the first and the last frame the person is seen in (or
    // carried to, at the clip's ends: `coast`): the fit must not invent someone before they walk
    // in or after they have left.
    let first_seen = observed.iter().position(Option::is_some).map(|t| t - carried_before);
    let last_seen = observed.iter().rposition(Option::is_some).map(|t| t + carried_after);
    let in_view = |frame: usize| first_seen.zip(last_seen).is_some_and(|(a, b)| (a..=b).contains(&frame));
    let source_frame: Vec<Option<usize>> = refine::nearest_with_body(&has_body)
        .into_iter()
        .enumerate()
        .map(|(frame, from)| from.filter(|_| in_view(frame)))
        .collect();

    let matched_betas = |only_confident: bool| -> Vec<Vec<f32>> {
        (0..matches.len())
            .filter(|&frame| matches[frame].is_some_and(|m| m.confident || !only_confident))
            .filter_map(|frame| body_of(frame).map(|b| b.betas.clone()))
            .collect()
    };
    let confident = matched_betas(true);
    // β̂ from the confident matches, from all matches when there are none.
    let betas = if confident.is_empty() {
        refine::geometric_median(&matched_betas(false))
    } else {
        refine::geometric_median(&confident)
    };

    let frames: Vec<PersonFrame> = (0..matches.len())
        .map(|frame| {
            let seen = observed[frame].as_ref();
            let bbox = match seen {
                Some((index, _)) => obs.detections[frame].poses[*index].bbox,
                None => extent(&keypoints[frame].map(|[x, y, _]| [x, y, 1.0]), 0.0).unwrap_or([0.0; 4]),
            };
            let from = source_frame[frame];
            PersonFrame {
                valid: seen.is_some(),
                detection: seen.map(|(index, _)| *index),
                keypoints: keypoints[frame],
                bbox,
                body: from.and_then(body_of).cloned(),
                body_filled: from.is_some_and(|f| f != frame),
                body_frame: from,
                body_distance_px: matches[frame].and_then(|m| m.distance_px).map(|d| d as f32),
                instances: instances[frame].clone(),
            }
        })
        .collect();
    let counts = PersonCounts {
        frames_observed: track.detections.len(),
        gaps_bridged: track.gaps_bridged,
        bodies_matched: has_body.iter().filter(|&&b| b).count(),
        bodies_confident: confident.len(),
        bodies_filled: frames.iter().filter(|f| f.body_filled).count(),
        frames_with_mask: frames.iter().filter(|f| !f.instances.is_empty()).count(),
    };
    Person { id, source_tracks: track.source_tracks.clone(), betas, frames, counts }
}

fn check_cache(obs: &Observations) -> Result<(), AssociateError> {
    let expected = obs.meta.num_frames;
    if obs.detections.len() != expected {
        return Err(AssociateError::FrameCount { expected, found: obs.detections.len() });
    }
    if !(obs.meta.fps.is_finite() && obs.meta.fps > 0.0) {
        return Err(AssociateError::FrameRate { fps: obs.meta.fps });
    }
    if let Some(masks) = &obs.masks
        && masks.dim().0 != expected
    {
        return Err(AssociateError::MaskFrames { expected, found: masks.dim().0 });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_track_is_kept_from_an_eighth_of_the_video_or_two_seconds_whichever_is_fewer() {
        let config = AssociateConfig::default();
        // The street clip: 400 frames at 10 fps — an eighth would be 50 frames (5 s).
        assert_eq!(min_track_frames(&config, 400, 10.0), 20);
        // A short synthetic scene: an eighth, as the reference.
        assert_eq!(min_track_frames(&config, 24, 30.0), 3);
        // A minute at 30 fps: two seconds, not 7.5.
        assert_eq!(min_track_frames(&config, 1800, 30.0), 60);
        assert_eq!(min_track_frames(&config, 1, 30.0), 1);
    }

    #[test]
    fn a_track_seen_in_under_a_third_of_its_span_is_not_kept() {
        let config = AssociateConfig::default();
        let seen = |frames: &[usize]| tracker::TrackRecord {
            detections: frames.iter().map(|&t| (t, 0)).collect(),
            ..Default::default()
        };
        // 22 poses over 108 frames (the street clip's chain of fragments): not a person.
        let chain: Vec<usize> = (40..52).chain(103..106).chain(141..148).collect();
        assert!(!dense_enough(&seen(&chain), &config));
        // Seen in half of its frames (bursts of misses), or throughout: kept.
        assert!(dense_enough(&seen(&(0..100).step_by(2).collect::<Vec<_>>()), &config));
        assert!(dense_enough(&seen(&(10..30).collect::<Vec<_>>()), &config));
        assert!(!dense_enough(&seen(&[]), &config));
    }
}
