//! LBS forward and backward on the synthetic SMPL-size model: the analytic vector-Jacobian product
//! against central finite differences (f64) on random, near-zero and near-π poses, with and without
//! pose correctives, and batch/subset consistency.

use std::f64::consts::PI;

use glam::DVec3;
use mocap::body::synthetic::{synthetic_smpl, uniform};
use mocap::body::{BodyModel, BodyParams, NUM_POSE_PARAMS, Vertices};

/// A deterministic stream of numbers in [-1, 1).
struct Rng(u64, u64);

impl Rng {
    fn new(seed: u64) -> Self {
        Self(1000 + seed, 0)
    }

    fn next(&mut self) -> f64 {
        self.1 += 1;
        2.0 * uniform(self.0, self.1) - 1.0
    }

    fn vec3(&mut self) -> DVec3 {
        DVec3::new(self.next(), self.next(), self.next())
    }
}

#[derive(Clone, Copy, Debug)]
enum Angles {
    Zero,
    Tiny,
    Random,
    NearPi,
}

fn pose(rng: &mut Rng, angles: Angles) -> Vec<f64> {
    (0..24)
        .flat_map(|_| {
            let axis = rng.vec3().normalize_or(DVec3::X);
            let angle = match angles {
                Angles::Zero => 0.0,
                Angles::Tiny => 1e-9 * (1.0 + rng.next()),
                Angles::Random => 0.9 * PI * rng.next().abs(),
                Angles::NearPi => PI - 1e-6 * (1.0 + rng.next()),
            };
            (axis * angle).to_array()
        })
        .collect()
}

/// L = Σ c_i·Ṽ_i + Σ e_j·J_j over a subset of vertices, with fixed random c, e.
struct Loss {
    ids: Vec<u32>,
    c: Vec<DVec3>,
    e: Vec<DVec3>,
}

impl Loss {
    fn new(model: &BodyModel, rng: &mut Rng, count: usize) -> Self {
        let n = model.num_vertices() as f64;
        let ids = (0..count).map(|_| ((rng.next() * 0.5 + 0.5) * n) as u32).collect();
        Self { ids, c: (0..count).map(|_| rng.vec3()).collect(), e: (0..24).map(|_| rng.vec3()).collect() }
    }

    fn value(&self, model: &BodyModel, params: &BodyParams<'_>) -> f64 {
        let posed = model.forward(params, Vertices::Subset(&self.ids));
        posed.vertices.iter().zip(&self.c).map(|(v, c)| v.dot(*c)).sum::<f64>()
            + posed.joints.iter().zip(&self.e).map(|(j, e)| j.dot(*e)).sum::<f64>()
    }
}

fn check_gradient(model: &BodyModel, angles: Angles, seed: u64) {
    let mut rng = Rng::new(seed);
    let betas: Vec<f64> = (0..model.num_betas()).map(|_| 1.5 * rng.next()).collect();
    let theta = pose(&mut rng, angles);
    let scale = 1.0 + 0.3 * rng.next();
    let transl = rng.vec3() * 2.0;
    let loss = Loss::new(model, &mut rng, 400);
    let params = BodyParams { betas: &betas, pose: &theta, scale, transl };
    let grad = model.backward(&params, Vertices::Subset(&loss.ids), &loss.c, &loss.e);

    let h = 1e-6;
    let fd = |f: &dyn Fn(f64) -> f64| (f(h) - f(-h)) / (2.0 * h);
    let close = |analytic: f64, numeric: f64, what: String| {
        let tol = 1e-6 * (1.0 + numeric.abs());
        assert!(
            (analytic - numeric).abs() < tol,
            "{angles:?} {what}: analytic {analytic} vs numeric {numeric}"
        );
    };
    for i in 0..NUM_POSE_PARAMS {
        let numeric = fd(&|d| {
            let mut t = theta.clone();
            t[i] += d;
            loss.value(model, &BodyParams { pose: &t, ..params })
        });
        close(grad.pose[i], numeric, format!("dθ[{i}]"));
    }
    for k in 0..betas.len() {
        let numeric = fd(&|d| {
            let mut b = betas.clone();
            b[k] += d;
            loss.value(model, &BodyParams { betas: &b, ..params })
        });
        close(grad.betas[k], numeric, format!("dβ[{k}]"));
    }
    let numeric = fd(&|d| loss.value(model, &BodyParams { scale: scale + d, ..params }));
    close(grad.scale, numeric, "ds".into());
    for a in 0..3 {
        let numeric = fd(&|d| {
            let mut t = transl;
            t[a] += d;
            loss.value(model, &BodyParams { transl: t, ..params })
        });
        close(grad.transl[a], numeric, format!("dΓ[{a}]"));
    }
}

