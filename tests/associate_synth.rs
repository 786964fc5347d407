//! Association on the synthetic scenes (`mocap::synth`) at the realistic noise level (keypoint
//! noise, missed people, left/right swaps, false detections, occlusions between people), scored
//! against the ground truth.
//!
//! A tracked person-frame (an observed pose) belongs to the true person whose exact keypoints
//! (`keypoints_px`) are nearest on average over the pose's confident keypoints (left/right
//! mirrored or not, whichever is nearer: a swapped pose is still its person's), if that person
//! has at least 4 visible keypoints in the frame and the distance is below a quarter of their
//! keypoint height (else the pose is a false detection, or a person too hidden to judge, and not
//! counted). Then:
//! * switches: a tracked person's true owner changes between consecutive counted frames (a
//!   track that jumps to someone else; two people exchanging identities count 2), plus a true
//!   person's tracked id changing back to an id it had before (two tracks taking turns on one
//!   person); a true person's id changing to a new track that covers only them is a
//!   fragmentation, not a switch;
//! * fragmentations: per true person, distinct tracked people covering them − 1, summed;
//! * people: tracked people in the result.
//!
//! Run with `--nocapture` for the figures.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::OnceLock;

use mocap::associate::{AssociateConfig, Tracks, associate};
use mocap::body::BodyModel;
use mocap::observe::{Observations, read_cache};
use mocap::synth::{SynthConfig, Truth, synthesize};

fn model() -> &'static BodyModel {
    static MODEL: OnceLock<BodyModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap()
    })
}

/// COCO-17 with left and right exchanged.
const MIRROR: [usize; 17] = [0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15];

#[derive(Debug, Default)]
struct Figures {
    people: usize,
    true_people: usize,
    switches: usize,
    fragmentations: usize,
    /// Counted person-frames, and those of them the tracker got (any id).
    counted: usize,
    /// True person-frames with ≥ 4 visible keypoints that no tracked person covered.
    uncovered: usize,
}

fn run(scene: &str, seed: u64, frames: usize) -> Figures {
    let dir = tempfile::tempdir().unwrap();
    let config = SynthConfig { scene: scene.into(), frames, seed, noise: 1.0, ..SynthConfig::default() };
    synthesize(dir.path(), &config, model()).unwrap();
    let obs = read_cache(&dir.path().join("obs")).unwrap();
    let truth = Truth::read(&dir.path().join("gt.json")).unwrap();
    let tracks = associate(&obs, model(), &AssociateConfig::default()).unwrap();
    let figures = score(&obs, &truth, &tracks);
    println!("{scene} seed {seed} ({frames} frames): {figures:?}; {}", tracks.summary());
    figures
}

/// The true owner of a tracked pose, per the module documentation.
fn owner(keypoints: &[[f32; 3]], truth: &Truth, frame: usize) -> Option<usize> {
    let confident: Vec<usize> = (0..17).filter(|&j| keypoints[j][2] > 0.5).collect();
    if confident.is_empty() {
        return None;
    }
    let mean_distance = |gt: &[[f64; 2]], map: &dyn Fn(usize) -> usize| {
        confident
            .iter()
            .map(|&j| {
                let (k, g) = (keypoints[j], gt[map(j)]);
                (f64::from(k[0]) - g[0]).hypot(f64::from(k[1]) - g[1])
            })
            .sum::<f64>()
            / confident.len() as f64
    };
    let (best, distance) = truth
        .people
        .iter()
        .enumerate()
        .map(|(g, person)| {
            let gt = &person.keypoints_px[frame];
            (g, mean_distance(gt, &|j| j).min(mean_distance(gt, &|j| MIRROR[j])))
        })
        .min_by(|a, b| a.1.total_cmp(&b.1))?;
    let person = &truth.people[best];
    let gt = &person.keypoints_px[frame];
    let (lo, hi) =
        gt.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), k| (lo.min(k[1]), hi.max(k[1])));
    (person.visible_keypoints[frame] >= 4 && distance < 0.25 * (hi - lo)).then_some(best)
}

fn score(obs: &Observations, truth: &Truth, tracks: &Tracks) -> Figures {
    let frames = tracks.num_frames;
    // owners[p][t]: the true owner of tracked person p's pose in frame t.
    let owners: Vec<Vec<Option<usize>>> = tracks
        .people
        .iter()
        .map(|person| {
            (0..frames)
                .map(|t| {
                    let index = person.frames[t].detection?;
                    owner(&obs.detections[t].poses[index].keypoints, truth, t)
                })
                .collect()
        })
        .collect();
    let mut figures =
        Figures { people: tracks.people.len(), true_people: truth.people.len(), ..Figures::default() };
    for seq in &owners {
        let counted: Vec<usize> = seq.iter().flatten().copied().collect();
        figures.counted += counted.len();
        figures.switches += counted.windows(2).filter(|w| w[0] != w[1]).count();
    }
    // Per true person: the tracked ids covering them, in frame order.
    let mut covering: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for t in 0..frames {
        for (p, seq) in owners.iter().enumerate() {
            if let Some(g) = seq[t] {
                covering.entry(g).or_default().push(p);
            }
        }
        for (g, person) in truth.people.iter().enumerate() {
            if person.visible_keypoints[t] >= 4 && !owners.iter().any(|seq| seq[t] == Some(g)) {
                figures.uncovered += 1;
            }
        }
    }
    for ids in covering.values() {
        let mut before: Vec<usize> = Vec::new();
        for w in ids.windows(2).filter(|w| w[0] != w[1]) {
            // Back to an id this person had before: two tracks taking turns on one person.
            if before.contains(&w[1]) {
                figures.switches += 1;
            }
            before.push(w[0]);
        }
        let mut all = ids.clone();
        all.sort_unstable();
        all.dedup();
        figures.fragmentations += all.len() - 1;
    }
    figures
}

fn check(scene: &str, runs: &[(u64, usize)], check: impl Fn(&Figures) -> Result<(), String>) {
    let mut failures = Vec::new();
    for &(seed, frames) in runs {
        let figures = run(scene, seed, frames);
        if let Err(why) = check(&figures) {
            failures.push(format!("{scene} seed {seed}: {why} ({figures:?})"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn family_keeps_three_identities() {
    check("family", &[(1, 300), (2, 300), (3, 150)], |f| {
        if f.people != f.true_people || f.switches != 0 {
            return Err("3 people and no switches expected".into());
        }
        Ok(())
    });
}

#[test]
fn standing_people_never_fragment() {
    check("static", &[(1, 300), (2, 300), (3, 150)], |f| {
        if f.people != f.true_people || f.switches != 0 || f.fragmentations != 0 {
            return Err("3 people, no switches, no fragmentations expected".into());
        }
        Ok(())
    });
}

#[test]
fn crossing_crowd_keeps_five_identities() {
    check("crowd", &[(1, 300), (2, 300), (3, 150)], |f| {
        if f.people != f.true_people || f.switches > 1 || f.fragmentations > 1 {
            return Err("5 people, at most one switch and one fragmentation expected".into());
        }
        Ok(())
    });
}
