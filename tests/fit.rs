//! The baseline fit ("ROMP + 2D fitting", also the full method's start) on synthetic scenes: with
//! exact observations it recovers the people; with realistic ones it shows the regressor's size
//! ambiguity that the full method exists to resolve.

use std::path::Path;

use mocap::associate::{AssociateConfig, associate};
use mocap::body::BodyModel;
use mocap::eval::{Metrics, evaluate};
use mocap::fit::range_smoothing::StartRanges;
use mocap::fit::{FitConfig, FitError, FloorFrom, Method, RegressorBetas, fit};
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
    let s = synthesized(&SynthConfig { frames, noise, ..SynthConfig::default() });
    let mut config = FitConfig { method, ..FitConfig::default() };
    config.optimize.iterations = iterations;
    let fitted = fit(&s.obs, &s.tracks, &s.model, &config)?;
    Ok((evaluate(&fitted.result, &s.truth, &s.model), s.truth))
}

/// A synthetic scene in a temporary directory, its cache, truth and tracks.
struct Scene {
    _dir: tempfile::TempDir,
    model: BodyModel,
    obs: mocap::observe::Observations,
    truth: Truth,
    tracks: mocap::associate::Tracks,
}

fn scene(frames: usize, seed: u64) -> Scene {
    synthesized(&SynthConfig { frames, seed, ..SynthConfig::default() })
}

fn synthesized(synth: &SynthConfig) -> Scene {
    let model =
        BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    synthesize(dir.path(), synth, &model).unwrap();
    let obs = read_cache(&dir.path().join("obs")).unwrap();
    let truth = Truth::read(&dir.path().join("gt.json")).unwrap();
    let tracks = associate(&obs, &model, &AssociateConfig::default()).unwrap();
    Scene { _dir: dir, model, obs, truth, tracks }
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
    // The fit's default iterations: under E_speed at 0.2 the child's size converges more slowly
    // (at 150 iterations the girl came out +10.1 %, just over the bound below).
    let (full, _) = run_with(1.0, Method::Full, 20, 250).unwrap();
    let child = |m: &Metrics| m.people.iter().find(|p| p.preset == "girl_6y").unwrap().clone();
    // The depth term brings the adult-sized child closer and makes it smaller.
    assert!(
        child(&full).height_error_pct < child(&base).height_error_pct / 2.0,
        "baseline:\n{base}full:\n{full}"
    );
    assert!(child(&full).mrpe_mm < child(&base).mrpe_mm * 0.6, "baseline:\n{base}full:\n{full}");
    assert!(full.mrpe_mm < base.mrpe_mm * 0.8, "baseline:\n{base}full:\n{full}");
    assert!(child(&full).height_error_pct.abs() < 10.0, "baseline:\n{base}full:\n{full}");
    assert!(full.root_ap_25 > base.root_ap_25 + 0.2, "baseline:\n{base}full:\n{full}");
    // One optimisation over the sequence is far smoother than per-frame fits.
    assert!(full.e_smooth_mm < base.e_smooth_mm * 0.6, "baseline:\n{base}full:\n{full}");
}

/// Association used to read the body model's name ("smpl…" only) and the fit the cache's regressor
/// id (containing the model's name), so on a synthetic cache matching posed the mean shape while
/// the fit started from the regressor's β. Both now read the cache's `shape_space`.
#[test]
fn association_and_fit_agree_whether_a_synthetic_caches_betas_are_the_models() {
    let s = scene(6, 1);
    let config = FitConfig { method: Method::Baseline, ..FitConfig::default() };
    let fitted = fit(&s.obs, &s.tracks, &s.model, &config).unwrap();
    let fit_used = fitted.result.provenance.get("regressor_betas_used").and_then(|v| v.as_bool());
    assert_eq!(Some(s.tracks.regressor_betas_used), fit_used, "association vs fit");
    // The scene's regressor reports the open body's own (noisy) β.
    assert_eq!(fit_used, Some(true));
}

