//! Every GPU kernel against its CPU twin, on whatever adapter `--device gpu` would take (Mesa's
//! lavapipe in CI, which `scripts/setup.sh` installs), and the WGSL validated by naga without a
//! device.
//!
//! The kernels run in f64 where the adapter has it (lavapipe does) and in f32 elsewhere; both are
//! checked. Values are compared relative to each array's largest magnitude: within 1e-4 in f32
//! (the tolerance), within 1e-12 in f64.

use std::path::Path;

use glam::DVec3;
use mocap::associate::{AssociateConfig, associate};
use mocap::body::synthetic::{synthetic_smpl, uniform};
use mocap::body::{BodyGradient, BodyModel, BodyParams, JointSet, PointSource, Vertices};
use mocap::fit::energy::contact::lowest;
use mocap::fit::energy::joints::{Observed, person_frame};
use mocap::fit::energy::{floor, slip, temporal};
use mocap::fit::optimize::RmsProp;
use mocap::fit::scene::Plane;
use mocap::fit::{FitConfig, Method, fit};
use mocap::gpu::{
    DeviceChoice, FOOTING_SHADER, GROUND_SHADER, Gpu, Ground, GroundBody, GroundTerms, JOINTS_SHADER,
    JointsFrame, JointsTerm, LowestVertex, Precision, RMSPROP_SHADER, RmsPropOnGpu, SKINNING_SHADER,
    Skinning, TEMPORAL_SHADER, TemporalBody, TemporalTerm,
};
use mocap::observe::read_cache;
use mocap::synth::{SynthConfig, synthesize};
use mocap::video::Intrinsics;

fn tolerance(precision: Precision) -> f64 {
    match precision {
        Precision::F32 => 1e-4,
        Precision::F64 => 1e-12,
    }
}

/// The precisions this adapter runs.
fn precisions(gpu: &Gpu) -> Vec<Precision> {
    if gpu.f64 { vec![Precision::F32, Precision::F64] } else { vec![Precision::F32] }
}

fn gpu() -> Gpu {
    Gpu::open(DeviceChoice::Gpu)
        .expect("a GPU adapter (setup.sh installs lavapipe)")
        .expect("--device gpu always opens an adapter or fails")
}

fn open_body() -> BodyModel {
    BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap()
}

fn signed(stream: u64, n: u64) -> f64 {
    2.0 * uniform(stream, n) - 1.0
}

/// Bodies in varied poses; consecutive pairs share a β as a person's frames do.
struct Bodies {
    betas: Vec<Vec<f64>>,
    poses: Vec<Vec<f64>>,
    scales: Vec<f64>,
    transl: Vec<DVec3>,
}

impl Bodies {
    fn new(model: &BodyModel, count: usize, seed: u64) -> Self {
        let b = 10.min(model.num_betas());
        Self {
            betas: (0..count)
                .map(|i| (0..b).map(|k| 1.5 * signed(seed, (i / 2 * 16 + k) as u64)).collect())
                .collect(),
            poses: (0..count)
                .map(|i| (0..72).map(|k| 0.6 * signed(seed + 1, (i * 72 + k) as u64)).collect())
                .collect(),
            scales: (0..count).map(|i| 0.8 + 0.3 * uniform(seed + 2, i as u64)).collect(),
            transl: (0..count)
                .map(|i| {
                    DVec3::new(signed(seed + 3, 3 * i as u64), 1.0, 4.0 + 3.0 * uniform(seed + 3, i as u64))
                })
                .collect(),
        }
    }

    fn params(&self) -> Vec<BodyParams<'_>> {
        (0..self.poses.len())
            .map(|i| BodyParams {
                betas: &self.betas[i],
                pose: &self.poses[i],
                scale: self.scales[i],
                transl: self.transl[i],
            })
            .collect()
    }
}

/// max |a − b| over max |b|, over every component.
fn relative(a: impl IntoIterator<Item = f64>, b: impl IntoIterator<Item = f64>) -> f64 {
    let (mut diff, mut size) = (0.0f64, 0.0f64);
    for (x, y) in a.into_iter().zip(b) {
        diff = diff.max((x - y).abs());
        size = size.max(y.abs());
    }
    diff / size.max(1e-30)
}

