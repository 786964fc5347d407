//! Inverse kinematics from BlazePose-33 world landmarks on the open model: synthetic landmarks
//! from posed bodies (the model's COCO-17 and foot keypoints, hip-centred, camera axes) must give
//! back the pose's 24 joints; noise, low-visibility outliers, other sizes and degenerate input.

use std::f64::consts::PI;
use std::path::Path;

use glam::{DMat3, DVec3};
use mocap::body::ik::{BLAZEPOSE33_NAMES, IkError, IkSolution, IkSolver, Landmarks, NUM_LANDMARKS};
use mocap::body::rotation::{axis_angle, rodrigues};
use mocap::body::synthetic::uniform;
use mocap::body::{BodyModel, BodyParams, JointSet, Vertices, named_pose};

fn open_body() -> BodyModel {
    BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap()
}

/// A deterministic stream of numbers in [-1, 1) and standard normals.
struct Rng(u64, u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(7000 + seed, 0)
    }

    fn next(&mut self) -> f64 {
        self.1 += 1;
        2.0 * uniform(self.0, self.1) - 1.0
    }

    /// Box-Muller.
    fn normal(&mut self) -> f64 {
        let u = 0.5 * (self.next() + 1.0);
        let v = 0.5 * (self.next() + 1.0);
        (-2.0 * (1.0 - u).ln()).sqrt() * (2.0 * PI * v).cos()
    }
}

fn landmark(name: &str) -> usize {
    BLAZEPOSE33_NAMES.iter().position(|n| *n == name).unwrap()
}

/// The camera-frame global orientation of a person turned by `yaw` about their own up axis
/// (0: facing the camera, π: seen from behind) and leaning forward by `lean`.
fn facing(yaw: f64, lean: f64) -> [f64; 3] {
    let upright = DMat3::from_rotation_x(PI);
    axis_angle(&(upright * DMat3::from_rotation_y(yaw) * DMat3::from_rotation_x(lean))).to_array()
}

fn with_orientation(mut pose: Vec<f64>, orient: [f64; 3]) -> Vec<f64> {
    pose[..3].copy_from_slice(&orient);
    pose
}

/// Posing a body at mean shape: its 24 joints and the landmarks BlazePose would report for it,
/// both hip-centred on the COCO hip keypoints, scaled by `scale`.
struct Truth {
    joints: Vec<DVec3>,
    landmarks: Landmarks,
}

struct Fixture {
    model: BodyModel,
    coco: JointSet,
    /// Heel and big toe rows of the keypoint regressor: (landmark, [(vertex, weight)]).
    feet: Vec<(usize, Vec<(usize, f64)>)>,
    solver: IkSolver,
}

impl Fixture {
    fn new() -> Self {
        let model = open_body();
        let coco = JointSet::coco17(&model).unwrap();
        let reg = model.keypoint_regressor().unwrap();
        let feet = [("left_heel", "left_heel"), ("right_heel", "right_heel")]
            .into_iter()
            .chain([("left_big_toe", "left_foot_index"), ("right_big_toe", "right_foot_index")])
            .map(|(kp, lm)| {
                let row = model.keypoint_names.iter().position(|n| n == kp).unwrap();
                (landmark(lm), reg.row(row).collect())
            })
            .collect();
        let solver = IkSolver::new(&model).unwrap();
        Self { model, coco, feet, solver }
    }

    fn truth(&self, pose: &[f64], scale: f64) -> Truth {
        let params = BodyParams { betas: &[], pose, scale, transl: DVec3::new(0.3, -0.2, 4.0) };
        let posed = self.model.forward(&params, Vertices::All);
        let support: Vec<DVec3> = self.coco.support.iter().map(|&v| posed.vertices[v as usize]).collect();
        let coco = self.coco.evaluate(&posed.joints, &support);
        let hips = (coco[11] + coco[12]) * 0.5;
        let mut points = [DVec3::ZERO; NUM_LANDMARKS];
        const SHARED: [usize; 17] = [0, 2, 5, 7, 8, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28];
        for (k, &lm) in SHARED.iter().enumerate() {
            points[lm] = coco[k] - hips;
        }
        for (lm, row) in &self.feet {
            points[*lm] = row.iter().map(|&(v, w)| posed.vertices[v] * w).sum::<DVec3>() - hips;
        }
        // Landmarks the model has no counterpart for: near their neighbours, as BlazePose would.
        for (lm, near) in [(1, 2), (3, 2), (4, 5), (6, 5), (9, 0), (10, 0), (17, 15), (18, 16)] {
            points[lm] = points[near] + DVec3::new(0.01, 0.02, 0.0);
        }
        for (lm, near) in [(19, 15), (20, 16), (21, 15), (22, 16)] {
            points[lm] = points[near] - DVec3::new(0.0, 0.03, 0.01);
        }
        let joints = posed.joints.iter().map(|&j| j - hips).collect();
        Truth { joints, landmarks: Landmarks { points_m: points, visibility: [0.95; NUM_LANDMARKS] } }
    }