/// `--regressor-betas` reached the fit only: association went on deciding by itself.
#[test]
fn the_users_regressor_betas_choice_reaches_association_too() {
    let s = scene(6, 1);
    let space = s.obs.meta.models.regressor.as_ref().and_then(|r| r.shape_space.clone());
    assert_eq!(space.as_deref(), Some(s.model.shape_space()), "synth records its β's shape space");
    for (choice, used) in [(RegressorBetas::Ignore, false), (RegressorBetas::Use, true)] {
        let tracks =
            associate(&s.obs, &s.model, &AssociateConfig { regressor_betas: choice, ..Default::default() })
                .unwrap();
        assert_eq!(tracks.regressor_betas_used, used, "{choice:?}");
        let config = FitConfig { method: Method::Baseline, regressor_betas: choice, ..FitConfig::default() };
        let fitted = fit(&s.obs, &tracks, &s.model, &config).unwrap();
        assert_eq!(fitted.result.provenance["regressor_betas_used"], serde_json::json!(used), "{choice:?}");
    }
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
    let Err(error) = fit(&obs, &tracks, &model, &FitConfig::default()) else {
        panic!("a fit without bodies")
    };
    assert!(matches!(error, FitError::NoBodies { bodies: 0, people: 3 }), "{error}");
    assert!(error.to_string().contains("the cache has no SMPL-regressor bodies"), "{error}");
}

#[test]
fn the_gradient_does_not_depend_on_the_chunking_or_the_threads() {
    // Chunks of 3 frames put a chunk boundary (and its re-posed overlap frame) inside every pair
    // term; one chunk per person has none. The energies after a few steps must agree.
    let s = scene(12, 1);
    let energies = |chunk: usize, threads: usize| {
        let mut config = FitConfig::default();
        config.optimize.iterations = 8;
        config.optimize.chunk_frames = chunk;
        // Energy II from the start, so every term is in the comparison. The scene is then built
        // from the start's crude depth ranges, and after the gauge move (which reads only each
        // person's size, whatever the chunks) no foot of this scene is within contact's 20 cm of
        // it: the gauge is left out here so that contact takes part.
        config.optimize.scene_from = 1;
        *config.optimize.weights.get_mut("stature").expect("a term") = 0.0;
        // The feet on the scene cloud, so that E_contact takes part (a 12-frame clip takes it
        // anyway: too short for the people's floor).
        config.optimize.floor_from = FloorFrom::Scene;
        config.optimize.temporal_from = 2;
        config.optimize.temporal_every = 3;
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let fitted = pool.install(|| fit(&s.obs, &s.tracks, &s.model, &config).unwrap());
        fitted.result.energy.clone()
    };
    let one_chunk = energies(64, 2);
    let small_chunks = energies(3, 2);
    for (name, value) in &one_chunk {
        let other = small_chunks[name].as_f64().unwrap();
        let value = value.as_f64().unwrap();
        assert!((value - other).abs() <= 1e-9 * value.abs().max(1e-6), "{name}: {value} vs {other}");
    }
    for name in ["contact", "slip", "temporal", "silhouette", "depth"] {
        assert!(one_chunk[name].as_f64().unwrap() > 0.0, "{name} did not take part: {one_chunk:?}");
    }
    // The same chunks on one thread: the same bits.
    assert_eq!(energies(3, 1), small_chunks);
}

#[test]
fn energy_two_plants_the_feet_on_the_true_floor() {
    // Two seconds of walking: one second leaves this scene's floor under the people far off
    // (measured: the camera 1.09 m above it against the true 1.60).
    let s = scene(60, 2);
    let mut config = FitConfig::default();
    config.optimize.iterations = 150;
    let full = fit(&s.obs, &s.tracks, &s.model, &config).unwrap();
    for term in ["contact", "slip", "temporal"] {
        *config.optimize.weights.get_mut(term).unwrap() = 0.0;
    }
    let energy_one = fit(&s.obs, &s.tracks, &s.model, &config).unwrap();
    let (full_m, one_m) =
        (evaluate(&full.result, &s.truth, &s.model), evaluate(&energy_one.result, &s.truth, &s.model));
    assert!(full_m.foot_skating < one_m.foot_skating * 0.75, "energy I:\n{one_m}with energy II:\n{full_m}");
    assert!(full_m.e_smooth_mm < one_m.e_smooth_mm * 0.5, "energy I:\n{one_m}with energy II:\n{full_m}");

    // The floor the feet stood on, the people's, is the truth's, in metres. (The scene cloud's
    // own RANSAC floor under the fitted depth ranges is no longer held to it: nothing pulls the
    // ranges onto the people's floor.)
    let floor = full.result.floor.as_ref().expect("a floor");
    assert_eq!(full.result.provenance["floor_from"], "the people's planted feet");
    let truth = &s.truth.floor;
    let (fitted, normal) = (glam::DVec3::from_array(floor.normal), glam::DVec3::from_array(truth.normal));
    let angle = fitted.angle_between(normal).to_degrees();
    assert!(angle < 5.0, "floor normal {fitted} vs {normal}: {angle:.1}°");
    assert!((floor.offset - truth.offset).abs() < 0.15, "camera height {} vs {}", floor.offset, truth.offset);
    let scene = full.scene.as_ref().expect("a cache with depth has a scene");
    // And scene.ply is written beside result.json.
    let out = tempfile::tempdir().unwrap();
    let paths = mocap::fit::write_outputs(out.path(), &full).unwrap();
    assert_eq!(paths.len(), 2);
    let cloud = mocap::export::ply::read_ply(&out.path().join("scene.ply")).unwrap();
    // The scene cloud, then the floor patch under the people, on the result's floor.
    assert!(cloud.points.len() > scene.points.len() + 100, "{} points", cloud.points.len());
    let written = full.result.floor.expect("the result's floor");
    let n = glam::DVec3::from_array(written.normal);
    for p in &cloud.points[scene.points.len()..] {
        assert!((n.dot(*p) + written.offset).abs() < 1e-3, "{p} is off the floor");
    }
}

