//! The offline pass after the online tracker (`tracker`): a track's end and a later track's
//! start (at most `max_stitch_gap_frames` apart) are paired by Hungarian assignment on the
//! similarity of the end carried forward by its velocity to the start (or the start carried back
//! to the end), gated by their velocities' agreement, and paired tracks are joined. This repairs
//! what the greedy online pass cannot: a track born because one pose looked unlike its person
//! (an odd pose, an occlusion) while the person's track waited, and gaps longer than
//! `max_gap_frames`. Two more rules: the walk-through stitch (`walk_through`) for someone cut
//! short by a post, and the colours' veto (`appearance`): ends in other clothes are never joined.

use super::AssociateConfig;
use super::appearance::{self, Appearance};
use super::assign::assign;
use super::poses::{Keypoints, extent_area};
use super::tracker::{TrackRecord, mean_displacement, oriented, oriented_similarity};
use super::walk_through::{self, Stride};

/// Detections at either end of a track from which its velocity is estimated.
const VELOCITY_WINDOW: usize = 10;

/// The frames a velocity must span to be trusted.
const MIN_VELOCITY_FRAMES: f64 = 3.0;

/// How far apart the two ends' velocities may be (the σ of a Gaussian weight), as a fraction of
/// the person's scale per frame, at [`VELOCITY_REFERENCE_FPS`].
const VELOCITY_SIGMA: f64 = 0.02;

/// The frame rate [`VELOCITY_SIGMA`] holds for. The velocities are means over
/// [`VELOCITY_WINDOW`] detections, which span more of the walk the lower the frame rate (a whole
/// second at 10 fps): someone who slows down and turns changes their velocity more between the
/// windows. So σ grows with the square root of the windows' duration, √(30 / fps) — at 10 fps
/// 1.73 × as loose. Chosen on the street clip (10 fps), where a man who turns at the far end of the
/// street (mean velocities 1.64 → 0.35 px a frame across a one-frame gap) was two people with
/// σ as at 30 fps, while a man walking the other way past the same place (3.0 against 1.7 px a
/// frame in the opposite direction) must stay apart: he joined at 3 × σ. The synthetic scenes run
/// at 30 fps, where nothing changes.
const VELOCITY_REFERENCE_FPS: f64 = 30.0;

/// One end of a track, as stitching sees it.
struct End {
    frame: usize,
    /// Per keypoint, its observation nearest the end within the window, moved by the velocity
    /// to `frame`.
    keypoints: Keypoints,
    /// Pixels per frame, forward in time.
    velocity: [f64; 2],
    /// Whether the velocity is measured over [`MIN_VELOCITY_FRAMES`] at least (else it is zero).
    moving: bool,
    area: f64,
    /// How the person walks at this end, for the walk-through rule ([`walk_through`]).
    stride: Option<Stride>,
    /// The median colours of the (at most a colour window of) described poses nearest the end.
    appearance: Option<Appearance>,
}

/// The first (`first`) or last detections' pose, velocity and scale.
fn end_of(record: &TrackRecord, first: bool, colour_window: usize, config: &AssociateConfig) -> End {
    let n = record.detections.len();
    let window = VELOCITY_WINDOW.min(n);
    let range = if first { 0..window } else { n - window..n };
    let (mut motion, mut steps) = ([0.0; 2], 0.0);
    for i in range.clone().skip(1) {
        if let Some([dx, dy]) =
            mean_displacement(&record.keypoints[i - 1], &record.keypoints[i], config.joint_confidence)
        {
            motion[0] += dx;
            motion[1] += dy;
            steps += (record.detections[i].0 - record.detections[i - 1].0) as f64;
        }
    }
    // A velocity from a step or two is a pose's jitter: carried across a gap of seconds it points
    // anywhere (on the street clip a two-pose fragment's one step, carried 2 s, landed on a
    // stranger). Such an end stays where it was seen.
    let moving = steps >= MIN_VELOCITY_FRAMES;
    let velocity = if moving { motion.map(|m| m / steps) } else { [0.0; 2] };
    let frame = record.detections[if first { 0 } else { n - 1 }].0;
    // Nearest the end first, so the first confident observation of a keypoint is the one kept.
    let order: Vec<usize> = if first { range.clone().collect() } else { range.clone().rev().collect() };
    let mut keypoints = [[0.0f32; 3]; 17];
    for &i in &order {
        let steps = frame as f64 - record.detections[i].0 as f64;
        for (j, k) in record.keypoints[i].iter().enumerate() {
            if keypoints[j][2] <= config.joint_confidence && k[2] > config.joint_confidence {
                keypoints[j] =
                    [k[0] + (velocity[0] * steps) as f32, k[1] + (velocity[1] * steps) as f32, k[2]];
            }
        }
    }
    let area = extent_area(&keypoints, config.joint_confidence);
    let window_frames: Vec<usize> = record.detections[range.clone()].iter().map(|d| d.0).collect();
    let stride =
        walk_through::stride(&window_frames, &record.keypoints[range], config.joint_confidence, !first);
    let described: Vec<&Appearance> = if first {
        record.appearances.iter().flatten().take(colour_window).collect()
    } else {
        record.appearances.iter().rev().flatten().take(colour_window).collect()
    };
    // A fragment of a pose or two is judged by what it has: wrongly kept apart it loses a pose
    // or two, wrongly joined it bridges its neighbour to whoever it was.
    let whole_track = record.appearances.iter().flatten().count();
    let appearance = if described.len() >= appearance::MIN_WINDOW.min(whole_track) {
        appearance::median(&described)
    } else {
        None
    };
    End { frame, keypoints, velocity, moving, area, stride, appearance }
}

