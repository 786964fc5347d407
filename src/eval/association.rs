//! Association against ground truth, in the image, before any fit: whom the tracks follow. The
//! metrics ([`evaluate_tracks`]) of `mocap bench associate` and of the association tests, and the
//! bench's table ([`markdown`]).
//!
//! A tracked person-frame (an observed pose) belongs to the true person whose exact keypoints
//! (`keypoints_px`) are nearest on average over the pose's confident keypoints (left/right
//! mirrored or not, whichever is nearer: a swapped pose is still its person's), if that person
//! has at least [`MIN_VISIBLE`] visible keypoints in the frame and the distance is below
//! [`OWNER_FRACTION`] of their keypoint height (else the pose is a false detection, or a person
//! too hidden to judge, and is not counted). Then:
//! * identity switches: a track's true owner changes between consecutive counted frames (a
//!   track that jumps to someone else; two people exchanging identities count 2), plus a true
//!   person's track changing back to one it had before (two tracks taking turns on one person);
//!   a true person's track changing to a new one that covers only them is a fragment, not a
//!   switch;
//! * fragments: per true person, the distinct tracks covering them − 1, summed;
//! * uncovered: true person-frames in view (≥ [`MIN_VISIBLE`] keypoints) that no track's pose
//!   belongs to — missed by the detector, rejected, or in a dropped track;
//! * sides swapped: counted poses whose tracked keypoints (as association hands them to the
//!   fit, mirrored back where it judged the detector swapped them) have left and right the wrong
//!   way round — nearer their owner mirrored than as they are, by [`SIDES_MARGIN`] of the
//!   owner's height (a side view is about as near either way and is not counted). The fit must
//!   turn such a body round to follow them.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::associate::Tracks;
use crate::observe::Observations;
use crate::synth::Truth;

/// A keypoint above this confidence takes part in finding a pose's owner.
pub const CONFIDENT: f32 = 0.5;
/// A pose belongs to its nearest true person when nearer than this fraction of their height.
pub const OWNER_FRACTION: f64 = 0.25;
/// A true person-frame is in view when at least this many keypoints are visible.
pub const MIN_VISIBLE: usize = 4;
/// A tracked pose has its sides swapped when it is nearer its owner mirrored by this fraction of
/// the owner's keypoint height.
pub const SIDES_MARGIN: f64 = 0.05;

/// COCO-17 with left and right exchanged.
const MIRROR: [usize; 17] = [0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15];

/// How one scene's tracks follow its true people (see the module documentation).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct AssociationMetrics {
    /// The tracked people association made, and the true people of the scene.
    pub tracks: usize,
    pub true_people: usize,
    pub identity_switches: usize,
    pub fragments: usize,
    /// True person-frames in view, and those no track covers.
    pub in_view: usize,
    pub uncovered: usize,
    /// Tracked poses that belong to a true person, and those that belong to none.
    pub counted: usize,
    pub unowned: usize,
    /// Counted poses handed on with left and right the wrong way round.
    pub sides_swapped: usize,
}

impl AssociationMetrics {
    /// The share of the true person-frames in view that a track covers (1 with none in view).
    pub fn covered(&self) -> f64 {
        if self.in_view == 0 { 1.0 } else { 1.0 - self.uncovered as f64 / self.in_view as f64 }
    }
}

/// Scores `tracks`, made from `obs`, against the truth of the scene `obs` was synthesised from.
pub fn evaluate_tracks(obs: &Observations, truth: &Truth, tracks: &Tracks) -> AssociationMetrics {
    let frames = tracks.num_frames.min(obs.detections.len()).min(truth.frames.len());
    // owners[p][t]: the true owner of tracked person p's pose in frame t.
    let owners: Vec<Vec<Option<usize>>> = tracks
        .people
        .iter()
        .map(|person| {
            (0..frames)
                .map(|t| {
                    let index = person.frames.get(t)?.detection?;
                    owner(&obs.detections[t].poses.get(index)?.keypoints, truth, t)
                })
                .collect()
        })
        .collect();
    let mut metrics = AssociationMetrics {
        tracks: tracks.people.len(),
        true_people: truth.people.len(),
        ..Default::default()
    };
    for (person, seq) in tracks.people.iter().zip(&owners) {
        metrics.sides_swapped += seq
            .iter()
            .enumerate()
            .filter_map(|(t, g)| Some((t, (*g)?)))
            .filter(|&(t, g)| sides_swapped(&person.frames[t].keypoints, truth, g, t))
            .count();
        let counted: Vec<usize> = seq.iter().flatten().copied().collect();
        let observed = person.frames.iter().take(frames).filter(|f| f.detection.is_some()).count();
        metrics.counted += counted.len();
        metrics.unowned += observed - counted.len();
        metrics.identity_switches += counted.windows(2).filter(|w| w[0] != w[1]).count();
    }
    // Per true person: the tracks covering them, in frame order.
    let mut covering: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for t in 0..frames {
        for (p, seq) in owners.iter().enumerate() {
            if let Some(g) = seq[t] {
                covering.entry(g).or_default().push(p);
            }
        }
        for (g, person) in truth.people.iter().enumerate() {
            if person.visible_keypoints.get(t).is_some_and(|&v| v >= MIN_VISIBLE) {
                metrics.in_view += 1;
                metrics.uncovered += usize::from(!owners.iter().any(|seq| seq[t] == Some(g)));
            }
        }
    }
    for ids in covering.values() {
        let mut before: Vec<usize> = Vec::new();
        for w in ids.windows(2).filter(|w| w[0] != w[1]) {
            // Back to a track this person had before: two tracks taking turns on one person.
            if before.contains(&w[1]) {
                metrics.identity_switches += 1;
            }
            before.push(w[0]);
        }
        let mut all = ids.clone();
        all.sort_unstable();
        all.dedup();
        metrics.fragments += all.len() - 1;
    }
    metrics
}