#[test]
fn with_depth_the_peoples_floor_sizes_the_toddlers_that_the_scene_clouds_floor_inflates() {
    // Issue #14's hard scene 2: two toddlers and a 6-year-old beside two adults, a depth network
    // with a per-frame gamma and a smooth spatial error field. The scene cloud's floor comes out
    // far from the truth, and feet held on it make the children adult-sized (measured: +104,
    // +85 and +50 %); the floor under the people's planted feet does not bend with the depth.
    // Two seconds (1.5 s is the shortest clip that takes the people's floor with depth).
    let s = synthesized(&SynthConfig {
        scene: "captured".into(),
        seed: 2,
        frames: 60,
        hard: true,
        ..SynthConfig::default()
    });
    let run = |floor_from| {
        let mut config = FitConfig::default();
        config.optimize.iterations = 150;
        config.optimize.floor_from = floor_from;
        fit(&s.obs, &s.tracks, &s.model, &config).unwrap()
    };
    let children = |m: &Metrics| -> Vec<f64> {
        m.people
            .iter()
            .zip(&s.truth.people)
            .filter(|(_, t)| !t.preset.starts_with("adult"))
            .map(|(p, _)| p.height_error_pct)
            .collect()
    };
    let people = run(FloorFrom::People);
    let scene = run(FloorFrom::Scene);
    let (people_m, scene_m) =
        (evaluate(&people.result, &s.truth, &s.model), evaluate(&scene.result, &s.truth, &s.model));
    // Measured: −3, −6 and −2 %; MRPE 198 mm.
    assert_eq!(children(&people_m).len(), 3, "{people_m}");
    assert!(children(&people_m).iter().all(|e| e.abs() < 10.0), "the people's floor:\n{people_m}");
    assert!(children(&scene_m).iter().all(|e| e.abs() > 40.0), "the scene cloud's floor:\n{scene_m}");
    assert!(people_m.mrpe_mm < scene_m.mrpe_mm * 0.3, "people:\n{people_m}scene:\n{scene_m}");
    // The feet on the true floor (measured: 1 cm below it and 5 cm above at the median). Not the
    // camera's height: the feet cover a narrow band of depth, which leaves the plane's tilt about
    // it, and so its height under the camera, loosely held (3.06 m against 2.01).
    let off_floor = |m: &Metrics| m.floor_penetration_mm + m.foot_floor_mm;
    assert!(off_floor(&people_m) < 150.0, "the people's floor:\n{people_m}");
    assert!(off_floor(&scene_m) > 300.0, "the scene cloud's floor:\n{scene_m}");
    let source = &people.result.provenance["floor_from"];
    assert_eq!(source, "the people's planted feet");
    assert_eq!(scene.result.provenance["floor_from"], "the scene cloud (RANSAC)");
}

fn mean_height_error(m: &Metrics) -> f64 {
    m.people.iter().map(|p| p.height_error_pct).sum::<f64>() / m.people.len() as f64
}

