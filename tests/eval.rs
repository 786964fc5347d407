//! Metrics against a synthetic scene's truth: a perfect capture scores perfectly, and each kind
//! of error moves exactly the metric it should.

use std::path::Path;

use glam::DVec3;
use mocap::body::BodyModel;
use mocap::eval::{ROOT_THRESHOLD_MM, ScoredRoot, evaluate, root_average_precision};
use mocap::export::{CaptureResult, FrameRange, PersonResult, ResultError};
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
            scores: Vec::new(),
            observed: Vec::new(),
        });
    }
    result
}

/// `edit` applied to person 0's joints and translation only.
fn person_0(edit: impl Fn(&mut [f64; 3])) -> impl Fn(usize, usize, &mut [f64; 3]) {
    move |n, _, p| {
        if n == 0 {
            edit(p)
        }
    }
}

#[test]
fn the_truth_scores_perfectly() {
    let (truth, model, _dir) = scene();
    let m = evaluate(&as_result(&truth, &model, |_, _, _| {}), &truth, &model);
    assert!(m.mrpe_mm < 1e-9 && m.mpjpe_rel_mm < 1e-9, "{m}");
    assert_eq!(
        (m.pck_rel_150, m.pck_abs_150, m.root_recall_25, m.root_precision_25, m.root_ap_25, m.coverage),
        (1.0, 1.0, 1.0, 1.0, 1.0, 1.0)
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
    let m = evaluate(&as_result(&truth, &model, person_0(|p| p[2] += 0.1)), &truth, &model);
    assert!((m.people[0].mrpe_mm - 100.0).abs() < 1e-6 && m.people[1].mrpe_mm < 1e-9, "{m}");
    assert!(m.mpjpe_rel_mm < 1e-9 && m.pck_rel_150 == 1.0);
    assert_eq!(m.root_recall_25, 1.0);
    // 30 cm: the root is no longer detected at 25 cm, and absolute PCK drops.
    let m = evaluate(&as_result(&truth, &model, person_0(|p| p[2] += 0.3)), &truth, &model);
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
fn the_root_error_splits_along_and_across_the_ray_and_the_floor_error_is_reported() {
    let (truth, model, _dir) = scene();
    // Person 0 scaled by 1.1 about the camera: 10 % too far along their ray, nothing across it.
    let m = evaluate(
        &as_result(&truth, &model, person_0(|p| p.iter_mut().for_each(|v| *v *= 1.1))),
        &truth,
        &model,
    );
    let range_mm = 1000.0 * DVec3::from_array(truth.people[0].joints[0][0]).length();
    let person = &m.people[0];
    assert!(person.root_along_ray_mm > 0.09 * range_mm && person.root_along_ray_mm < 0.11 * range_mm, "{m}");
    assert!(person.root_across_ray_mm < 1e-6, "{m}");
    // Pushed 20 cm sideways (x): across the ray, and little along it (the people stand near the
    // image's middle, so their rays are near z).
    let m = evaluate(&as_result(&truth, &model, person_0(|p| p[0] += 0.2)), &truth, &model);
    let person = &m.people[0];
    assert!(person.root_across_ray_mm > 150.0 && person.root_along_ray_mm.abs() < 100.0, "{m}");
    // No floor in the result: no floor errors; the true floor: none; one turned by 2° about the
    // camera's x axis and 10 % lower: those errors.
    assert_eq!((m.floor_tilt_error_deg, m.camera_height_error_pct), (None, None));
    let mut result = as_result(&truth, &model, |_, _, _| {});
    result.floor = Some(mocap::export::Floor { normal: truth.floor.normal, offset: truth.floor.offset });
    let m = evaluate(&result, &truth, &model);
    assert!(m.floor_tilt_error_deg.unwrap() < 1e-6 && m.camera_height_error_pct.unwrap().abs() < 1e-9);
    let turned = glam::DMat3::from_rotation_x(2f64.to_radians()) * DVec3::from_array(truth.floor.normal);
    result.floor = Some(mocap::export::Floor { normal: turned.to_array(), offset: 0.9 * truth.floor.offset });
    let m = evaluate(&result, &truth, &model);
    assert!((m.floor_tilt_error_deg.unwrap() - 2.0).abs() < 1e-6, "{m}");
    assert!((m.camera_height_error_pct.unwrap() + 10.0).abs() < 1e-6, "{m}");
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
    // Unscored, the root AP is one operating point: precision (1) × recall.
    assert!((m.root_ap_25 - m.root_recall_25).abs() < 1e-12 && m.root_precision_25 == 1.0, "{m}");
}

/// A root prediction `x_mm` millimetres along x.
fn at(frame: usize, person: usize, score: f64, x_mm: f64) -> ScoredRoot {
    ScoredRoot { frame, person, score, root_mm: DVec3::new(x_mm, 0.0, 3000.0) }
}

fn ap(truth_x_mm: &[&[f64]], predictions: &[ScoredRoot]) -> f64 {
    let truth: Vec<Vec<DVec3>> =
        truth_x_mm.iter().map(|f| f.iter().map(|&x| DVec3::new(x, 0.0, 3000.0)).collect()).collect();
    root_average_precision(&truth, predictions, ROOT_THRESHOLD_MM)
}

#[test]
fn root_ap_of_a_hand_computed_case() {
    // Two frames, people A at x = 0 and B at x = 2 m in both: 4 positives. Ranked:
    //   0.9 frame 0, 1 m from anyone   FP  tp 0 fp 1  P 0    R 0
    //   0.8 frame 0 on A               TP  tp 1 fp 1  P 1/2  R 1/4
    //   0.6 frame 1 on A               TP  tp 2 fp 1  P 2/3  R 2/4
    //   0.5 frame 1 on A again         FP  tp 2 fp 2  P 1/2  R 2/4
    //   0.3 frame 0 on B               TP  tp 3 fp 2  P 3/5  R 3/4
    // B in frame 1 is missed. Interpolated precision (best at that recall or beyond): 2/3 at
    // R 1/4 and 2/4, 3/5 at R 3/4, so AP = 1/4·2/3 + 1/4·2/3 + 1/4·3/5 = 29/60.
    let predictions = [
        at(0, 1, 0.9, 1000.0),
        at(0, 2, 0.8, 10.0),
        at(1, 2, 0.6, -20.0),
        at(1, 3, 0.5, 30.0),
        at(0, 4, 0.3, 2100.0),
    ];
    let truth: [&[f64]; 2] = [&[0.0, 2000.0], &[0.0, 2000.0]];
    assert!((ap(&truth, &predictions) - 29.0 / 60.0).abs() < 1e-12);
    // The order of the input does not matter, only the scores.
    let mut reversed = predictions;
    reversed.reverse();
    assert_eq!(ap(&truth, &reversed), ap(&truth, &predictions));
}

#[test]
fn root_ap_is_one_for_a_perfect_detection_and_falls_with_misses() {
    let truth: [&[f64]; 2] = [&[0.0, 2000.0], &[0.0, 2000.0]];
    let perfect = [at(0, 1, 0.7, 0.0), at(0, 2, 0.9, 2000.0), at(1, 1, 0.2, 5.0), at(1, 2, 1.0, 1990.0)];
    assert_eq!(ap(&truth, &perfect), 1.0);
    // 249 mm still counts, 250 mm does not (3DMPPE's strict `< thr`).
    assert_eq!(ap(&[&[0.0]], &[at(0, 1, 1.0, 249.0)]), 1.0);
    assert_eq!(ap(&[&[0.0]], &[at(0, 1, 1.0, 250.0)]), 0.0);
    // Three of four found, no false positive: AP = recall.
    assert!((ap(&truth, &perfect[..3]) - 0.75).abs() < 1e-12);
    assert_eq!(ap(&truth, &[]), 0.0);
    assert!(ap(&[&[], &[]], &perfect).is_nan(), "no ground truth, no AP");
}

#[test]
fn root_ap_counts_duplicates_as_false_positives() {
    // One person, predicted twice in the same place.
    let truth: [&[f64]; 1] = [&[0.0]];
    // Equal scores: one operating point, precision 1/2 × recall 1.
    assert_eq!(ap(&truth, &[at(0, 1, 1.0, 0.0), at(0, 2, 1.0, 0.0)]), 0.5);
    // A duplicate ranked below every detection costs nothing.
    assert_eq!(ap(&truth, &[at(0, 1, 0.9, 0.0), at(0, 2, 0.1, 0.0)]), 1.0);
    // Ranked above the detection of someone else it does. A and B, ranked:
    //   0.9 on A   TP  P 1    R 1/2
    //   0.8 on A   FP  P 1/2  R 1/2
    //   0.7 on B   TP  P 2/3  R 1
    // Interpolated: 1 at R 1/2, 2/3 at R 1, so AP = 1/2·1 + 1/2·2/3 = 5/6.
    let two: [&[f64]; 1] = [&[0.0, 2000.0]];
    let ranked = [at(0, 1, 0.9, 0.0), at(0, 2, 0.8, 0.0), at(0, 3, 0.7, 2000.0)];
    assert!((ap(&two, &ranked) - 5.0 / 6.0).abs() < 1e-12);
    // A prediction in a frame past the truth is a false positive too.
    assert_eq!(ap(&truth, &[at(0, 1, 1.0, 0.0), at(5, 1, 1.0, 0.0)]), 0.5);
}

#[test]
fn root_ap_takes_the_nearest_untaken_root() {
    // Two people 20 cm apart. The first prediction is nearest to B and takes it; the second is
    // nearest to B as well, but A is free and within 25 cm, so it is a true positive (3DMPPE's
    // script, which looks only at the nearest root, would count it as a false positive).
    let truth: [&[f64]; 1] = [&[0.0, 200.0]];
    assert_eq!(ap(&truth, &[at(0, 1, 0.9, 150.0), at(0, 2, 0.8, 120.0)]), 1.0);
    // Equal scores are ranked by person id, whatever the input order.
    let a = [at(0, 7, 0.5, 150.0), at(0, 3, 0.5, 400.0)];
    let b = [a[1], a[0]];
    assert_eq!(ap(&truth, &a), ap(&truth, &b));
}

#[test]
fn scores_rank_the_predictions_of_a_capture() {
    let (truth, model, _dir) = scene();
    let mut result = as_result(&truth, &model, |_, _, _| {});
    let frames = truth.frames.len();
    for p in &mut result.people {
        p.scores = vec![0.9; frames];
    }
    // A duplicate of person 0, one frame in four, ranked below every real detection: precision
    // drops, the AP does not.
    let mut duplicate = result.people[0].clone();
    duplicate.id = 99;
    let keep: Vec<usize> = (0..frames).filter(|t| t % 4 == 0).collect();
    duplicate.frames = keep.clone();
    duplicate.pose = keep.iter().map(|&t| duplicate.pose[t].clone()).collect();
    duplicate.transl = keep.iter().map(|&t| duplicate.transl[t]).collect();
    duplicate.joints = keep.iter().map(|&t| duplicate.joints[t].clone()).collect();
    duplicate.scores = vec![0.1; keep.len()];
    result.people.push(duplicate);
    let m = evaluate(&result, &truth, &model);
    assert!(m.root_precision_25 < 1.0 && m.root_ap_25 == 1.0, "{m}");
    // Duplicates on top and person 0 at the bottom: the duplicates take person 0's truth in their
    // frames, so person 0's own predictions there become false positives; they share person 0's
    // score with its true positives elsewhere, and reaching full recall now costs precision.
    let last = result.people.len() - 1;
    result.people[last].scores.fill(1.0);
    result.people[0].scores.fill(0.05);
    let m = evaluate(&result, &truth, &model);
    assert!(m.root_ap_25 < 1.0 && m.root_ap_25 > 0.5, "{m}");
    // Unscored: one operating point, AP = precision × recall.
    for p in &mut result.people {
        p.scores.clear();
    }
    let m = evaluate(&result, &truth, &model);
    assert!((m.root_ap_25 - m.root_precision_25 * m.root_recall_25).abs() < 1e-12, "{m}");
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

#[test]
fn results_without_scores_still_read() {
    let (truth, model, dir) = scene();
    let result = as_result(&truth, &model, |_, _, _| {});
    let path = dir.path().join("result.json");
    result.write(&path).unwrap();
    // Empty scores are left out of the file, which is then what a result from before scores is.
    assert!(!std::fs::read_to_string(&path).unwrap().contains("scores"));
    let read = CaptureResult::read(&path).unwrap();
    assert!(read.people.iter().all(|p| p.scores.is_empty()));
    // And scores, when there are some, round-trip.
    let mut scored = result.clone();
    scored.people[0].scores = (0..truth.frames.len()).map(|t| t as f64 / truth.frames.len() as f64).collect();
    scored.write(&path).unwrap();
    assert_eq!(CaptureResult::read(&path).unwrap(), scored);
}

#[test]
fn bad_scores_are_refused() {
    let (truth, model, dir) = scene();
    let result = as_result(&truth, &model, |_, _, _| {});
    let path = dir.path().join("result.json");
    let frames = truth.frames.len();
    for (scores, what) in [
        (vec![0.5; frames - 1], "scores for"),
        (vec![0.5; frames + 1], "scores for"),
        ([vec![0.5; frames - 1], vec![1.5]].concat(), "not a confidence"),
        ([vec![-0.1], vec![0.5; frames - 1]].concat(), "not a confidence"),
    ] {
        let mut broken = result.clone();
        broken.people[1].scores = scores;
        broken.write(&path).unwrap();
        match CaptureResult::read(&path) {
            Err(e @ ResultError::Scores { person: 11, .. }) => {
                let message = e.to_string();
                assert!(message.contains("result.json") && message.contains("person 11"), "{message}");
                assert!(message.contains(what), "{message}");
            }
            other => panic!("expected a scores error, got {other:?}"),
        }
    }
    // JSON has no NaN: a NaN score is written as null, which does not read as a number.
    let mut broken = result.clone();
    broken.people[1].scores = vec![f64::NAN; frames];
    broken.write(&path).unwrap();
    assert!(matches!(CaptureResult::read(&path), Err(ResultError::Malformed { .. })));
}

#[test]
fn person_frames_that_match_nobody_are_counted_as_observed_or_filled() {
    let (truth, model, _dir) = scene();
    assert_eq!(evaluate(&as_result(&truth, &model, |_, _, _| {}), &truth, &model).phantom_observed, 0);
    // Person 0 one metre off in frames 0–4: five person-frames that match no true person; the
    // result flags frames 0–1 as filled.
    let mut result = as_result(&truth, &model, |n, t, p| {
        if n == 0 && t < 5 {
            p[0] += 1.0
        }
    });
    let frames = result.people[0].frames.len();
    result.people[0].observed = (0..frames).map(|t| t >= 2).collect();
    let m = evaluate(&result, &truth, &model);
    assert_eq!((m.phantom_observed, m.phantom_filled), (3, 2), "{m}");
}

#[test]
fn two_people_trading_identities_halfway_are_two_switches() {
    let (truth, model, _dir) = scene();
    let perfect = as_result(&truth, &model, |_, _, _| {});
    assert_eq!(evaluate(&perfect, &truth, &model).identity_switches, 0);
    // From frame 10 on, predicted people 0 and 1 follow each other's truth.
    let mut swapped = perfect.clone();
    let (a, b) = (&perfect.people[0], &perfect.people[1]);
    for t in 10..a.frames.len() {
        swapped.people[0].joints[t] = b.joints[t].clone();
        swapped.people[0].transl[t] = b.transl[t];
        swapped.people[1].joints[t] = a.joints[t].clone();
        swapped.people[1].transl[t] = a.transl[t];
    }
    let m = evaluate(&swapped, &truth, &model);
    assert_eq!(m.identity_switches, 2, "{m}");
    assert_eq!(m.root_recall_25, 1.0, "every root is still found: {m}");
}

#[test]
fn a_prediction_passing_nearer_a_person_does_not_take_their_identity_while_theirs_stays_near() {
    let (truth, model, _dir) = scene();
    // Person 0's prediction 15 cm off all along; in frames 10–12 person 1's prediction passes
    // 5 cm from person 0's root (a misplaced body crossing them).
    let mut result = as_result(&truth, &model, |n, _, p| {
        if n == 0 {
            p[0] += 0.15
        }
    });
    for t in 10..13 {
        let near: Vec<[f64; 3]> =
            truth.people[0].joints[t].iter().map(|j| [j[0] - 0.05, j[1], j[2]]).collect();
        result.people[1].joints[t] = near;
    }
    let m = evaluate(&result, &truth, &model);
    // Greedily nearest first, person 0 would go to prediction 1 and back: two switches.
    assert_eq!(m.identity_switches, 0, "{m}");
    // Prediction 1 in those frames matches nobody.
    assert_eq!(m.phantom_observed, 3, "{m}");
}