fn components(v: &[DVec3]) -> impl Iterator<Item = f64> + '_ {
    v.iter().flat_map(|p| p.to_array())
}

fn check_forward(model: &BodyModel, vertices: Vertices<'_>, bodies: usize) {
    let gpu = gpu();
    for precision in precisions(&gpu) {
        check_forward_in(&gpu, precision, model, vertices, bodies);
    }
}

fn check_forward_in(
    gpu: &Gpu,
    precision: Precision,
    model: &BodyModel,
    vertices: Vertices<'_>,
    bodies: usize,
) {
    let skinning = Skinning::with_precision(gpu, model, precision).unwrap();
    let set = Bodies::new(model, bodies, 7);
    let params = set.params();
    let cpu = model.forward_together(&params, vertices);
    let on_gpu = skinning.forward(&params, vertices).unwrap();
    assert_eq!(cpu.len(), on_gpu.len());
    for ((c, g), p) in cpu.iter().zip(&on_gpu).zip(&params) {
        assert_eq!(c.vertices.len(), g.vertices.len());
        assert_eq!(c.joints, g.joints, "the joints come from the same CPU kinematics");
        // Relative to the body's own extent, not to its distance from the camera.
        let around = |v: &[DVec3]| v.iter().map(|&x| x - p.transl).collect::<Vec<_>>();
        let error = relative(components(&around(&g.vertices)), components(&around(&c.vertices)));
        assert!(
            error < tolerance(precision),
            "{} {precision:?}: vertices differ by {error:e} of the body's size",
            gpu.adapter
        );
        eprintln!("forward {precision:?}: {error:.1e} of the body's size");
    }
    // Not trivially equal: the bodies differ from each other.
    assert!(relative(components(&cpu[0].vertices), components(&cpu[2].vertices)) > 0.01);
}

#[test]
fn skinning_forward_matches_the_cpu_on_the_open_body_subset() {
    let model = open_body();
    let ids: Vec<u32> = (0..model.num_vertices() as u32).step_by(7).collect();
    check_forward(&model, Vertices::Subset(&ids), 6);
}

#[test]
fn skinning_forward_matches_the_cpu_with_pose_correctives_on_every_vertex() {
    let model = synthetic_smpl();
    assert!(model.has_pose_correctives());
    check_forward(&model, Vertices::All, 3);
}

fn gradient_components(g: &BodyGradient) -> Vec<f64> {
    let mut out = g.betas.clone();
    out.extend(&g.pose);
    out.push(g.scale);
    out.extend(g.transl.to_array());
    out
}

fn check_backward(model: &BodyModel, vertices: Vertices<'_>, bodies: usize) {
    let gpu = gpu();
    for precision in precisions(&gpu) {
        check_backward_in(&gpu, precision, model, vertices, bodies);
    }
}

fn check_backward_in(
    gpu: &Gpu,
    precision: Precision,
    model: &BodyModel,
    vertices: Vertices<'_>,
    bodies: usize,
) {
    let skinning = Skinning::with_precision(gpu, model, precision).unwrap();
    let set = Bodies::new(model, bodies, 11);
    let params = set.params();
    let count = match vertices {
        Vertices::All => model.num_vertices(),
        Vertices::Subset(ids) => ids.len(),
        Vertices::None => 0,
    };
    let d_vertices: Vec<Vec<DVec3>> = (0..bodies)
        .map(|n| {
            (0..count)
                .map(|i| {
                    let at = (n * count + i) as u64 * 3;
                    DVec3::new(signed(21, at), signed(21, at + 1), signed(21, at + 2))
                })
                .collect()
        })
        .collect();
    // Joint gradients on some bodies only, as the fit gives them.
    let d_joints: Vec<Vec<DVec3>> = (0..bodies)
        .map(|n| {
            if n % 2 == 0 {
                (0..24).map(|j| DVec3::splat(signed(22, (n * 24 + j) as u64))).collect()
            } else {
                vec![]
            }
        })
        .collect();
    let dv: Vec<&[DVec3]> = d_vertices.iter().map(Vec::as_slice).collect();
    let dj: Vec<&[DVec3]> = d_joints.iter().map(Vec::as_slice).collect();
    let cpu = model.backward_together(&params, vertices, &dv, &dj);
    let on_gpu = skinning.backward(&params, vertices, &dv, &dj).unwrap();
    for (n, (c, g)) in cpu.iter().zip(&on_gpu).enumerate() {
        let (c, g) = (gradient_components(c), gradient_components(g));
        let error = relative(g.iter().copied(), c.iter().copied());
        assert!(
            error < tolerance(precision),
            "{} {precision:?}: body {n}'s gradient differs by {error:e} of its size",
            gpu.adapter
        );
        // Per part too, so a small part (β) is not hidden behind a large one (θ).
        let b = model.num_betas();
        let beta_error = relative(g[..b].iter().copied(), c[..b].iter().copied());
        assert!(beta_error < 10.0 * tolerance(precision), "body {n}: dL/dβ differs by {beta_error:e}");
        eprintln!("backward {precision:?}: {error:.1e} of the gradient's size, dL/dβ {beta_error:.1e}");
    }
}