#[test]
fn the_gauge_sets_the_metric_scale_from_a_start_of_the_wrong_size() {
    // All sizes, translations and depth ranges times k explain the keypoints, the masks and the
    // disparity map as well as before: the metric scale is a gauge. From a start 25 % too large
    // (the same picture, everyone too big and too far) the gauge move (adults at the stature
    // prior's mean) brings everyone back; with it and E_scale off the wrong size stays.
    let s = scene(20, 1);
    let mut config = FitConfig::default();
    config.optimize.iterations = 150;
    config.optimize.start_scale = 1.25;
    let anchored = evaluate(&fit(&s.obs, &s.tracks, &s.model, &config).unwrap().result, &s.truth, &s.model);
    for term in ["stature", "scale"] {
        *config.optimize.weights.get_mut(term).expect("a term") = 0.0;
    }
    let free = evaluate(&fit(&s.obs, &s.tracks, &s.model, &config).unwrap().result, &s.truth, &s.model);
    assert!(mean_height_error(&anchored).abs() < 4.0, "anchored:\n{anchored}");
    assert!(mean_height_error(&free) > 10.0, "free:\n{free}");
    assert!(anchored.mrpe_mm < free.mrpe_mm * 0.5, "anchored:\n{anchored}free:\n{free}");
}

#[test]
fn no_weight_in_metres_changes_the_scenes_size() {
    // The paper's speed term is in metres per frame: scaled by 1/4 or 4 it once moved everyone's
    // size (issue #14: without it, everyone 1.5 times too tall). With the gauge anchored, and the
    // fit's speed term measured against each person's distance, the heights hardly move.
    let s = scene(20, 2);
    let heights = |speed: f64, stature: f64| -> f64 {
        let mut config = FitConfig::default();
        // The default iterations: at 120 the sizes under a speed term four times as strong had not
        // converged yet (adults +6.1 % against +1.5 %).
        config.optimize.iterations = 250;
        *config.optimize.weights.get_mut("speed").expect("a term") *= speed;
        *config.optimize.weights.get_mut("stature").expect("a term") *= stature;
        let m = evaluate(&fit(&s.obs, &s.tracks, &s.model, &config).unwrap().result, &s.truth, &s.model);
        // The adults' mean (the child's size relative to them is the evidence's, and the speed
        // term's weight may move it).
        let adults: Vec<f64> = m
            .people
            .iter()
            .zip(&s.truth.people)
            .filter(|(_, t)| t.preset.starts_with("adult"))
            .map(|(p, _)| p.height_error_pct)
            .collect();
        adults.iter().sum::<f64>() / adults.len() as f64
    };
    // Measured: adults +1.47 % at both weights (free: +3.6 % and +1.8 %).
    let (weak, strong) = (heights(0.25, 1.0), heights(4.0, 1.0));
    assert!(
        (weak - strong).abs() < 0.5,
        "adults' height error {weak:+.2} % at speed ×¼, {strong:+.2} % at ×4"
    );
}

#[test]
fn the_translations_follow_the_motion_without_the_jitter_of_the_papers_speed_weight() {
    // Issue #14's hard scene 4 (correlated heavy-tailed keypoint noise, a per-frame gamma on the
    // disparity), 1.5 s: at the paper's λ_speed = 0.05 the roots shake from frame to frame.
    // Against the paper's term (in metres, 0.05); measured (release, 120 iterations, the term in
    // metres at 0.2): e_smooth 20.6 → 11.0 mm, MRPE 285 → 254 mm. Both fits keep the start's
    // floor: the second look (`floor::second_look_normal`) reads the feet the speed term has
    // shaped, and on this 1.5 s clip it is taken under one term and not the other (the fitted
    // feet trace one line), which would compare floors, not speed terms.
    let s = synthesized(&SynthConfig::hard("captured", 4, 45));
    let metrics = |speed: Option<f64>| {
        let mut config = FitConfig::default();
        config.optimize.iterations = 120;
        config.optimize.second_floor_look = false;
        if let Some(w) = speed {
            *config.optimize.weights.get_mut("speed").expect("a term") = w;
            config.optimize.speed_relative = false;
        }
        evaluate(&fit(&s.obs, &s.tracks, &s.model, &config).unwrap().result, &s.truth, &s.model)
    };
    let (ours, papers) = (metrics(None), metrics(Some(0.05)));
    assert!(ours.e_smooth_mm < 0.7 * papers.e_smooth_mm, "λ 0.2:\n{ours}λ 0.05:\n{papers}");
    assert!(ours.mrpe_mm < papers.mrpe_mm, "λ 0.2:\n{ours}λ 0.05:\n{papers}");
}

