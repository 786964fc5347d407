//! Metrics against a synthetic scene's truth: a perfect capture scores perfectly, and each kind
//! of error moves exactly the metric it should.

use std::path::Path;

use mocap::body::BodyModel;
use mocap::eval::evaluate;
use mocap::export::{CaptureResult, FrameRange, PersonResult};
use mocap::synth::{SynthConfig, Truth, synthesize};

fn scene() -> (Truth, BodyModel, tempfile::TempDir) {
    let model =
        BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let config = SynthConfig { frames: 20, width: 320, height: 180, ..SynthConfig::default() };
    synthesize(dir.path(), &config, &model).unwrap();
    (Truth::read(&dir.path().join("gt.json")).unwrap(), model, dir)
}

/// The truth written as a capture, with `edit` applied to each person's joints and translation.
fn as_result(truth: &Truth, model: &BodyModel, edit: impl Fn(usize, usize, &mut [f64; 3])) -> CaptureResult {
    let mut result = CaptureResult::new(truth.fps, truth.intrinsics, &model.name, &model.sha256);
    result.frames = truth.frames.iter().map(|f| FrameRange { z_near: f.z_near, z_far: f.z_far }).collect();
    for (n, p) in truth.people.iter().enumerate() {
        let frames: Vec<usize> = (0..truth.frames.len()).collect();
        let mut joints = p.joints.clone();
        let mut transl = p.transl.clone();
        for t in 0..frames.len() {
            for j in joints[t].iter_mut() {
                edit(n, t, j);
            }
            edit(n, t, &mut transl[t]);
        }
        result.people.push(PersonResult {
            id: 10 + n,
            scale: p.scale,
            betas: p.betas.clone(),
            frames,
            pose: p.pose.clone(),
            transl,
            joints,
        });
    }
    result
}

#[test]
fn the_truth_scores_perfectly() {
    let (truth, model, _dir) = scene();
    let m = evaluate(&as_result(&truth, &model, |_, _, _| {}), &truth, &model);
    assert!(m.mrpe_mm < 1e-9 && m.mpjpe_rel_mm < 1e-9, "{m}");
    assert_eq!(
        (m.pck_rel_150, m.pck_abs_150, m.root_recall_25, m.root_precision_25, m.coverage),
        (1.0, 1.0, 1.0, 1.0, 1.0)
    );
    assert!(m.e_smooth_mm < 1e-9);
    assert!(m.floor_penetration_mm < 5.0, "the truth stands on the floor: {m}");
    // The synthetic gait plants its feet: the truth hardly skates.
    assert!(m.foot_skating < 0.1, "{m}");
    for p in &m.people {
        assert_eq!(p.predicted_id, Some(10 + p.truth_id));
        assert!(p.height_error_pct.abs() < 1e-6);
    }
}

#[test]
fn each_error_moves_its_metric() {
    let (truth, model, _dir) = scene();
    // Person 0 pushed 10 cm away: MRPE 100 mm for them, root-relative metrics untouched.
    let m = evaluate(
        &as_result(&truth, &model, |n, _, p| {
            if n == 0 {
                p[2] += 0.1
            }
        }),
        &truth,
        &model,
    );
    assert!((m.people[0].mrpe_mm - 100.0).abs() < 1e-6 && m.people[1].mrpe_mm < 1e-9, "{m}");
    assert!(m.mpjpe_rel_mm < 1e-9 && m.pck_rel_150 == 1.0);
    assert_eq!(m.root_recall_25, 1.0);
    // 30 cm: the root is no longer detected at 25 cm, and absolute PCK drops.
    let m = evaluate(
        &as_result(&truth, &model, |n, _, p| {
            if n == 0 {
                p[2] += 0.3
            }
        }),
        &truth,
        &model,
    );
    assert!(m.root_recall_25 < 0.75 && m.root_recall_25 > 0.5, "{m}");
    assert!(m.pck_abs_150 < 0.75, "{m}");
    // Jitter: alternating ±1 cm moves e_smooth and acceleration, not MRPE much.
    let m = evaluate(
        &as_result(&truth, &model, |_, t, p| p[0] += if t % 2 == 0 { 0.01 } else { -0.01 }),
        &truth,
        &model,
    );
    assert!(m.e_smooth_mm > 5.0 && m.accel_mm > 30.0 && m.mrpe_mm < 10.5, "{m}");
    // Sliding everyone sideways 3 cm a frame: planted feet skate.
    let m = evaluate(&as_result(&truth, &model, |_, t, p| p[0] += 0.03 * t as f64), &truth, &model);
    assert!(m.foot_skating > 0.9, "{m}");
    // Sinking everyone 10 cm into the floor (floor normal points up).
    let n = truth.floor.normal;
    let m = evaluate(
        &as_result(&truth, &model, |_, _, p| (0..3).for_each(|a| p[a] -= 0.1 * n[a])),
        &truth,
        &model,
    );
    assert!(m.floor_penetration_mm > 70.0, "{m}");
}

#[test]
fn people_are_matched_whatever_their_order() {
    let (truth, model, _dir) = scene();
    let mut result = as_result(&truth, &model, |_, _, _| {});
    result.people.reverse();
    let m = evaluate(&result, &truth, &model);
    assert!(m.mrpe_mm < 1e-9);
    for p in &m.people {
        assert_eq!(p.predicted_id, Some(10 + p.truth_id));
    }
    // A missing person lowers coverage and recall, not the matched people's errors.
    result.people.pop();
    let m = evaluate(&result, &truth, &model);
    assert!(m.coverage < 0.8 && m.mrpe_mm < 1e-9, "{m}");
    assert!(m.people.iter().any(|p| p.predicted_id.is_none()));
}

#[test]
fn results_round_trip_and_malformed_ones_are_refused() {
    let (truth, model, dir) = scene();
    let result = as_result(&truth, &model, |_, _, _| {});
    let path = dir.path().join("result.json");
    result.write(&path).unwrap();
    assert_eq!(CaptureResult::read(&path).unwrap(), result);
    let mut broken = result.clone();
    broken.people[0].joints.pop();
    broken.write(&path).unwrap();
    assert!(CaptureResult::read(&path).is_err());
    std::fs::write(&path, "{}").unwrap();
    assert!(CaptureResult::read(&path).is_err());
}