#[test]
fn skinning_backward_matches_the_cpu_on_the_open_body_subset() {
    let model = open_body();
    let ids: Vec<u32> = (0..model.num_vertices() as u32).step_by(5).collect();
    check_backward(&model, Vertices::Subset(&ids), 5);
}

#[test]
fn skinning_backward_matches_the_cpu_with_pose_correctives() {
    let model = synthetic_smpl();
    let ids: Vec<u32> = (0..model.num_vertices() as u32).step_by(3).collect();
    check_backward(&model, Vertices::Subset(&ids), 3);
}

#[test]
fn skinning_runs_the_same_bits_twice() {
    let model = open_body();
    let gpu = gpu();
    let skinning = Skinning::new(&gpu, &model).unwrap();
    let set = Bodies::new(&model, 4, 3);
    let params = set.params();
    let ids: Vec<u32> = (0..model.num_vertices() as u32).step_by(4).collect();
    let vertices = Vertices::Subset(&ids);
    let dv: Vec<Vec<DVec3>> =
        (0..4).map(|n| vec![DVec3::new(0.3, -0.2, 0.1 * n as f64); ids.len()]).collect();
    let dv: Vec<&[DVec3]> = dv.iter().map(Vec::as_slice).collect();
    let dj: Vec<&[DVec3]> = vec![&[]; 4];
    let first = skinning.backward(&params, vertices, &dv, &dj).unwrap();
    let second = skinning.backward(&params, vertices, &dv, &dj).unwrap();
    assert_eq!(first, second, "the sums are reduced in a fixed order");
}