#[test]
fn frames_filled_between_sightings_are_flagged_and_score_below_every_observed_one() {
    let mut s = scene(24, 1);
    // Hide the first person's poses in frames 8–11: unconfident keypoints, so association
    // sees nobody there and bridges the gap (the indices of bodies and masks stay valid).
    let person = &s.tracks.people[0];
    let hidden = 8..12;
    for t in hidden.clone() {
        let detection = person.frames[t].detection.expect("the synthetic person is seen in every frame");
        s.obs.detections[t].poses[detection].keypoints.iter_mut().for_each(|k| k[2] = 0.0);
    }
    let tracks = associate(&s.obs, &s.model, &AssociateConfig::default()).unwrap();
    let mut config = FitConfig::default();
    config.optimize.iterations = 10;
    let result = fit(&s.obs, &tracks, &s.model, &config).unwrap().result;
    let mut filled = Vec::new();
    for p in &result.people {
        assert_eq!(p.observed.len(), p.frames.len(), "person {}: one flag per frame", p.id);
        let track = &tracks.people[p.id];
        let lowest_observed = p
            .observed
            .iter()
            .zip(&p.scores)
            .filter(|(o, _)| **o)
            .map(|(_, s)| *s)
            .fold(f64::INFINITY, f64::min);
        assert!(lowest_observed > 0.0);
        for (i, &t) in p.frames.iter().enumerate() {
            assert_eq!(p.observed[i], track.frames[t].valid, "person {} frame {t}", p.id);
            if !p.observed[i] {
                filled.push((p.id, t));
                assert!(
                    p.scores[i] < lowest_observed,
                    "person {} frame {t}: a fill scores {}",
                    p.id,
                    p.scores[i]
                );
            }
        }
    }
    // Exactly the hidden frames are filled, besides the gaps the scene has of itself (someone
    // walking behind someone else).
    let mut expected: Vec<(usize, usize)> = hidden.map(|t| (0, t)).collect();
    for (id, p) in s.tracks.people.iter().enumerate() {
        let seen: Vec<usize> = (0..p.frames.len()).filter(|&t| p.frames[t].valid).collect();
        let (first, last) = (seen[0], *seen.last().unwrap());
        expected.extend((first..=last).filter(|&t| !p.frames[t].valid).map(|t| (id, t)));
    }
    expected.sort();
    filled.sort();
    assert_eq!(filled, expected);
    // Written and read back, the flags survive; a file whose flags do not cover its frames is refused.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("result.json");
    result.write(&path).unwrap();
    let read = mocap::export::CaptureResult::read(&path).unwrap();
    let flags =
        |r: &mocap::export::CaptureResult| r.people.iter().map(|p| p.observed.clone()).collect::<Vec<_>>();
    assert_eq!(flags(&read), flags(&result));
    let mut broken = result.clone();
    broken.people[0].observed.pop();
    broken.write(&path).unwrap();
    let error = mocap::export::CaptureResult::read(&path).unwrap_err().to_string();
    assert!(error.contains("observed flags"), "{error}");
}

#[test]
fn the_robust_2d_loss_is_dragged_less_by_keypoints_placed_wrong() {
    // Exact keypoints but a fifth of them 10–30 % of the person's height off, confidently: under
    // the plain square they pull the limbs after them, under Geman-McClure (`--robust-2d`) much
    // less (seeds 5–8: MPJPE 6–15 % lower).
    let s = synthesized(&SynthConfig {
        frames: 30,
        seed: 5,
        noise: 0.0,
        outliers: 0.2,
        ..SynthConfig::default()
    });
    let mpjpe = |robust: Option<f64>| {
        let mut config = FitConfig::default();
        config.optimize.iterations = 120;
        config.optimize.joints_robust_scale = robust;
        let fitted = fit(&s.obs, &s.tracks, &s.model, &config).unwrap();
        let provenance = fitted.result.provenance["joints_loss"].as_str().unwrap().to_owned();
        (evaluate(&fitted.result, &s.truth, &s.model).mpjpe_rel_mm, provenance)
    };
    let (square, square_loss) = mpjpe(None);
    let (robust, robust_loss) = mpjpe(Some(mocap::fit::energy::joints::ROBUST_SCALE));
    assert!(square_loss.starts_with("squared") && robust_loss.starts_with("Geman-McClure"));
    assert!(robust < 0.95 * square, "MPJPE robust {robust:.1} mm vs squared {square:.1} mm");
}