    /// The solution's 24 joints at scale 1, hip-centred like the truth's.
    fn joints(&self, solution: &IkSolution) -> Vec<DVec3> {
        self.truth(&solution.pose, 1.0).joints
    }
}

/// (mean, max, argmax) of the joint distances, metres.
fn joint_errors(truth: &[DVec3], fitted: &[DVec3]) -> (f64, f64, usize) {
    let d: Vec<f64> = truth.iter().zip(fitted).map(|(a, b)| a.distance(*b)).collect();
    let (arg, max) =
        d.iter().copied().enumerate().fold((0, 0.0), |m, (i, e)| if e > m.1 { (i, e) } else { m });
    (d.iter().sum::<f64>() / d.len() as f64, max, arg)
}

/// Solves for the landmarks, checks the joints against the truth, returns (mean, max) error.
fn check(f: &Fixture, case: &str, truth: &Truth, scale: f64, mean_m: f64, max_m: f64) -> (f64, f64) {
    let solution = f.solver.solve(&truth.landmarks).unwrap_or_else(|e| panic!("{case}: {e}"));
    let fitted: Vec<DVec3> = f.joints(&solution).iter().map(|&j| j * scale).collect();
    let (mean, max, arg) = joint_errors(&truth.joints, &fitted);
    println!(
        "{case:>24}: joints mean {:5.1} mm, max {:5.1} mm ({}), landmark rms {:5.1} mm, size {:.3}, {} used, {} it",
        mean * 1e3,
        max * 1e3,
        mocap::body::SMPL_JOINT_NAMES[arg],
        solution.rms_error_m * 1e3,
        solution.size_ratio,
        solution.used,
        solution.iterations
    );
    assert!(solution.pose.iter().all(|v| v.is_finite()), "{case}");
    assert!(mean < mean_m && max < max_m, "{case}: mean {mean} m, max {max} m ({arg})");
    assert!((solution.size_ratio - scale).abs() < 0.03 * scale, "{case}: size {}", solution.size_ratio);
    (mean, max)
}

/// A moderate random pose: every body joint within ±0.35 rad per axis-angle component, elbows
/// and knees flexed up to 1.2 rad the way they bend. Wrists, hands and toes stay at rest: no
/// landmark the model can match sees them, so their truth would only measure the prior.
fn random_pose(rng: &mut Rng) -> Vec<f64> {
    let mut pose: Vec<f64> = (0..72).map(|_| 0.35 * rng.next()).collect();
    for j in [10, 11, 20, 21, 22, 23] {
        pose[3 * j..3 * j + 3].fill(0.0);
    }
    for j in [3, 6, 9] {
        for v in &mut pose[3 * j..3 * j + 3] {
            *v *= 0.5;
        }
    }
    for (j, axis, sign) in [(18, 1, -1.0), (19, 1, 1.0), (4, 0, 1.0), (5, 0, 1.0)] {
        pose[3 * j + axis] = sign * 0.6 * (1.0 + rng.next());
    }
    pose
}

#[test]
fn named_poses_at_several_orientations_give_back_their_joints() {
    let f = Fixture::new();
    assert_eq!(f.solver.num_correspondences(), 21);
    let cases = [
        ("tpose facing", "tpose", facing(0.0, 0.0)),
        ("walk facing", "walk", facing(0.0, 0.0)),
        ("walk turned 90", "walk", facing(0.5 * PI, 0.0)),
        ("walk turned -90", "walk", facing(-0.5 * PI, 0.0)),
        ("walk from behind", "walk", facing(PI, 0.0)),
        ("apose turned 30 leaning", "apose", facing(0.5, 0.4)),
        ("sit turned 135", "sit", facing(0.75 * PI, 0.0)),
        ("arms_up lying", "arms_up", facing(0.3, 0.5 * PI)),
    ];
    for (case, name, orient) in cases {
        let pose = with_orientation(named_pose(name).unwrap(), orient);
        check(&f, case, &f.truth(&pose, 1.0), 1.0, 0.02, 0.04);
    }
}