/// The joints term of bodies posed on the GPU against its CPU twin on the same bodies posed on
/// the CPU: keypoints near and far from the points (outliers for the robust loss), some under
/// the confidence threshold, a body behind the camera, the plain square and Geman-McClure.
fn check_joints_in(gpu: &Gpu, precision: Precision, model: &BodyModel) {
    let set = JointSet::coco17(model).unwrap().sparsified(32);
    assert!(!set.support.is_empty(), "the open body's keypoints read vertices");
    // The fit's kind of subset: a spread of vertices, the support among them (not first).
    let mut ids: Vec<u32> = (0..model.num_vertices() as u32).step_by(9).collect();
    for &v in &set.support {
        if !ids.contains(&v) {
            ids.push(v);
        }
    }
    ids.reverse();
    let slots: Vec<usize> = set.support.iter().map(|v| ids.iter().position(|i| i == v).unwrap()).collect();
    let vertices = Vertices::Subset(&ids);
    let skinning = Skinning::with_precision(gpu, model, precision).unwrap();
    let term = JointsTerm::new(gpu, &set, &slots, precision).unwrap();
    let mut bodies = Bodies::new(model, 7, 31);
    bodies.transl[5].z = -3.0;
    let params = bodies.params();
    let (_, kept) = skinning.forward_kept(&params, vertices).unwrap();
    let cpu_posed = model.forward_together(&params, vertices);
    let k = Intrinsics { fx: 520.0, fy: 515.0, cx: 300.0, cy: 190.0 };
    let keypoints: Vec<Vec<[f32; 3]>> = cpu_posed
        .iter()
        .enumerate()
        .map(|(n, body)| {
            let support: Vec<DVec3> = slots.iter().map(|&s| body.vertices[s]).collect();
            set.evaluate(&body.joints, &support)
                .iter()
                .enumerate()
                .map(|(j, p)| {
                    let at = (n * 17 + j) as u64;
                    // A few pixels off, every fifth one 80–150 px off; some unconfident.
                    let off = if j % 5 == 2 { 80.0 + 70.0 * uniform(41, at) } else { 6.0 * signed(42, at) };
                    let (u, v) = (k.fx * p.x / p.z + k.cx + off, k.fy * p.y / p.z + k.cy - 0.5 * off);
                    [u as f32, v as f32, (0.2 + 0.8 * uniform(43, at)) as f32]
                })
                .collect()
        })
        .collect();
    let observed = |n: usize| Observed {
        keypoints: &keypoints[n],
        min_confidence: 0.4,
        k: &k,
        image_size: (640.0, 360.0),
        sigma_px: (n % 2 == 1).then_some(25.0),
    };
    let frames: Vec<JointsFrame<'_>> = (0..params.len())
        .map(|n| JointsFrame {
            joints: &cpu_posed[n].joints,
            transl: params[n].transl,
            observed: observed(n),
            weight: 0.5 + n as f64,
        })
        .collect();
    let on_gpu = term.evaluate(&kept, &frames).unwrap();
    assert_eq!(on_gpu.len(), params.len());
    let (mut pulled_joints, mut pulled_vertices) = (false, false);
    for (n, g) in on_gpu.iter().enumerate() {
        let body = &cpu_posed[n];
        let support: Vec<DVec3> = slots.iter().map(|&s| body.vertices[s]).collect();
        let (mut d_joints, mut d_support) = (vec![DVec3::ZERO; 24], vec![DVec3::ZERO; support.len()]);
        let value = person_frame(
            &set,
            &body.joints,
            &support,
            &observed(n),
            frames[n].weight,
            &mut d_joints,
            &mut d_support,
        );
        if n == 5 {
            assert_eq!((value, g.value), (0.0, 0.0), "a body behind the camera sees nothing");
            continue;
        }
        assert!(value > 0.0, "body {n}: the term sees nothing");
        pulled_joints |= d_joints.iter().any(|d| d.length() > 0.0);
        pulled_vertices |= d_support.iter().any(|d| d.length() > 0.0);
        let value_error = (g.value - value).abs() / value;
        let joints_error = relative(components(&g.joints), components(&d_joints));
        let support_error = relative(components(&g.support), components(&d_support));
        eprintln!(
            "joints {precision:?}, body {n}: value {value_error:.1e}, dE/dJ {joints_error:.1e}, dE/dV {support_error:.1e}"
        );
        for (what, error) in
            [("value", value_error), ("dE/d(joints)", joints_error), ("dE/d(vertices)", support_error)]
        {
            assert!(
                error < tolerance(precision),
                "{} {precision:?}: body {n}'s {what} differs by {error:e}",
                gpu.adapter
            );
        }
    }
    // Each kind of source the set reads gets its pull (not trivially zero on both sides).
    let reads = |joint: bool| {
        set.rows().iter().flatten().any(|(source, _)| matches!(source, PointSource::Joint(_)) == joint)
    };
    assert_eq!((pulled_joints, pulled_vertices), (reads(true), reads(false)));
}

#[test]
fn the_joints_term_matches_the_cpu() {
    let gpu = gpu();
    // The open body's points are all vertices (its keypoint regressor); SMPL's topology reads
    // five face vertices and twelve joints.
    for model in [open_body(), synthetic_smpl()] {
        for precision in precisions(&gpu) {
            check_joints_in(&gpu, precision, &model);
        }
    }
}