#[test]
fn the_floor_refits_move_its_height_and_its_tilt_only_when_asked() {
    // The people's floor as found at the start (one iteration: no refit yet), then after 60
    // iterations (refits from iteration 40, every 10): never refitted (the bench's
    // `fixed-floor`), refitted in height only (the default: the tilt stays the start's), or in
    // height and tilt (`refit-tilt`).
    let s =
        synthesized(&SynthConfig { scene: "family".into(), seed: 1, frames: 60, ..SynthConfig::default() });
    let floor = |iterations, refit, tilt| {
        let mut config = FitConfig::default();
        config.optimize.iterations = iterations;
        config.optimize.refit_floor = refit;
        config.optimize.refit_floor_tilt = tilt;
        let out = fit(&s.obs, &s.tracks, &s.model, &config).unwrap();
        let floor = out.result.floor.expect("a floor from the people");
        (glam::DVec3::from_array(floor.normal), floor.offset)
    };
    let (start, _) = floor(1, true, false);
    let (fixed, fixed_offset) = floor(60, false, false);
    let (height_only, refitted_offset) = floor(60, true, false);
    let (tilted, _) = floor(60, true, true);
    assert!(fixed.angle_between(start) < 1e-9, "kept {fixed} against the start's {start}");
    assert!(height_only.angle_between(start) < 1e-9, "height refitted: {height_only} against {start}");
    assert!(
        (refitted_offset - fixed_offset).abs() > 1e-4,
        "the refits move the height: {refitted_offset} m against {fixed_offset} m"
    );
    assert!(tilted.angle_between(start) > 1e-4, "tilt refitted: {tilted} against the start's {start}");
    // Without depth nothing but the image moves the bodies, and the refits turn the floor too.
    let depthless = synthesized(&SynthConfig {
        scene: "family".into(),
        seed: 1,
        frames: 60,
        no_depth: true,
        ..SynthConfig::default()
    });
    let normal = |iterations| {
        let mut config = FitConfig::default();
        config.optimize.iterations = iterations;
        let out = fit(&depthless.obs, &depthless.tracks, &depthless.model, &config).unwrap();
        glam::DVec3::from_array(out.result.floor.expect("a floor from the people").normal)
    };
    let (start, refitted) = (normal(1), normal(60));
    assert!(refitted.angle_between(start) > 1e-4, "without depth: {refitted} against the start's {start}");
}

#[test]
fn the_depth_weighs_less_where_the_people_give_a_floor() {
    // Family scenes walk: their feet give a floor, and the depth term drops to its share on it.
    // Static scenes' people stand still: no floor from them, and the depth keeps its full weight
    // (there it is what places everyone). provenance.weights reports the weight the fit used.
    let used = |scene: &str| {
        let s =
            synthesized(&SynthConfig { scene: scene.into(), seed: 1, frames: 60, ..SynthConfig::default() });
        let mut config = FitConfig::default();
        config.optimize.iterations = 1;
        let out = fit(&s.obs, &s.tracks, &s.model, &config).unwrap();
        let floor_from = out.result.provenance.get("floor_from").and_then(|v| v.as_str()).map(str::to_owned);
        (out.result.provenance["weights"]["depth"].as_f64().unwrap(), floor_from)
    };
    let defaults = mocap::fit::optimize::OptimizeConfig::default();
    let full = defaults.weights.get("depth").unwrap();
    let (walking, floor) = used("family");
    assert_eq!(floor.as_deref(), Some("the people's planted feet"));
    assert!((walking - full * defaults.depth_weight_on_people_floor).abs() < 1e-12, "family: {walking}");
    let (standing, floor) = used("static");
    assert_ne!(floor.as_deref(), Some("the people's planted feet"));
    assert_eq!(standing, full, "static: {standing}");
}

