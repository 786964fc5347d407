//! Association on the synthetic scenes (`mocap::synth`) at the realistic noise level (keypoint
//! noise, missed people, left/right swaps, false detections, occlusions between people), scored
//! against the ground truth.
//!
//! Scored by `mocap::eval::association` (see there for what a switch and a fragment are).
//!
//! Run with `--nocapture` for the figures.

use std::path::Path;
use std::sync::OnceLock;

use mocap::associate::{AssociateConfig, associate};
use mocap::body::BodyModel;
use mocap::eval::association::{AssociationMetrics, evaluate_tracks};
use mocap::observe::read_cache;
use mocap::synth::{SynthConfig, Truth, synthesize};

fn model() -> &'static BodyModel {
    static MODEL: OnceLock<BodyModel> = OnceLock::new();
    MODEL.get_or_init(|| {
        BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap()
    })
}

fn run(scene: &str, seed: u64, frames: usize) -> AssociationMetrics {
    let dir = tempfile::tempdir().unwrap();
    let config = SynthConfig { scene: scene.into(), frames, seed, noise: 1.0, ..SynthConfig::default() };
    synthesize(dir.path(), &config, model()).unwrap();
    let obs = read_cache(&dir.path().join("obs")).unwrap();
    let truth = Truth::read(&dir.path().join("gt.json")).unwrap();
    let tracks = associate(&obs, model(), &AssociateConfig::default()).unwrap();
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

#[test]
fn the_metrics_see_two_tracks_exchanging_their_people() {
    let dir = tempfile::tempdir().unwrap();
    let config =
        SynthConfig { scene: "family".into(), frames: 60, seed: 1, noise: 1.0, ..SynthConfig::default() };
    synthesize(dir.path(), &config, model()).unwrap();
    let obs = read_cache(&dir.path().join("obs")).unwrap();
    let truth = Truth::read(&dir.path().join("gt.json")).unwrap();
    let mut tracks = associate(&obs, model(), &AssociateConfig::default()).unwrap();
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