#[test]
fn the_rmsprop_step_matches_the_cpu() {
    let gpu = gpu();
    let len = 1000;
    let hyper = (0.01, 0.5, 0.9, 0.99);
    for precision in precisions(&gpu) {
        // The vector in one segment and in segments of 300 (the last one short), as a long video's
        // is split by the adapter's limits.
        for segment in [usize::MAX, 300] {
            let mut on_gpu = RmsPropOnGpu::in_segments(&gpu, len, hyper, precision, segment).unwrap();
            let mut cpu = RmsProp::new(len, hyper.0, hyper.1, hyper.2, hyper.3);
            let start: Vec<f64> = (0..len).map(|i| 3.0 * signed(51, i as u64)).collect();
            let (mut x_gpu, mut x_cpu) = (start.clone(), start.clone());
            for step in 0..30u64 {
                // Gradients of every size, some zero; the CPU also moves x between steps (as the
                // fit's gauge does), which the GPU's step must take up.
                let grad: Vec<f64> =
                    (0..len)
                        .map(|i| {
                            if i % 7 == 0 {
                                0.0
                            } else {
                                10f64.powf(4.0 * signed(52, step * 5000 + i as u64))
                            }
                        })
                        .collect();
                if step == 10 {
                    for (a, b) in x_gpu.iter_mut().zip(x_cpu.iter_mut()) {
                        *a *= 1.1;
                        *b *= 1.1;
                    }
                }
                on_gpu.step(&mut x_gpu, &grad).unwrap();
                cpu.step(&mut x_cpu, &grad);
            }
            let error = relative(x_gpu.iter().copied(), x_cpu.iter().copied());
            let moved = relative(x_cpu.iter().copied(), start.iter().copied());
            let split = if segment < len { format!("segments of {segment}") } else { "one segment".into() };
            eprintln!("rmsprop {precision:?}, {split}: {error:.1e} of the state's size");
            assert!(
                error < tolerance(precision),
                "{} {precision:?}: the state differs by {error:e}",
                gpu.adapter
            );
            assert!(moved > 1e-3, "the steps moved the state");
        }
    }
}

#[test]
fn the_temporal_term_matches_the_cpu() {
    let gpu = gpu();
    let model = open_body();
    // The posed subset and, among it, the temporal one (every 4th posed vertex, not in order).
    let ids: Vec<u32> = (0..model.num_vertices() as u32).step_by(6).collect();
    let slots: Vec<usize> = (0..ids.len()).step_by(4).rev().collect();
    let vertices = Vertices::Subset(&ids);
    // Two runs of consecutive frames (bodies 0–2 and 3–6) and a lone one (7).
    let pair_ends = [false, true, true, false, true, true, true, false];
    let set = Bodies::new(&model, pair_ends.len(), 61);
    let params = set.params();
    let targets: Vec<Vec<f32>> = (0..params.len())
        .map(|n| (0..3 * slots.len()).map(|i| (0.05 * signed(62, (n * 10_000 + i) as u64)) as f32).collect())
        .collect();
    let weight = 0.002;
    let cpu_posed = model.forward_together(&params, vertices);
    let temporal_of = |n: usize| -> Vec<DVec3> { slots.iter().map(|&s| cpu_posed[n].vertices[s]).collect() };
    // The CPU: each pair in turn, as the fit's pair loop.
    let mut values = vec![0.0; params.len()];
    let mut d: Vec<Vec<DVec3>> = vec![vec![DVec3::ZERO; slots.len()]; params.len()];
    for n in 1..params.len() {
        if pair_ends[n] {
            let (head, tail) = d.split_at_mut(n);
            values[n] = temporal::energy(
                &temporal_of(n),
                &temporal_of(n - 1),
                &targets[n],
                weight,
                &mut tail[0],
                &mut head[n - 1],
            );
        }
    }
    for precision in precisions(&gpu) {
        let skinning = Skinning::with_precision(&gpu, &model, precision).unwrap();
        let term = TemporalTerm::new(&gpu, &slots, precision).unwrap();
        let (_, kept) = skinning.forward_kept(&params, vertices).unwrap();
        let bodies: Vec<TemporalBody<'_>> = (0..params.len())
            .map(|n| TemporalBody {
                transl: params[n].transl,
                pair_target: pair_ends[n].then_some(&targets[n][..]),
            })
            .collect();
        let on_gpu = term.evaluate(&kept, &bodies, weight).unwrap();
        let value_error = relative(on_gpu.values.iter().copied(), values.iter().copied());
        let all =
            |g: &[Vec<DVec3>]| g.iter().flat_map(|b| components(b).collect::<Vec<_>>()).collect::<Vec<_>>();
        let gradient_error = relative(all(&on_gpu.bodies), all(&d));
        eprintln!("temporal {precision:?}: values {value_error:.1e}, gradients {gradient_error:.1e}");
        assert!(
            value_error < tolerance(precision),
            "{} {precision:?}: values differ by {value_error:e}",
            gpu.adapter
        );
        assert!(
            gradient_error < tolerance(precision),
            "{} {precision:?}: gradients differ by {gradient_error:e}",
            gpu.adapter
        );
        for (n, v) in on_gpu.values.iter().enumerate() {
            assert_eq!(*v == 0.0, !pair_ends[n], "body {n}: a value where a pair ends, and only there");
        }
        // The lone body gets nothing; the one before a run's first pair only its "before" share.
        assert!(on_gpu.bodies[7].iter().all(|g| *g == DVec3::ZERO));
        assert!(on_gpu.bodies[3].iter().any(|g| *g != DVec3::ZERO));
    }
}