#[test]
fn walkers_feet_thickened_by_steep_rays_still_give_the_floor() {
    // Hard seeds 19 and 22: cameras tilted 23° down, walkers whose feet at their apparent sizes,
    // each at its own frame's range, pool into a cloud 0.17–0.20 as thick as it is wide
    // (`fit::floor::MAX_FLATNESS`). Refused, the fit fell back on the depth's scene cloud, 10.4°
    // and 8.4° off, and sized seed 22's toddler +41 %. The people's floor at the start is within
    // 2.5° of the truth from those feet, and within 3.5° from the same feet at their people's
    // smoothed ranges (3.0° and 2.1°: `the_start_reads_the_feet_at_each_persons_smoothed_range`).
    for seed in [19, 22] {
        let s = synthesized(&SynthConfig::hard("captured", seed, 90));
        for (ranges, limit) in
            [(StartRanges::AsPlaced, 2.5), (StartRanges::Smoothed, 3.5), (StartRanges::Either, 2.5)]
        {
            let mut config = FitConfig::default();
            config.optimize.iterations = 1;
            config.optimize.start_ranges = ranges;
            let out = fit(&s.obs, &s.tracks, &s.model, &config).unwrap();
            assert_eq!(
                out.result.provenance["floor_from"].as_str(),
                Some("the people's planted feet"),
                "seed {seed}, {ranges:?} ranges"
            );
            let found = glam::DVec3::from_array(out.result.floor.expect("a floor").normal);
            let truth = glam::DVec3::from_array(s.truth.floor.normal);
            let error = found.angle_between(truth).to_degrees();
            assert!(error < limit, "seed {seed}, {ranges:?} ranges: the floor {error:.2}° off");
        }
    }
}

#[test]
fn the_start_reads_the_feet_at_each_persons_smoothed_range() {
    // Hard seed 80 (a camera 2.44 m up, tilted 17.6° down; two adults and a 6-year-old walking
    // 5–7 m away): each frame's apparent size puts a body's range 6 % wrong from frame to frame,
    // 30–40 cm along rays that dip only a few degrees across a person's walk. From those feet,
    // where they spread too little to do without the image's verticals, the verticals turned the
    // start's floor 25° off (the camera 4.7 m up), and the fit kept it. Read at each person's
    // range smoothed over time (`fit::range_smoothing`), with the verticals at a tenth of their
    // weight, the same feet put it within 2°.
    let s = synthesized(&SynthConfig::hard("captured", 80, 90));
    let error = |ranges: StartRanges| {
        let mut config = FitConfig::default();
        config.optimize.iterations = 1;
        config.optimize.start_ranges = ranges;
        let out = fit(&s.obs, &s.tracks, &s.model, &config).unwrap();
        let found = glam::DVec3::from_array(out.result.floor.expect("a floor from the people").normal);
        found.angle_between(glam::DVec3::from_array(s.truth.floor.normal)).to_degrees()
    };
    let (raw, smoothed, either) =
        (error(StartRanges::AsPlaced), error(StartRanges::Smoothed), error(StartRanges::Either));
    assert!(smoothed < 3.0 && raw > 10.0, "smoothed ranges {smoothed:.2}° off, each frame's own {raw:.2}°");
    // Read both ways (`StartRanges::Either`), they disagree, and the smoothed is taken.
    assert_eq!(either, smoothed);
}

#[test]
fn the_floor_looked_at_again_from_the_fitted_bodies_is_nearer_the_truth() {
    // Hard seed 10 (a camera tilted 19° down): the start's floor, from bodies placed frame by frame
    // by their apparent size and each foot at its own frame's range, is 7.4° off. At iteration 30
    // (`scene_from`), before the floor holds the feet, energy I has fitted each person's one shape
    // to the whole clip, and the same feet give it within 3°. The tilt is never refitted with
    // depth, so 31 iterations show the final normal. (At the people's smoothed ranges,
    // `StartRanges::Smoothed`, the start is 4.5° off and the second look 3.9°.)
    let s = synthesized(&SynthConfig::hard("captured", 10, 90));
    let error = |second_look: bool| {
        let mut config = FitConfig::default();
        config.optimize.iterations = 31;
        config.optimize.second_floor_look = second_look;
        config.optimize.start_ranges = StartRanges::AsPlaced;
        let out = fit(&s.obs, &s.tracks, &s.model, &config).unwrap();
        let found = glam::DVec3::from_array(out.result.floor.expect("a floor from the people").normal);
        found.angle_between(glam::DVec3::from_array(s.truth.floor.normal)).to_degrees()
    };
    let (once, twice) = (error(false), error(true));
    assert!(twice < 4.0 && twice < 0.6 * once, "looked at again {twice:.2}° off, once {once:.2}°");
}