/// The offline pass of the module documentation: joins tracks whose end and start agree.
/// `window` is the colour window in frames, `fps` the video's frame rate.
pub(super) fn stitch(
    records: Vec<TrackRecord>,
    config: &AssociateConfig,
    window: usize,
    fps: f64,
) -> Vec<TrackRecord> {
    let velocity_sigma = VELOCITY_SIGMA * (VELOCITY_REFERENCE_FPS / fps).sqrt();
    let ends: Vec<End> = records.iter().map(|r| end_of(r, false, window, config)).collect();
    let starts: Vec<End> = records.iter().map(|r| end_of(r, true, window, config)).collect();
    // weights[i][j]: track i's end followed by track j's start; and whether j is mirrored to i.
    let scored: Vec<Vec<(f64, bool)>> = ends
        .iter()
        .map(|end| {
            starts
                .iter()
                .map(|start| {
                    if start.frame <= end.frame || start.frame - end.frame - 1 > config.max_stitch_gap_frames
                    {
                        return (0.0, false);
                    }
                    if let (Some(a), Some(b)) = (&end.appearance, &start.appearance)
                        && appearance::distance_apart(a, b) > config.appearance_change
                    {
                        return (0.0, false); // other clothes: someone else
                    }
                    let steps = (start.frame - end.frame) as f64;
                    let tolerance = 1.0 + config.stitch_tolerance_growth * (steps - 1.0);
                    let area = end.area.max(start.area);
                    let forward = shifted(&end.keypoints, end.velocity, steps);
                    let ahead = oriented_similarity(&forward, &start.keypoints, area, tolerance, config);
                    let backward = shifted(&start.keypoints, start.velocity, -steps);
                    let behind = oriented_similarity(&end.keypoints, &backward, area, tolerance, config);
                    let (s, mirror) = if ahead.0 >= behind.0 { ahead } else { behind };
                    // Velocities must agree too (people crossing move apart), the more loosely
                    // the longer the gap: σ = 2 % of the person's scale per frame at 30 fps
                    // (see `VELOCITY_REFERENCE_FPS`), growing.
                    let agreement = if end.moving && start.moving {
                        let dv2 = (end.velocity[0] - start.velocity[0]).powi(2)
                            + (end.velocity[1] - start.velocity[1]).powi(2);
                        let sigma = velocity_sigma * area.sqrt() * tolerance;
                        (-dv2 / (2.0 * sigma * sigma)).exp()
                    } else {
                        1.0
                    };
                    let mut s = s * agreement;
                    // Someone who walked behind a post: see `walk_through`.
                    let unseen = start.frame - end.frame - 1;
                    if config.walk_through_max_gap_frames > 0
                        && unseen <= config.walk_through_max_gap_frames
                        && let (Some(a), Some(b)) = (&end.stride, &start.stride)
                    {
                        s = s.max(walk_through::similarity(a, b));
                    }
                    (if s >= config.min_similarity { s / (tolerance * tolerance) } else { 0.0 }, mirror)
                })
                .collect()
        })
        .collect();
    let weights: Vec<Vec<f64>> = scored.iter().map(|row| row.iter().map(|w| w.0).collect()).collect();
    let mut next: Vec<Option<(usize, bool)>> = vec![None; records.len()];
    let mut has_previous = vec![false; records.len()];
    for (i, j) in assign(&weights).into_iter().enumerate() {
        if let Some(j) = j {
            next[i] = Some((j, scored[i][j].1));
            has_previous[j] = true;
        }
    }
    // Chains run forward in time (every link starts after it ends), so they have no cycles.
    let mut slots: Vec<Option<TrackRecord>> = records.into_iter().map(Some).collect();
    let mut out: Vec<TrackRecord> = Vec::new();
    for head in 0..slots.len() {
        if has_previous[head] {
            continue;
        }
        let mut joined = slots[head].take().expect("each track is in one chain");
        let (mut link, mut flip) = (next[head], false);
        while let Some((j, mirror)) = link {
            let part = slots[j].take().expect("each track is in one chain");
            flip ^= mirror;
            let gap = part.detections[0].0 - joined.detections.last().expect("tracks are not empty").0;
            joined.gaps_bridged += part.gaps_bridged + usize::from(gap > 1);
            joined.detections.extend(part.detections);
            joined.keypoints.extend(part.keypoints.iter().map(|k| oriented(k, flip)));
            joined.mirrored.extend(part.mirrored.iter().map(|&m| m ^ flip));
            joined.appearances.extend(part.appearances);
            for id in part.source_tracks {
                if !joined.source_tracks.contains(&id) {
                    joined.source_tracks.push(id);
                }
            }
            link = next[j];
        }
        // A track that began on a swapped pose is set right by `sides`, with every other run
        // of mirrored poses.
        out.push(joined);
    }
    out.sort_by_key(|r| r.detections[0].0);
    out
}