#[test]
fn random_moderate_poses_give_back_their_joints() {
    let f = Fixture::new();
    let mut rng = Rng::new(1);
    let mut worst: (f64, f64) = (0.0, 0.0);
    for i in 0..12 {
        let yaw = PI * rng.next();
        let lean = 0.3 * rng.next();
        let pose = with_orientation(random_pose(&mut rng), facing(yaw, lean));
        let (mean, max) = check(&f, &format!("random {i}"), &f.truth(&pose, 1.0), 1.0, 0.02, 0.04);
        worst = (worst.0.max(mean), worst.1.max(max));
    }
    println!("random: worst mean {:.1} mm, worst max {:.1} mm", worst.0 * 1e3, worst.1 * 1e3);
}

#[test]
fn other_sizes_are_fitted_with_a_size_ratio() {
    let f = Fixture::new();
    let mut rng = Rng::new(2);
    for scale in [0.6, 1.15] {
        let pose = with_orientation(random_pose(&mut rng), facing(0.4, 0.0));
        check(
            &f,
            &format!("random at size {scale}"),
            &f.truth(&pose, scale),
            scale,
            0.02 * scale,
            0.04 * scale,
        );
    }
}

#[test]
fn centimetre_noise_costs_about_a_centimetre() {
    let f = Fixture::new();
    let mut rng = Rng::new(3);
    for i in 0..8 {
        let pose = if i == 0 {
            with_orientation(named_pose("walk").unwrap(), facing(0.2, 0.0))
        } else {
            with_orientation(random_pose(&mut rng), facing(PI * rng.next(), 0.0))
        };
        let mut truth = f.truth(&pose, 1.0);
        for p in &mut truth.landmarks.points_m {
            *p += DVec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.01;
        }
        check(&f, &format!("noisy {i}"), &truth, 1.0, 0.03, 0.06);
    }
}

#[test]
fn low_visibility_landmarks_barely_count() {
    let f = Fixture::new();
    let mut rng = Rng::new(4);
    for i in 0..4 {
        let pose = with_orientation(random_pose(&mut rng), facing(PI * rng.next(), 0.0));
        let mut truth = f.truth(&pose, 1.0);
        // Wrong by 30 cm and flagged as such: an ear, an eye, a heel.
        for (name, offset) in
            [("left_ear", DVec3::X), ("right_eye", DVec3::Y), ("right_heel", DVec3::new(0.0, -0.6, 0.8))]
        {
            let lm = landmark(name);
            truth.landmarks.points_m[lm] += offset.normalize() * 0.3;
            truth.landmarks.visibility[lm] = 0.1;
        }
        // Right but unsure.
        truth.landmarks.visibility[landmark("left_elbow")] = 0.3;
        let solution = f.solver.solve(&truth.landmarks).unwrap();
        assert_eq!(solution.used, 21 - 4, "random {i}");
        check(&f, &format!("low visibility {i}"), &truth, 1.0, 0.02, 0.04);
    }
}