/// The mean distance of `keypoints`' confident keypoints to the true ones `gt` (pixels), as
/// they are and left/right mirrored; `None` without a confident keypoint.
fn distances(keypoints: &[[f32; 3]], gt: &[[f64; 2]]) -> Option<(f64, f64)> {
    let confident: Vec<usize> = (0..17).filter(|&j| keypoints[j][2] > CONFIDENT).collect();
    if confident.is_empty() {
        return None;
    }
    let mean_distance = |map: &dyn Fn(usize) -> usize| {
        confident
            .iter()
            .map(|&j| {
                let (k, g) = (keypoints[j], gt[map(j)]);
                (f64::from(k[0]) - g[0]).hypot(f64::from(k[1]) - g[1])
            })
            .sum::<f64>()
            / confident.len() as f64
    };
    Some((mean_distance(&|j| j), mean_distance(&|j| MIRROR[j])))
}

/// The vertical extent of true keypoints, pixels.
fn height(gt: &[[f64; 2]]) -> f64 {
    let (lo, hi) =
        gt.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), k| (lo.min(k[1]), hi.max(k[1])));
    hi - lo
}

/// The true owner of a tracked pose, per the module documentation.
fn owner(keypoints: &[[f32; 3]], truth: &Truth, frame: usize) -> Option<usize> {
    let (best, distance) = truth
        .people
        .iter()
        .enumerate()
        .filter(|(_, person)| person.keypoints_px.get(frame).is_some_and(|k| k.len() == 17))
        .filter_map(|(g, person)| {
            let (direct, mirrored) = distances(keypoints, &person.keypoints_px[frame])?;
            Some((g, direct.min(mirrored)))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let person = &truth.people[best];
    let in_view = person.visible_keypoints.get(frame).is_some_and(|&v| v >= MIN_VISIBLE);
    (in_view && distance < OWNER_FRACTION * height(&person.keypoints_px[frame])).then_some(best)
}

/// Whether tracked `keypoints` have true person `g`'s sides the wrong way round in `frame`.
fn sides_swapped(keypoints: &[[f32; 3]], truth: &Truth, g: usize, frame: usize) -> bool {
    let gt = &truth.people[g].keypoints_px[frame];
    distances(keypoints, gt).is_some_and(|(direct, mirrored)| direct - mirrored > SIDES_MARGIN * height(gt))
}

/// One scene and seed of `mocap bench associate`.
#[derive(Debug, Clone, Serialize)]
pub struct AssociationRow {
    pub scene: String,
    pub seed: u64,
    /// A seed no parameter was chosen on (`--held-out`).
    pub held_out: bool,
    pub seconds: f64,
    pub metrics: AssociationMetrics,
}

/// The rows as a Markdown table: one line per scene and seed, then each scene's totals over its
/// seeds — the held-out seeds' apart, as "held-out total".
pub fn markdown(rows: &[AssociationRow]) -> String {
    let mut out = String::from(
        "| scene | seed | true people | tracks | ID switches | fragments | covered % | unowned poses | sides swapped |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    let line = |scene: &str, seed: &str, rows: &[&AssociationRow]| {
        let sum =
            |f: &dyn Fn(&AssociationMetrics) -> usize| rows.iter().map(|r| f(&r.metrics)).sum::<usize>();
        let (in_view, uncovered) = (sum(&|m| m.in_view), sum(&|m| m.uncovered));
        let covered = if in_view == 0 { 100.0 } else { 100.0 * (1.0 - uncovered as f64 / in_view as f64) };
        format!(
            "| {scene} | {seed} | {} | {} | {} | {} | {covered:.1} | {} | {} |\n",
            sum(&|m| m.true_people),
            sum(&|m| m.tracks),
            sum(&|m| m.identity_switches),
            sum(&|m| m.fragments),
            sum(&|m| m.unowned),
            sum(&|m| m.sides_swapped),
        )
    };
    for r in rows {
        let seed = if r.held_out { format!("{} (held out)", r.seed) } else { r.seed.to_string() };
        out += &line(&r.scene, &seed, &[r]);
    }
    let mut groups: Vec<(&str, bool)> = Vec::new();
    for r in rows {
        if !groups.contains(&(r.scene.as_str(), r.held_out)) {
            groups.push((r.scene.as_str(), r.held_out));
        }
    }
    groups.sort_by_key(|g| g.1);
    for (scene, held_out) in groups {
        let members: Vec<&AssociationRow> =
            rows.iter().filter(|r| r.scene == scene && r.held_out == held_out).collect();
        if members.len() > 1 {
            out += &line(scene, if held_out { "held-out total" } else { "total" }, &members);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(seed: u64, held_out: bool, switches: usize, uncovered: usize) -> AssociationRow {
        let metrics = AssociationMetrics {
            tracks: 3,
            true_people: 3,
            identity_switches: switches,
            in_view: 100,
            uncovered,
            ..Default::default()
        };
        AssociationRow { scene: "captured".into(), seed, held_out, seconds: 0.1, metrics }
    }

    #[test]
    fn held_out_seeds_are_totalled_apart() {
        let table = markdown(&[row(1, false, 1, 10), row(2, false, 2, 0), row(7, true, 0, 50)]);
        let line =
            |label: &str| table.lines().find(|l| l.contains(&format!("| {label} |"))).unwrap().to_owned();
        assert!(line("total").contains("| 6 | 6 | 3 | 0 | 95.0 |"), "{table}");
        assert!(line("7 (held out)").contains("| 3 | 3 | 0 | 0 | 50.0 |"), "{table}");
        assert!(!table.contains("held-out total"), "one held-out seed has no total: {table}");
    }
}
