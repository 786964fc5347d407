//! The assembled gradient against the assembled energy: every term through the chunked
//! evaluation, the scale's chain rule, the depth ranges' softplus, and the frame re-posed before
//! each chunk (the per-term finite-difference tests sit beside each term).

use std::path::Path;

use glam::DVec3;

use super::*;
use crate::associate::{AssociateConfig, associate};
use crate::body::JointSet;
use crate::fit::energy::TERMS;
use crate::synth::{SynthConfig, synthesize};

struct Scene {
    _dir: tempfile::TempDir,
    model: BodyModel,
    obs: Observations,
    tracks: Tracks,
}

fn scene(no_depth: bool) -> Scene {
    let model = BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz"))
        .expect("the open body model");
    let dir = tempfile::tempdir().expect("a temporary directory");
    let config = SynthConfig { frames: 8, no_depth, ..SynthConfig::default() };
    synthesize(dir.path(), &config, &model).expect("a synthetic scene");
    let obs = crate::observe::read_cache(&dir.path().join("obs")).expect("its cache");
    let tracks = associate(&obs, &model, &AssociateConfig::default()).expect("its tracks");
    Scene { _dir: dir, model, obs, tracks }
}

/// A reproducible offset in [−1, 1] for variable `i`.
fn jitter(i: usize) -> f64 {
    let h = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(17) ^ 0xD1B5_4A32_D192_ED03;
    (h % 2001) as f64 / 1000.0 - 1.0
}

/// Compares `evaluate`'s gradient with central differences of the summed terms at a few
/// variables of every kind: each term alone (so a failure names it), then all together.
fn check_total_gradient(s: &Scene, floor: Option<Plane>) {
    for only in TERMS.iter().map(|t| Some(t.name())).chain([None]) {
        check_gradient(s, floor, only);
    }
}

fn check_gradient(s: &Scene, floor: Option<Plane>, only: Option<&str>) {
    let k = crate::fit::camera(&s.obs);
    let size = (s.obs.meta.width, s.obs.meta.height);
    let coco = JointSet::coco17(&s.model).expect("COCO joints");
    let start: Vec<(usize, FittedPerson)> = s
        .tracks
        .people
        .iter()
        .enumerate()
        .filter_map(|(n, p)| {
            crate::fit::init::fit_person(p, &s.model, &coco, &k, size, true, 0.5).map(|f| (n, f))
        })
        .collect();
    assert!(start.len() >= 2, "two people at least");
    // Chunks of 3 frames: the pair terms cross chunk boundaries through the re-posed frame.
    let mut config = OptimizeConfig { chunk_frames: 3, ..OptimizeConfig::default() };
    if let Some(only) = only {
        for term in TERMS.iter().filter(|t| t.name() != only) {
            *config.weights.get_mut(term.name()).expect("a term") = 0.0;
        }
    }
    let problem =
        Problem::new(&s.obs, &s.tracks, &start, &s.model, &k, true, &config, None).expect("a problem");
    let layout = &problem.layout;
    // Away from the start, so that no L1 prior sits on its kink.
    let mut x = problem.start(&start);
    for (i, v) in x.iter_mut().enumerate() {
        *v += 0.03 * jitter(i);
    }
    let scene = problem.scene(&x);
    assert_eq!(scene.is_some(), s.obs.depth.is_some());
    let targets = problem.temporal_targets(&x);
    let state = IterationState {
        weights: &config.weights,
        scene: scene.as_ref(),
        floor: floor.as_ref(),
        targets: Some(&targets),
    };
    let mut fragments = Vec::new();
    let mut times = PartTimes::default();
    evaluate(&problem, &state, &x, &mut fragments, true, &mut times).unwrap();
    // The fragments are kept from here on: between re-rasterisations the energy is smooth.
    let (grad, terms) = evaluate(&problem, &state, &x, &mut fragments, false, &mut times).unwrap();
    // E_temporal's gradient reaches θ alone by design (`energy::temporal::Temporal`): against
    // any other variable the energy is compared without it.
    let total = |x: &[f64], fragments: &mut Vec<_>, pose: bool| -> f64 {
        let terms = evaluate(&problem, &state, x, fragments, false, &mut PartTimes::default()).unwrap().1;
        terms.iter().filter(|t| pose || t.0 != "temporal").map(|t| t.1).sum()
    };
    let expected: Vec<&str> = if s.obs.depth.is_some() {
        vec![
            "joints",
            "depth",
            "silhouette",
            "smpl",
            "scale",
            "speed",
            "contact",
            "slip",
            "temporal",
            "range",
        ]
    } else {
        vec!["joints", "silhouette", "smpl", "scale", "speed", "slip", "temporal", "floor", "stature"]
    };
    for name in expected.into_iter().filter(|&n| only.is_none_or(|o| o == n)) {
        let value = terms.iter().find(|t| t.0 == name).map_or(0.0, |t| t.1);
        assert!(value > 0.0, "{name} takes no part: {terms:?}");
    }

    // (variable, whether it is a pose angle)
    let mut probes = Vec::new();
    // Each term alone at one person's variables; all together at two people's.
    let people = if only.is_some() { 1 } else { 2 };
    for n in 0..people {
        probes.extend(layout.betas(n).take(3).map(|i| (i, false)));
        probes.push((layout.scale(n), false));
        // Frames 2 and 3 of the person: the end of the first chunk and the start of the
        // second (whose pair terms re-pose frame 2); root and left-knee angles, the translation.
        for i in [2, 3] {
            let o = layout.frame(n, i);
            probes.extend([o, o + 1, o + 2, o + 3 * 4 + 1].map(|i| (i, true)));
            probes.extend([o + 72, o + 73, o + 74].map(|i| (i, false)));
        }
    }
    probes.extend([(layout.range + 6, false), (layout.range + 7, false)]);
    if only == Some("temporal") {
        for &(i, pose) in &probes {
            assert!(pose || grad[i] == 0.0, "temporal moves variable {i}, not a pose angle: {}", grad[i]);
        }
    }
    for &(i, pose) in &probes {
        let h = 1e-6;
        let (mut up, mut down) = (x.clone(), x.clone());
        up[i] += h;
        down[i] -= h;
        let numeric = (total(&up, &mut fragments, pose) - total(&down, &mut fragments, pose)) / (2.0 * h);
        let tolerance = 1e-4 * numeric.abs().max(grad[i].abs()) + 1e-7;
        assert!(
            (numeric - grad[i]).abs() <= tolerance,
            "{}: variable {i}: analytic {} vs numeric {numeric}",
            only.unwrap_or("all terms"),
            grad[i]
        );
    }
}

