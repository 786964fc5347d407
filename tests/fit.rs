//! The baseline fit ("ROMP + 2D fitting", also the full method's start) on synthetic scenes: with
//! exact observations it recovers the people; with realistic ones it shows the regressor's size
//! ambiguity that the full method exists to resolve.

use std::path::Path;

use mocap::associate::{AssociateConfig, associate};
use mocap::body::BodyModel;
use mocap::eval::{Metrics, evaluate};
use mocap::fit::{FitConfig, FitError, Method, fit};
use mocap::observe::read_cache;
use mocap::synth::{SynthConfig, Truth, synthesize};

fn run(noise: f64, method: Method) -> Result<(Metrics, Truth), FitError> {
    run_with(noise, method, 40, 250)
}

fn run_with(
    noise: f64,
    method: Method,
    frames: usize,
    iterations: usize,
) -> Result<(Metrics, Truth), FitError> {
    let model =
        BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    synthesize(dir.path(), &SynthConfig { frames, noise, ..SynthConfig::default() }, &model).unwrap();
    let obs = read_cache(&dir.path().join("obs")).unwrap();
    let truth = Truth::read(&dir.path().join("gt.json")).unwrap();
    let tracks = associate(&obs, &model, &AssociateConfig::default()).unwrap();
    let mut config = FitConfig { method, ..FitConfig::default() };
    config.optimize.iterations = iterations;
    let result = fit(&obs, &tracks, &model, &config)?;
    Ok((evaluate(&result, &truth, &model), truth))
}

#[test]
fn baseline_recovers_people_from_exact_observations() {
    let (m, truth) = run(0.0, Method::Baseline).unwrap();
    // The people's true scales differ from 1 by a few per cent, which a unit-scale baseline cannot
    // know: it gets the regressor's (here exact) shape at unit scale, so heights are off by exactly
    // that scale, depth by about as much, and everything else is right.
    for p in &m.people {
        let expected = truth.people[p.truth_id].height_m / truth.people[p.truth_id].scale;
        assert!((p.height_pred_m - expected).abs() / expected < 0.005, "{m}");
        let depth_m = truth.people[p.truth_id].joints[0][0][2];
        let scale_error = (truth.people[p.truth_id].scale - 1.0).abs();
        assert!(p.mrpe_mm < 1000.0 * depth_m * scale_error * 1.5 + 30.0, "person {}: {m}", p.truth_id);
    }
    assert!(m.mpjpe_rel_mm < 30.0 && m.pck_rel_150 > 0.99, "{m}");
    assert!(m.coverage > 0.95, "{m}");
}

#[test]
fn baseline_places_the_adult_sized_child_too_far() {
    let (m, _) = run(1.0, Method::Baseline).unwrap();
    let child = m.people.iter().find(|p| p.preset == "girl_6y").unwrap();
    assert!(child.height_error_pct > 25.0, "the regressor's adult-sized child: {m}");
    assert!(child.mrpe_mm > 500.0, "{m}");
    let adults_worst =
        m.people.iter().filter(|p| p.preset != "girl_6y").map(|p| p.mrpe_mm).fold(0.0, f64::max);
    assert!(adults_worst < child.mrpe_mm / 2.0, "{m}");
}

#[test]
fn the_full_method_beats_the_baseline_where_it_matters() {
    let (base, _) = run_with(1.0, Method::Baseline, 20, 0).unwrap();
    let (full, _) = run_with(1.0, Method::Full, 20, 150).unwrap();
    let child = |m: &Metrics| m.people.iter().find(|p| p.preset == "girl_6y").unwrap().clone();
    // The depth term brings the adult-sized child closer and makes it smaller.
    assert!(
        child(&full).height_error_pct < child(&base).height_error_pct / 2.0,
        "baseline:\n{base}full:\n{full}"
    );
    assert!(child(&full).mrpe_mm < child(&base).mrpe_mm * 0.6, "baseline:\n{base}full:\n{full}");
    assert!(full.mrpe_mm < base.mrpe_mm * 0.8, "baseline:\n{base}full:\n{full}");
    // One optimisation over the sequence is far smoother than per-frame fits.
    assert!(full.e_smooth_mm < base.e_smooth_mm * 0.6, "baseline:\n{base}full:\n{full}");
}

#[test]
fn fitting_without_bodies_is_refused() {
    let model =
        BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    synthesize(dir.path(), &SynthConfig { frames: 5, noise: 0.0, ..SynthConfig::default() }, &model).unwrap();
    let mut obs = read_cache(&dir.path().join("obs")).unwrap();
    for frame in &mut obs.detections {
        frame.bodies.clear();
    }
    let tracks = associate(&obs, &model, &AssociateConfig::default()).unwrap();
    assert!(matches!(fit(&obs, &tracks, &model, &FitConfig::default()), Err(FitError::NoBodies)));
}
