//! Association on the synthetic scenes (`mocap::synth`) at the realistic noise level (keypoint
//! noise, missed people, left/right swaps, false detections, occlusions between people), scored
//! against the ground truth.
//!
//! Scored by `mocap::eval::association` (see there for what a switch and a fragment are).
//!
//! Run with `--nocapture` for the figures.

use std::path::Path;
use std::sync::OnceLock;

use mocap::associate::{AssociateConfig, Tracks, associate};
use mocap::body::BodyModel;
use mocap::eval::association::{AssociationMetrics, evaluate_tracks};
use mocap::observe::{Observations, read_cache};
use mocap::synth::{SynthConfig, Truth, synthesize};

fn model() -> &'static BodyModel {
    static MODEL: OnceLock<BodyModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap()
    })
}

fn run(scene: &str, seed: u64, frames: usize) -> AssociationMetrics {
    run_config(&SynthConfig { scene: scene.into(), frames, seed, noise: 1.0, ..SynthConfig::default() })
}

/// A `captured` scene built as `mocap synth --hard` builds it.
fn hard(seed: u64) -> SynthConfig {
    SynthConfig::hard("captured", seed, 90)
}

/// The scene's observations, its truth and the tracks association makes.
fn associated(config: &SynthConfig) -> (Observations, Truth, Tracks) {
    let dir = tempfile::tempdir().unwrap();
    synthesize(dir.path(), config, model()).unwrap();
    let obs = read_cache(&dir.path().join("obs")).unwrap();
    let truth = Truth::read(&dir.path().join("gt.json")).unwrap();
    let tracks = associate(&obs, model(), &AssociateConfig::default()).unwrap();
    (obs, truth, tracks)
}

fn run_config(config: &SynthConfig) -> AssociationMetrics {
    let (scene, seed, frames) = (&config.scene, config.seed, config.frames);
    let (obs, truth, tracks) = associated(config);
    let figures = evaluate_tracks(&obs, &truth, &tracks);
    println!("{scene} seed {seed} ({frames} frames): {figures:?}; {}", tracks.summary());
    figures
}

fn check(scene: &str, runs: &[(u64, usize)], check: impl Fn(&AssociationMetrics) -> Result<(), String>) {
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
        if f.tracks != f.true_people || f.identity_switches != 0 {
            return Err("3 people and no switches expected".into());
        }
        Ok(())
    });
}

#[test]
fn standing_people_never_fragment() {
    check("static", &[(1, 300), (2, 300), (3, 150)], |f| {
        if f.tracks != f.true_people || f.identity_switches != 0 || f.fragments != 0 {
            return Err("3 people, no switches, no fragmentations expected".into());
        }
        Ok(())
    });
}

#[test]
fn crossing_crowd_keeps_five_identities() {
    check("crowd", &[(1, 300), (2, 300), (3, 150)], |f| {
        if f.tracks != f.true_people || f.identity_switches > 1 || f.fragments > 1 {
            return Err("5 people, at most one switch and one fragmentation expected".into());
        }
        Ok(())
    });
}

/// Family seed 1 (60 frames), associated.
fn family_seed_1_associated() -> (Observations, Truth, Tracks) {
    associated(&SynthConfig {
        scene: "family".into(),
        frames: 60,
        seed: 1,
        noise: 1.0,
        ..SynthConfig::default()
    })
}

#[test]
fn the_metrics_see_two_tracks_exchanging_their_people() {
    let (obs, truth, mut tracks) = family_seed_1_associated();
    let before = evaluate_tracks(&obs, &truth, &tracks);
    assert_eq!((before.identity_switches, before.fragments), (0, 0), "{before:?}");
    // The first two tracks exchange everything from frame 30 on: each jumps to the other's
    // person (two switches), and each person is covered by two tracks (two fragments).
    let (first, rest) = tracks.people.split_at_mut(1);
    first[0].frames[30..].swap_with_slice(&mut rest[0].frames[30..]);
    let after = evaluate_tracks(&obs, &truth, &tracks);
    assert_eq!((after.identity_switches, after.fragments), (2, 2), "{after:?}");
    assert_eq!(after.uncovered, before.uncovered, "the same poses are tracked");
}