#[test]
fn the_total_gradient_matches_finite_differences_with_depth() {
    check_total_gradient(&scene(false), None);
}

#[test]
fn the_total_gradient_matches_finite_differences_without_depth() {
    // The people's floor, 1.6 m below the camera (camera y points down).
    let floor = Plane { normal: DVec3::NEG_Y, offset: 1.6 };
    check_total_gradient(&scene(true), Some(floor));
}

#[test]
fn every_term_is_named_once_and_weighted_by_default() {
    let names: Vec<&str> = TERMS.iter().map(|t| t.name()).collect();
    let mut unique = names.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), names.len(), "a name twice: {names:?}");
    let weights = crate::fit::energy::Weights::default();
    for term in TERMS {
        assert_eq!(weights.get(term.name()), Some(term.default_weight()));
        assert!(term.default_weight() > 0.0, "{} is off by default", term.name());
    }
}

#[test]
fn the_silhouette_term_runs_without_depth_when_there_are_masks() {
    // The working grid used to come from the depth map alone, so a cache with masks and no
    // depth lost its silhouette term.
    let s = scene(true);
    assert!(s.obs.depth.is_none() && s.obs.masks.is_some());
    let config = crate::fit::FitConfig {
        optimize: OptimizeConfig { iterations: 2, ..OptimizeConfig::default() },
        ..crate::fit::FitConfig::default()
    };
    let fitted = crate::fit::fit(&s.obs, &s.tracks, &s.model, &config).expect("a fit");
    let silhouette = fitted.result.energy["silhouette"].as_f64().expect("a value");
    assert!(silhouette > 0.0, "{:?}", fitted.result.energy);
}

#[test]
fn the_gpus_terms_sit_where_the_evaluation_adds_their_gradients() {
    // `evaluate::score_chunk` adds what the GPU computed where the CPU's own order of terms would
    // add it: the joints term before every other person-frame term, the floor term after them,
    // the slip term before the other pair terms. Reordering `TERMS` must move those lines too.
    use crate::fit::energy::Scope;
    let frame: Vec<&str> =
        TERMS.iter().filter(|t| matches!(t.scope(), Scope::PersonFrame(_))).map(|t| t.name()).collect();
    let pair: Vec<&str> =
        TERMS.iter().filter(|t| matches!(t.scope(), Scope::Pair(_))).map(|t| t.name()).collect();
    assert_eq!(frame.first(), Some(&"joints"), "{frame:?}");
    assert_eq!(frame.last(), Some(&"floor"), "{frame:?}");
    assert_eq!(pair.first(), Some(&"slip"), "{pair:?}");
}