#[test]
fn degenerate_landmarks_give_errors_or_finite_poses_never_nan() {
    let f = Fixture::new();
    let zero = Landmarks { points_m: [DVec3::ZERO; NUM_LANDMARKS], visibility: [0.9; NUM_LANDMARKS] };
    assert!(matches!(f.solver.solve(&zero), Err(IkError::Degenerate { .. })));

    let nan = Landmarks { points_m: [DVec3::NAN; NUM_LANDMARKS], visibility: [f64::NAN; NUM_LANDMARKS] };
    assert!(matches!(f.solver.solve(&nan), Err(IkError::MissingAnchor { .. })));

    let pose = with_orientation(named_pose("walk").unwrap(), facing(0.0, 0.0));
    let truth = f.truth(&pose, 1.0);

    // A missing hip is an error naming it.
    let mut no_hip = truth.landmarks;
    no_hip.points_m[landmark("right_hip")] = DVec3::new(f64::INFINITY, 0.0, 0.0);
    let err = f.solver.solve(&no_hip).unwrap_err();
    assert_eq!(err, IkError::MissingAnchor { index: 24, name: "right_hip" });
    assert!(err.to_string().contains("right_hip"), "{err}");

    // Missing limbs and face are ignored, not fatal.
    let mut partial = truth.landmarks;
    for name in ["nose", "left_wrist", "right_knee", "left_heel"] {
        partial.points_m[landmark(name)] = DVec3::NAN;
    }
    partial.visibility[landmark("left_ear")] = f64::NAN;
    let s = f.solver.solve(&partial).unwrap();
    assert!(s.pose.iter().all(|v| v.is_finite()) && s.rms_error_m.is_finite());
    assert_eq!(s.used, 21 - 5);

    // Nothing visible: the prior holds the pose, every number finite.
    let mut invisible = truth.landmarks;
    invisible.visibility = [0.0; NUM_LANDMARKS];
    let s = f.solver.solve(&invisible).unwrap();
    assert!(s.pose.iter().all(|v| v.is_finite()) && s.size_ratio.is_finite());
    assert_eq!((s.used, s.rms_error_m), (0, 0.0));

    // Everything on one line (a torso seen edge-on by a broken model): an error, not NaN.
    let mut line = truth.landmarks;
    for (i, p) in line.points_m.iter_mut().enumerate() {
        *p = DVec3::new(0.0, 0.01 * i as f64 - 0.1, 0.0);
    }
    match f.solver.solve(&line) {
        Err(_) => {}
        Ok(s) => assert!(s.pose.iter().all(|v| v.is_finite())),
    }

    // Huge but finite values are missing landmarks.
    let mut huge = truth.landmarks;
    huge.points_m[landmark("left_knee")] = DVec3::splat(1e300);
    let s = f.solver.solve(&huge).unwrap();
    assert!(s.pose.iter().all(|v| v.is_finite()));
}

#[test]
fn solutions_use_canonical_axis_angles_and_the_right_orientation() {
    // Each angle in [0, π], so the same rotation always gives the same numbers.
    let f = Fixture::new();
    let pose = with_orientation(named_pose("walk").unwrap(), facing(PI, 0.0));
    let s = f.solver.solve(&f.truth(&pose, 1.0).landmarks).unwrap();
    for j in 0..24 {
        let r = DVec3::from_slice(&s.pose[3 * j..3 * j + 3]);
        assert!(r.length() <= PI + 1e-9, "joint {j}: {r}");
    }
    let back = rodrigues(DVec3::from_slice(&s.pose[..3]));
    let want = rodrigues(DVec3::from_slice(&pose[..3]));
    assert!((back - want).abs().to_cols_array().iter().all(|&d| d < 0.05), "{back} vs {want}");
}

/// `cargo test --release --test body_ik -- --ignored --nocapture`
#[test]
#[ignore = "timing, run in release"]
fn time_per_solve() {
    let f = Fixture::new();
    let mut rng = Rng::new(5);
    let inputs: Vec<Landmarks> = (0..50)
        .map(|_| {
            let pose = with_orientation(random_pose(&mut rng), facing(PI * rng.next(), 0.0));
            let mut t = f.truth(&pose, 1.0);
            for p in &mut t.landmarks.points_m {
                *p += DVec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.01;
            }
            t.landmarks
        })
        .collect();
    // The best of several rounds, in this thread's on-CPU time where Linux reports it
    // (/proc/thread-self/schedstat, nanoseconds): on a shared machine wall time measures the
    // neighbours.
    let clock = || {
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse::<f64>().ok())
            .map(|ns| ns * 1e-9)
    };
    let cpu = clock().is_some();
    let now = || clock().unwrap_or_else(|| std::time::UNIX_EPOCH.elapsed().unwrap().as_secs_f64());
    let mut best = f64::INFINITY;
    let mut iterations = 0;
    for _ in 0..10 {
        let start = now();
        iterations = 0;
        for l in &inputs {
            iterations += f.solver.solve(l).unwrap().iterations;
        }
        best = best.min((now() - start) / inputs.len() as f64);
    }
    println!(
        "{:.1} µs per solve ({} time, best round of 10), {:.1} iterations on average (one thread)",
        best * 1e6,
        if cpu { "CPU" } else { "wall" },
        iterations as f64 / inputs.len() as f64
    );
}