/// `keypoints` moved by `velocity` (pixels per frame) over `steps` frames.
fn shifted(keypoints: &Keypoints, velocity: [f64; 2], steps: f64) -> Keypoints {
    let (dx, dy) = ((velocity[0] * steps) as f32, (velocity[1] * steps) as f32);
    keypoints.map(|[x, y, c]| [x + dx, y + dy, c])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::associate::walk_through::tests::walker;

    /// A track of a 48-px walker seen at `frames`, at x = `x0` + `speed` × (frame − first).
    fn walking(frames: std::ops::Range<usize>, x0: f32, speed: f32) -> TrackRecord {
        let first = frames.start;
        let keypoints: Vec<Keypoints> =
            frames.clone().map(|t| walker(x0 + speed * (t - first) as f32, 200.0, 48.0, 0.0)).collect();
        TrackRecord {
            detections: frames.map(|t| (t, 0)).collect(),
            mirrored: vec![false; keypoints.len()],
            appearances: vec![None; keypoints.len()],
            keypoints,
            source_tracks: vec![],
            gaps_bridged: 0,
        }
    }

    /// Frames 0–19 someone walking at 1.6 px a frame; frame 20 unseen; from frame 21 someone
    /// moving at `speed` from where he would be — the same man slowing down to turn when `speed` is
    /// a little above 0.
    fn slowing_down(speed: f32) -> Vec<TrackRecord> {
        let walked = walking(0..20, 100.0, 1.6);
        let on = 100.0 + 1.6 * 20.0 + speed;
        vec![walked, walking(21..41, on, speed)]
    }

    #[test]
    fn a_walker_who_slows_down_to_turn_is_joined_at_a_low_frame_rate_only() {
        let c = AssociateConfig { walk_through_max_gap_frames: 0, ..AssociateConfig::default() };
        // At 10 fps his velocity windows span two seconds of walking; at 30 fps the same change
        // of velocity happens three times as fast: someone else.
        assert_eq!(stitch(slowing_down(0.35), &c, 8, 10.0).len(), 1);
        assert_eq!(stitch(slowing_down(0.35), &c, 8, 30.0).len(), 2);
        // Someone walking the other way (1 px a frame) from where he would be is someone else
        // (a σ three times as loose at 10 fps would join him).
        assert_eq!(stitch(slowing_down(-1.0), &c, 8, 10.0).len(), 2);
        // Keeping his pace he is one at both.
        assert_eq!(stitch(slowing_down(1.6), &c, 8, 30.0).len(), 1);
    }

    #[test]
    fn a_fragment_of_two_poses_is_not_carried_by_its_one_step() {
        let c = AssociateConfig { walk_through_max_gap_frames: 0, ..AssociateConfig::default() };
        // Two poses 2 px apart; 20 frames later someone walks in fast from where that one step,
        // carried on, would have put him, and was 140 px away 20 frames before.
        let fragment = walking(0..2, 100.0, -2.0);
        let stranger = walking(22..40, 100.0 - 2.0 * 21.0, -7.0);
        assert_eq!(stitch(vec![fragment.clone(), stranger], &c, 8, 10.0).len(), 2);
        // Standing where the fragment stood, he is the same man.
        let standing = walking(22..40, 98.0, 0.0);
        assert_eq!(stitch(vec![fragment, standing], &c, 8, 10.0).len(), 1);
    }
}
