//! After stitching: a short track seen only while a longer one was unseen, where that one would
//! have been, is the same person — someone half hidden by a companion at a turn, whom the
//! detector posed apart for a while. Neither of its ends need pass the stitch's gate (at a turn
//! the velocities change, and the poses at the ends are merged with the companion's); what
//! decides is that every pose of it lies on the line between the longer track's last pose before
//! its gap and first pose after, within the tolerance the stitch grants at that distance from
//! the nearer end, and that the colours agree.

use super::AssociateConfig;
use super::appearance::{self, Appearance};
use super::poses::{Keypoints, extent_area};
use super::tracker::{TrackRecord, oriented, oriented_similarity};

/// `tracks` with every track that fits into a gap of another (see the module documentation)
/// moved into it; `window` is the colour window in detections. Tracks are tried shortest first,
/// each into the longest track that takes it.
pub(super) fn fill_gaps(
    mut tracks: Vec<TrackRecord>,
    config: &AssociateConfig,
    window: usize,
) -> Vec<TrackRecord> {
    let mut order: Vec<usize> = (0..tracks.len()).collect();
    order.sort_by_key(|&i| (tracks[i].detections.len(), tracks[i].detections[0].0));
    let mut gone = vec![false; tracks.len()];
    for &b in &order {
        let host = (0..tracks.len())
            .filter(|&a| a != b && !gone[a] && tracks[a].detections.len() > tracks[b].detections.len())
            .filter_map(|a| {
                fits(&tracks[a], &tracks[b], config, window).map(|(gap, mirror)| (a, gap, mirror))
            })
            .max_by_key(|&(a, _, _)| (tracks[a].detections.len(), std::cmp::Reverse(a)));
        if let Some((a, gap, mirror)) = host {
            let guest = std::mem::take(&mut tracks[b]);
            gone[b] = true;
            insert(&mut tracks[a], guest, gap, mirror);
        }
    }
    tracks.into_iter().zip(gone).filter(|(_, g)| !g).map(|(t, _)| t).collect()
}

/// Where `guest` fits into a gap of `host`: the index of the host's first detection after the
/// gap, and whether the guest is mirrored to the host.
fn fits(
    host: &TrackRecord,
    guest: &TrackRecord,
    config: &AssociateConfig,
    window: usize,
) -> Option<(usize, bool)> {
    let (first, last) = (guest.detections[0].0, guest.detections.last()?.0);
    let after = host.detections.iter().position(|d| d.0 > last)?;
    if after == 0 || host.detections[after - 1].0 >= first {
        return None; // not wholly inside one gap
    }
    let (before, resumed) = (&host.keypoints[after - 1], &host.keypoints[after]);
    let (t0, t1) = (host.detections[after - 1].0 as f64, host.detections[after].0 as f64);
    if let (Some(a), Some(b)) =
        (colours(&host.appearances, after, window), colours(&guest.appearances, 0, window))
        && appearance::distance_apart(&a, &b) > config.appearance_change
    {
        return None;
    }
    let area =
        extent_area(before, config.joint_confidence).max(extent_area(resumed, config.joint_confidence));
    let (mut sum, mut mirrored) = (0.0, 0usize);
    for (&(frame, _), pose) in guest.detections.iter().zip(&guest.keypoints) {
        let t = frame as f64;
        let expected = between(before, resumed, (t - t0) / (t1 - t0), config.joint_confidence);
        let steps = (t - t0).min(t1 - t);
        let tolerance = 1.0 + config.stitch_tolerance_growth * (steps - 1.0).max(0.0);
        let (s, mirror) = oriented_similarity(&expected, pose, area, tolerance, config);
        sum += s;
        mirrored += usize::from(mirror);
    }
    let n = guest.detections.len();
    (sum / n as f64 >= config.min_similarity).then_some((after, 2 * mirrored > n))
}

/// The keypoints confident in both `a` and `b`, a fraction `f` of the way from `a` to `b`; the
/// others unconfident.
fn between(a: &Keypoints, b: &Keypoints, f: f64, threshold: f32) -> Keypoints {
    std::array::from_fn(|j| {
        let (p, q) = (a[j], b[j]);
        if p[2] > threshold && q[2] > threshold {
            let f = f as f32;
            [p[0] + f * (q[0] - p[0]), p[1] + f * (q[1] - p[1]), p[2].min(q[2])]
        } else {
            [p[0], p[1], 0.0]
        }
    })
}