#[test]
fn the_lowest_vertex_is_the_cpus() {
    let gpu = gpu();
    let model = open_body();
    let ids: Vec<u32> = (0..model.num_vertices() as u32).step_by(3).collect();
    let vertices = Vertices::Subset(&ids);
    let set = Bodies::new(&model, 70, 71);
    let params = set.params();
    let transl: Vec<DVec3> = params.iter().map(|p| p.transl).collect();
    for precision in precisions(&gpu) {
        let skinning = Skinning::with_precision(&gpu, &model, precision).unwrap();
        let kernel = LowestVertex::new(&gpu, precision).unwrap();
        let (posed, kept) = skinning.forward_kept(&params, vertices).unwrap();
        let mut chosen = std::collections::BTreeSet::new();
        // Straight down the camera's y, and tilted as a floor seen from above is.
        for gravity in [DVec3::Y, DVec3::new(0.05, 0.9, -0.4).normalize()] {
            let on_gpu = kernel.lowest(&kept, &transl, gravity).unwrap();
            for (n, (g, body)) in on_gpu.iter().zip(&posed).enumerate() {
                // The same positions (read back), the same vertex.
                assert_eq!(*g, lowest(&body.vertices, gravity), "{precision:?}, body {n}, gravity {gravity}");
                chosen.insert(g.unwrap());
            }
        }
        assert!(chosen.len() > 5, "the bodies' poses put different vertices lowest: {chosen:?}");
    }
}

#[test]
fn the_floor_and_slip_terms_match_the_cpu() {
    let gpu = gpu();
    let model = open_body();
    let ids: Vec<u32> = (0..model.num_vertices() as u32).step_by(3).collect();
    let vertices = Vertices::Subset(&ids);
    // A floor 1.8 m below the camera (y down), slightly tilted; each body moved along gravity so
    // that its lowest vertex is 5 cm above the floor, 3 cm below, 40 cm above or 30 cm below;
    // every third foot not planted; a run of pairs broken at body 6.
    let floor = Plane { normal: DVec3::new(0.02, -0.99, -0.1).normalize(), offset: 1.8 };
    let gravity = -floor.normal;
    let (zeta, w_floor, w_slip) = (0.15, 0.01, 0.02);
    let mut set = Bodies::new(&model, 12, 81);
    let start = model.forward_together(&set.params(), vertices);
    for (n, body) in start.iter().enumerate() {
        let foot = body.vertices[lowest(&body.vertices, gravity).unwrap()];
        let wanted = [0.05, -0.03, 0.4, -0.3][n % 4];
        set.transl[n] += gravity * (floor.height(foot) - wanted);
    }
    let params = set.params();
    for precision in precisions(&gpu) {
        let skinning = Skinning::with_precision(&gpu, &model, precision).unwrap();
        let (posed, kept) = skinning.forward_kept(&params, vertices).unwrap();
        let bodies: Vec<GroundBody> = (0..params.len())
            .map(|n| GroundBody {
                transl: params[n].transl,
                lowest: lowest(&posed[n].vertices, gravity).unwrap(),
                planted: n % 3 != 2,
                pair: n > 0 && n != 6,
            })
            .collect();
        let kernel = GroundTerms::new(&gpu, precision).unwrap();
        let ground = Ground { floor, zeta_m: zeta, floor_weight: w_floor, slip_weight: w_slip };
        let on_gpu = kernel.evaluate(&kept, &bodies, &ground).unwrap();
        let (mut contacts, mut below, mut slips) = (0, 0, 0);
        for (n, (g, b)) in on_gpu.iter().zip(&bodies).enumerate() {
            // The CPU's terms on the same positions (read back).
            let foot = posed[n].vertices[b.lowest];
            let contact = floor::in_contact(floor.height(foot), b.planted, zeta);
            let mut d_floor = DVec3::ZERO;
            let floor_value = floor::energy(foot, &floor, contact, w_floor, &mut d_floor);
            let (mut d_now, mut d_before) = (DVec3::ZERO, DVec3::ZERO);
            let slip_value = if b.pair && contact {
                slip::energy(foot, posed[n - 1].vertices[b.lowest], w_slip, &mut d_now, &mut d_before)
            } else {
                0.0
            };
            contacts += usize::from(contact);
            below += usize::from(!contact && floor.height(foot) < 0.0);
            slips += usize::from(slip_value > 0.0);
            assert_eq!(g.vertex, b.lowest);
            let cpu = [floor_value, d_floor.x, d_floor.y, d_floor.z, slip_value, d_now.x, d_now.y, d_now.z];
            let ours =
                [g.floor_value, g.floor.x, g.floor.y, g.floor.z, g.slip_value, g.slip.x, g.slip.y, g.slip.z];
            assert_eq!(d_before, -d_now);
            match precision {
                // The same operations on the same positions: the same bits.
                Precision::F64 => assert_eq!(ours, cpu, "body {n}"),
                Precision::F32 => {
                    let error = relative(ours, cpu);
                    assert!(
                        error < tolerance(precision),
                        "{} f32: body {n} differs by {error:e}",
                        gpu.adapter
                    );
                }
            }
        }
        // Every branch was taken: planted feet on the floor, bodies below it, slipping pairs.
        assert!(
            contacts > 0 && below > 0 && slips > 0,
            "{contacts} in contact, {below} below, {slips} slips"
        );
    }
}