#[test]
fn gradient_matches_finite_differences_with_pose_correctives() {
    let model = synthetic_smpl();
    for (seed, angles) in [Angles::Random, Angles::Zero, Angles::Tiny, Angles::NearPi].into_iter().enumerate()
    {
        check_gradient(&model, angles, seed as u64);
    }
}

#[test]
fn gradient_matches_finite_differences_without_pose_correctives() {
    let model = synthetic_smpl().without_pose_correctives();
    for (seed, angles) in [Angles::Random, Angles::NearPi, Angles::Tiny].into_iter().enumerate() {
        check_gradient(&model, angles, 10 + seed as u64);
    }
}

#[test]
fn zero_pose_is_the_shaped_template_and_joints_are_rest_joints() {
    let model = synthetic_smpl();
    let mut rng = Rng::new(7);
    let betas: Vec<f64> = (0..10).map(|_| rng.next()).collect();
    let zero = vec![0.0; 72];
    let params = BodyParams { betas: &betas, pose: &zero, scale: 1.0, transl: DVec3::ZERO };
    let posed = model.forward(&params, Vertices::All);
    let shaped = model.shaped_vertices(&betas);
    let worst = posed.vertices.iter().zip(&shaped).map(|(a, b)| (*a - *b).length()).fold(0.0, f64::max);
    assert!(worst < 1e-12, "{worst}");
    let rest = model.rest_joints(&betas);
    assert!(posed.joints.iter().zip(&rest).all(|(a, b)| (*a - *b).length() < 1e-12));
}

#[test]
fn scale_and_translation_apply_to_vertices_and_joints_alike() {
    let model = synthetic_smpl();
    let mut rng = Rng::new(8);
    let betas: Vec<f64> = (0..10).map(|_| rng.next()).collect();
    let theta = pose(&mut rng, Angles::Random);
    let base = BodyParams { betas: &betas, pose: &theta, scale: 1.0, transl: DVec3::ZERO };
    let moved = BodyParams { scale: 0.6, transl: DVec3::new(0.5, -1.0, 4.0), ..base };
    let a = model.forward(&base, Vertices::All);
    let b = model.forward(&moved, Vertices::All);
    for (p, q) in a.vertices.iter().chain(&a.joints).zip(b.vertices.iter().chain(&b.joints)) {
        assert!((*p * 0.6 + moved.transl - *q).length() < 1e-12);
    }
}

#[test]
fn subsets_and_batches_agree_with_single_full_forward() {
    let model = synthetic_smpl();
    let mut rng = Rng::new(9);
    let inputs: Vec<(Vec<f64>, Vec<f64>)> =
        (0..5).map(|_| ((0..10).map(|_| rng.next()).collect(), pose(&mut rng, Angles::Random))).collect();
    let params: Vec<BodyParams> = inputs
        .iter()
        .map(|(b, t)| BodyParams { betas: b, pose: t, scale: 1.1, transl: DVec3::new(0.0, 0.0, 3.0) })
        .collect();
    let ids = [0u32, 17, 6889, 3000, 17];
    let batch = model.forward_batch(&params, Vertices::Subset(&ids));
    for (p, sub) in params.iter().zip(&batch) {
        let full = model.forward(p, Vertices::All);
        for (k, &id) in ids.iter().enumerate() {
            assert_eq!(sub.vertices[k], full.vertices[id as usize]);
        }
        assert_eq!(sub.joints, full.joints);
    }
    let joints_only = model.forward(&params[0], Vertices::None);
    assert!(joints_only.vertices.is_empty());
    assert_eq!(joints_only.joints, batch[0].joints);
    // Batched backward equals one-by-one backward.
    let dv: Vec<Vec<DVec3>> = (0..5).map(|_| ids.iter().map(|_| rng.vec3()).collect()).collect();
    let dj: Vec<Vec<DVec3>> = (0..5).map(|_| (0..24).map(|_| rng.vec3()).collect()).collect();
    let grads = model.backward_batch(&params, Vertices::Subset(&ids), &dv, &dj);
    for n in 0..5 {
        assert_eq!(grads[n], model.backward(&params[n], Vertices::Subset(&ids), &dv[n], &dj[n]));
    }
}