/// The median colours of the described poses nearest detection `at` (at most `window` of them,
/// from `at` backwards and forwards alike).
pub(super) fn colours(appearances: &[Option<Appearance>], at: usize, window: usize) -> Option<Appearance> {
    let mut near: Vec<(usize, &Appearance)> =
        appearances.iter().enumerate().filter_map(|(i, a)| a.as_ref().map(|a| (i.abs_diff(at), a))).collect();
    near.sort_by_key(|&(d, _)| d);
    let described: Vec<&Appearance> = near.into_iter().take(window).map(|(_, a)| a).collect();
    (described.len() >= appearance::MIN_WINDOW.min(appearances.iter().flatten().count()))
        .then(|| appearance::median(&described))
        .flatten()
}

/// `guest`'s detections put into `host` before its detection `at`.
fn insert(host: &mut TrackRecord, guest: TrackRecord, at: usize, mirror: bool) {
    let n = guest.detections.len();
    host.detections.splice(at..at, guest.detections);
    host.keypoints.splice(at..at, guest.keypoints.iter().map(|k| oriented(k, mirror)));
    host.mirrored.splice(at..at, guest.mirrored.iter().map(|&m| m ^ mirror));
    host.appearances.splice(at..at, guest.appearances);
    host.gaps_bridged = host.detections.windows(2).filter(|d| d[1].0 - d[0].0 > 1).count();
    for id in guest.source_tracks {
        if !host.source_tracks.contains(&id) {
            host.source_tracks.push(id);
        }
    }
    debug_assert!(host.detections.windows(2).all(|d| d[0].0 < d[1].0), "{n} detections out of order");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::associate::appearance::tests::dressed;
    use crate::associate::walk_through::tests::walker;

    /// A 48-px walker's track at `frames`, at x = `x(frame)`, in `colours`.
    fn seen(
        frames: impl Iterator<Item = usize>,
        x: impl Fn(usize) -> f32,
        colours: Option<Appearance>,
    ) -> TrackRecord {
        let detections: Vec<(usize, usize)> = frames.map(|t| (t, 0)).collect();
        let n = detections.len();
        TrackRecord {
            keypoints: detections.iter().map(|&(t, _)| walker(x(t), 200.0, 48.0, 0.0)).collect(),
            detections,
            mirrored: vec![false; n],
            appearances: vec![colours; n],
            source_tracks: vec![],
            gaps_bridged: 0,
        }
    }

    /// Someone seen in frames 0–19 and 40–59 (one track, its gap bridged), walking from x = 100
    /// to 160, and a short track in frames `during` at `x` in `colours`.
    fn gap_and(during: std::ops::Range<usize>, x: f32, colours: Option<Appearance>) -> Vec<TrackRecord> {
        let red = Some(dressed(0, 5));
        let host = seen((0..20).chain(40..60), |t| 100.0 + t as f32, red);
        vec![host, seen(during, |_| x, colours)]
    }

    #[test]
    fn a_track_seen_only_in_anothers_gap_where_he_would_be_is_him() {
        let c = AssociateConfig::default();
        let red = Some(dressed(0, 5));
        // Standing about where the line between the gap's ends puts him (x 120–139).
        let filled = fill_gaps(gap_and(22..38, 128.0, red), &c, 8);
        assert_eq!(filled.len(), 1);
        assert_eq!(filled[0].detections.len(), 56);
        assert!(filled[0].detections.windows(2).all(|d| d[0].0 < d[1].0));
        assert_eq!(filled[0].gaps_bridged, 2);
        // Someone 60 px away, someone seen beyond the gap, or someone in other clothes: apart.
        assert_eq!(fill_gaps(gap_and(22..38, 188.0, red), &c, 8).len(), 2);
        assert_eq!(fill_gaps(gap_and(22..45, 128.0, red), &c, 8).len(), 2);
        assert_eq!(fill_gaps(gap_and(22..38, 128.0, Some(dressed(9, 9))), &c, 8).len(), 2);
    }
}