/// Every kernel's source and its entry points, as `src/gpu/mod.rs`'s table lists them.
const SHADERS: &[(&str, &str, &[&str])] = &[
    ("skinning.wgsl", SKINNING_SHADER, &["pose", "records", "partials", "reduce"]),
    ("joints.wgsl", JOINTS_SHADER, &["joints"]),
    ("rmsprop.wgsl", RMSPROP_SHADER, &["step"]),
    ("temporal.wgsl", TEMPORAL_SHADER, &["values", "gradients"]),
    ("footing.wgsl", FOOTING_SHADER, &["lowest"]),
    ("ground.wgsl", GROUND_SHADER, &["ground"]),
];

#[test]
fn the_wgsl_kernels_validate_with_naga_in_both_precisions() {
    let on_disk = std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders"))
        .unwrap()
        .filter_map(|e| e.unwrap().file_name().into_string().ok())
        .filter(|name| name.ends_with(".wgsl"))
        .count();
    assert_eq!(on_disk, SHADERS.len(), "every shader in shaders/ is validated here");
    for &(name, shader, expected) in SHADERS {
        for (precision, capabilities) in [
            (Precision::F32, naga::valid::Capabilities::empty()),
            (Precision::F64, naga::valid::Capabilities::FLOAT64),
        ] {
            let source = precision.source(shader);
            assert_eq!(source == shader, precision == Precision::F32, "{name} declares `alias real = f32;`");
            let module =
                naga::front::wgsl::parse_str(&source).unwrap_or_else(|e| panic!("{name} parses: {e}"));
            let mut validator =
                naga::valid::Validator::new(naga::valid::ValidationFlags::all(), capabilities);
            validator.validate(&module).unwrap_or_else(|e| panic!("{name} in {precision:?}: {e:?}"));
            let entries: Vec<&str> = module.entry_points.iter().map(|e| e.name.as_str()).collect();
            assert_eq!(entries, expected, "{name}'s entry points");
        }
        // f64 needs the capability: the f32 validator must refuse the f64 source.
        let module = naga::front::wgsl::parse_str(&Precision::F64.source(shader)).unwrap();
        let mut validator = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        );
        assert!(validator.validate(&module).is_err(), "{name} in f64 without the capability");
    }
}