/// One person's frames share a β: posed and differentiated together (their β blended once),
/// each body comes out exactly as alone.
#[test]
fn bodies_sharing_a_shape_are_posed_and_differentiated_together_exactly_as_alone() {
    let model = synthetic_smpl();
    let mut rng = Rng::new(21);
    let betas: Vec<f64> = (0..10).map(|_| rng.next()).collect();
    let other: Vec<f64> = (0..10).map(|_| rng.next()).collect();
    let poses: Vec<Vec<f64>> = (0..6).map(|_| pose(&mut rng, Angles::Random)).collect();
    // Five frames of one person, and one of another in the middle.
    let params: Vec<BodyParams> = poses
        .iter()
        .enumerate()
        .map(|(n, t)| BodyParams {
            betas: if n == 3 { &other } else { &betas },
            pose: t,
            scale: 0.9 + 0.05 * n as f64,
            transl: DVec3::new(0.1 * n as f64, 0.0, 3.0),
        })
        .collect();
    let ids: Vec<u32> = (0..6890).step_by(7).collect();
    let vertices = Vertices::Subset(&ids);
    let together = model.forward_together(&params, vertices);
    for (p, body) in params.iter().zip(&together) {
        assert_eq!(*body, model.forward(p, vertices));
    }
    let dv: Vec<Vec<DVec3>> = (0..6).map(|_| ids.iter().map(|_| rng.vec3()).collect()).collect();
    let dj: Vec<Vec<DVec3>> = (0..6).map(|_| (0..24).map(|_| rng.vec3()).collect()).collect();
    let dv_slices: Vec<&[DVec3]> = dv.iter().map(Vec::as_slice).collect();
    let dj_slices: Vec<&[DVec3]> = dj.iter().map(Vec::as_slice).collect();
    let grads = model.backward_together(&params, vertices, &dv_slices, &dj_slices);
    for n in 0..6 {
        assert_eq!(grads[n], model.backward(&params[n], vertices, &dv[n], &dj[n]), "body {n}");
    }
}

/// A β blended once (`shaped_rest`) poses and differentiates every body of that β exactly as
/// alone; a body of another β is refused, not posed in the wrong shape.
#[test]
fn a_shape_blended_once_poses_its_bodies_exactly_as_alone() {
    let model = synthetic_smpl();
    let mut rng = Rng::new(22);
    let betas: Vec<f64> = (0..10).map(|_| rng.next()).collect();
    let poses: Vec<Vec<f64>> = (0..4).map(|_| pose(&mut rng, Angles::Random)).collect();
    let params: Vec<BodyParams> = poses
        .iter()
        .enumerate()
        .map(|(n, t)| BodyParams {
            betas: &betas,
            pose: t,
            scale: 1.1,
            transl: DVec3::new(0.0, 0.1 * n as f64, 4.0),
        })
        .collect();
    let ids: Vec<u32> = (0..6890).step_by(11).collect();
    let vertices = Vertices::Subset(&ids);
    let rest = model.shaped_rest(&betas, vertices);
    let posed = model.forward_shaped(&params, vertices, &rest);
    for (p, body) in params.iter().zip(&posed) {
        assert_eq!(*body, model.forward(p, vertices));
    }
    let dv: Vec<Vec<DVec3>> = (0..4).map(|_| ids.iter().map(|_| rng.vec3()).collect()).collect();
    let dv_slices: Vec<&[DVec3]> = dv.iter().map(Vec::as_slice).collect();
    let no_joints: Vec<&[DVec3]> = vec![&[]; 4];
    let grads = model.backward_shaped(&params, vertices, &rest, &dv_slices, &no_joints);
    for n in 0..4 {
        assert_eq!(grads[n], model.backward(&params[n], vertices, &dv[n], &[]), "body {n}");
    }
    let other: Vec<f64> = betas.iter().map(|b| b + 0.5).collect();
    let stranger = [BodyParams { betas: &other, ..params[0] }];
    let refused = std::panic::catch_unwind(|| model.forward_shaped(&stranger, vertices, &rest));
    assert!(refused.is_err(), "a body of another β must not be posed in this shape");
    let elsewhere = std::panic::catch_unwind(|| model.forward_shaped(&params, Vertices::All, &rest));
    assert!(elsewhere.is_err(), "the shape was blended at other vertices");
}

#[test]
fn rotating_one_joint_moves_only_its_subtree() {
    let model = synthetic_smpl();
    let betas = vec![0.0; 10];
    let mut theta = vec![0.0; 72];
    // Left elbow (18): its subtree is 18, 20, 22.
    theta[3 * 18..3 * 18 + 3].copy_from_slice(&[0.0, 1.0, 0.0]);
    let zero = vec![0.0; 72];
    let rest = model
        .forward(&BodyParams { betas: &betas, pose: &zero, scale: 1.0, transl: DVec3::ZERO }, Vertices::None);
    let bent = model.forward(
        &BodyParams { betas: &betas, pose: &theta, scale: 1.0, transl: DVec3::ZERO },
        Vertices::None,
    );
    for j in 0..24 {
        let moved = (rest.joints[j] - bent.joints[j]).length() > 1e-12;
        assert_eq!(moved, [20, 22].contains(&j), "joint {j}");
    }
}