#[test]
fn small_people_on_the_hard_scenes_are_kept() {
    // Hard `captured` seeds 5, 6 and 9 (960x540): a toddler of 70–75 px, under the reference's
    // 15 % of the short side (81 px), was dropped whole; each scene lost a person.
    let mut failures = Vec::new();
    for seed in [5, 6, 9] {
        let f = run_config(&hard(seed));
        if f.tracks != f.true_people || f.covered() < 0.8 || f.identity_switches > 0 {
            failures.push(format!("seed {seed}: everyone tracked, 80 % covered, no switch expected ({f:?})"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn people_who_turn_while_unseen_keep_their_sides() {
    // Hard seeds 5 and 9 and family seed 2: people who turned round during a burst of misses
    // came back mirrored, and the tracker mirrored them back for the rest of their track
    // (measured before: 24, 26 and 59 poses). The detector's own swaps (2 % of poses) stay mirrored
    // back.
    let mut failures = Vec::new();
    let family = SynthConfig { scene: "family".into(), frames: 150, seed: 2, ..SynthConfig::default() };
    for config in [hard(5), hard(9), family] {
        let f = run_config(&config);
        if 100 * f.sides_swapped > f.counted {
            failures.push(format!(
                "{} seed {}: at most 1 % of poses with their sides swapped ({f:?})",
                config.scene, config.seed
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn the_metrics_see_poses_handed_on_with_their_sides_swapped() {
    let (obs, truth, mut tracks) = family_seed_1_associated();
    let before = evaluate_tracks(&obs, &truth, &tracks);
    assert_eq!(before.sides_swapped, 0, "{before:?}");
    const MIRROR: [usize; 17] = [0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15];
    let mut mirrored = 0;
    for frame in &mut tracks.people[0].frames[30..] {
        let k = frame.keypoints;
        frame.keypoints = std::array::from_fn(|j| k[MIRROR[j]]);
        mirrored += usize::from(frame.detection.is_some());
    }
    let after = evaluate_tracks(&obs, &truth, &tracks);
    // A side view is about as near either way and is not counted: most, not all.
    assert!(4 * after.sides_swapped >= 3 * mirrored, "{mirrored} poses mirrored: {after:?}");
    assert!(after.sides_swapped <= mirrored, "{after:?}");
}

#[test]
fn people_missed_in_the_clips_last_frames_are_carried_to_its_end_near_where_they_are() {
    // Hard seed 7: a person's track ends at frame 80 of 90 in a burst of misses while they walk
    // on in view. Carried to the end (`coast`), flagged unobserved, their carried keypoints must
    // stay near their true ones; without the rule the track stops at 80.
    let (_, truth, tracks) = associated(&hard(7));
    let last = truth.frames.len() - 1;
    let mean_distance = |a: &[[f32; 3]; 17], b: &[[f64; 2]]| {
        a.iter().zip(b).map(|(k, t)| (f64::from(k[0]) - t[0]).hypot(f64::from(k[1]) - t[1])).sum::<f64>()
            / 17.0
    };
    let mut carried = 0;
    for person in &tracks.people {
        let Some(seen) = person.frames.iter().rposition(|f| f.valid) else { continue };
        if seen == last || last - seen > 15 {
            continue;
        }
        // Their true self: the person whose keypoints lie nearest at the last sighting.
        let owner = truth
            .people
            .iter()
            .min_by(|a, b| {
                let d = |p: &mocap::synth::PersonTruth| {
                    mean_distance(&person.frames[seen].keypoints, &p.keypoints_px[seen])
                };
                d(a).total_cmp(&d(b))
            })
            .unwrap();
        if owner.visible_keypoints[last] < 4 {
            continue;
        }
        carried += 1;
        let end = &person.frames[last];
        assert!(
            !end.valid && end.keypoints.iter().all(|k| k[2] == 0.0),
            "carried frames are not observations"
        );
        assert!(end.body.is_some() && end.body_filled, "the fit fills the carried frames");
        let height = {
            let ys: Vec<f64> = owner.keypoints_px[last].iter().map(|k| k[1]).collect();
            ys.iter().copied().fold(f64::MIN, f64::max) - ys.iter().copied().fold(f64::MAX, f64::min)
        };
        let off = mean_distance(&end.keypoints, &owner.keypoints_px[last]);
        assert!(
            off < 0.25 * height,
            "carried {} frames, {off:.1} px off a person {height:.0} px tall",
            last - seen
        );
    }
    assert!(carried >= 1, "seed 7 has a person missed in its last frames");
}