#[test]
fn the_skinning_computes_in_f64_where_the_adapter_has_it() {
    let gpu = gpu();
    // CI's adapter is lavapipe, which has f64: the fit's parity below depends on it.
    if gpu.software {
        assert!(gpu.f64, "{} has no f64", gpu.adapter);
    }
    let model = open_body();
    let expected = if gpu.f64 { Precision::F64 } else { Precision::F32 };
    assert_eq!(Skinning::new(&gpu, &model).unwrap().precision(), expected);
}

/// A synthetic scene fitted on the CPU and with `--device gpu`, 20 iterations each with every
/// stage of the energy in them: the joints of every person-frame within 1 mm of each other (the
/// issue's parity), each term's final value the same, and the device recorded.
fn check_fit(synth: SynthConfig) {
    let model = open_body();
    let dir = tempfile::tempdir().unwrap();
    synthesize(dir.path(), &synth, &model).unwrap();
    let obs = read_cache(&dir.path().join("obs")).unwrap();
    let tracks = associate(&obs, &model, &AssociateConfig::for_cache(&obs.meta)).unwrap();
    let fitted = |device, bodies_per_pass| {
        let mut config = FitConfig { method: Method::Full, device, ..FitConfig::default() };
        config.optimize.iterations = 20;
        config.optimize.gpu_bodies_per_pass = bodies_per_pass;
        // Every stage within the 20 iterations: energy II from 6 on, the temporal term from 10.
        config.optimize.scene_from = 6;
        config.optimize.scene_every = 5;
        config.optimize.temporal_from = 10;
        config.optimize.temporal_every = 5;
        fit(&obs, &tracks, &model, &config).unwrap().result
    };
    let (cpu, on_gpu) = (fitted(DeviceChoice::Cpu, 2048), fitted(DeviceChoice::Gpu, 2048));
    // In passes of a chunk or two (as a long video is), exactly the same.
    let in_passes = fitted(DeviceChoice::Gpu, 20);
    assert_eq!(in_passes.people, on_gpu.people, "the passes change the result");
    assert_eq!(cpu.provenance["device"], "cpu");
    let adapter = on_gpu.provenance["device"].as_str().unwrap().to_string();
    assert_ne!(adapter, "cpu");
    assert_eq!(cpu.people.len(), on_gpu.people.len());
    let mut worst = 0.0f64;
    let mut moved = 0.0f64;
    for (c, g) in cpu.people.iter().zip(&on_gpu.people) {
        assert_eq!(c.frames, g.frames);
        for (fc, fg) in c.joints.iter().zip(&g.joints) {
            for (jc, jg) in fc.iter().zip(fg) {
                let d = DVec3::from_array(*jc) - DVec3::from_array(*jg);
                worst = worst.max(d.length());
            }
        }
        // The fit moved the bodies: parity of two untouched starts would prove nothing.
        moved = moved.max((c.scale - 1.0).abs());
    }
    // The final energy, term by term (the values the GPU's kernels compute, the temporal and
    // joints terms' among them), as the CPU's; and every stage ran.
    for (term, value) in &cpu.energy {
        let (c, g) = (value.as_f64().unwrap(), on_gpu.energy[term].as_f64().unwrap());
        assert!((c - g).abs() <= 1e-9 * c.abs().max(1e-12), "{term}: {g} on the GPU, {c} on the CPU");
    }
    for term in ["joints", "temporal"] {
        assert!(cpu.energy[term].as_f64().unwrap() > 0.0, "the {term} term ran");
    }
    eprintln!("{} ({}): joints within {:.1e} mm of the CPU's", synth.scene, adapter, worst * 1000.0);
    assert!(worst < 1e-3, "{adapter}: a joint {:.2} mm from the CPU's", worst * 1000.0);
    assert!(moved > 1e-3, "the fit changed nobody's scale");
}

#[test]
fn a_twenty_iteration_fit_on_the_gpu_matches_the_cpu_within_a_millimetre() {
    // Five people of all sizes with depth and masks (every term), and a family without depth
    // (the floor from the people): crowd seed 1 is the scene where f32 skinning missed by 6 mm.
    check_fit(SynthConfig { scene: "crowd".into(), frames: 16, seed: 1, ..SynthConfig::default() });
    check_fit(SynthConfig {
        scene: "family".into(),
        frames: 16,
        seed: 2,
        no_depth: true,
        ..SynthConfig::default()
    });
}
