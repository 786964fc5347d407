//! Energy I of the paper over the whole video: joints, depth, the SMPL prior, scale and speed,
//! minimised by RMSprop from the baseline's start. Every iteration evaluates every person-frame
//! (in parallel), sums the gradient over the sequence, and takes one step.
//!
//! Variables: per person β (the model's shape coefficients) and x with scale s = 1.1ˣ; per
//! person-frame θ (72) and Γ (3); per frame a, b with z_near = softplus(a) and
//! z_far = z_near + 1 + softplus(b). Unlike the reference, z_far's gradient reaches z_near too
//! (the reference detaches it): the range moves as one when the far end needs it.
//!
//! Not here yet: the silhouette term and energy II (contact, slip, temporal), the scene cloud.

use glam::DVec3;
use rayon::prelude::*;

use super::energy::{self, Weights, depth, softplus};
use super::init::FittedPerson;
use crate::associate::Tracks;
use crate::body::{BodyModel, BodyParams, JointSet, Vertices};
use crate::observe::Observations;
use crate::video::Intrinsics;

#[derive(Debug, Clone, PartialEq)]
pub struct OptimizeConfig {
    pub iterations: usize,
    pub learning_rate: f64,
    /// RMSprop's smoothing of squared gradients.
    pub alpha: f64,
    pub momentum: f64,
    /// The learning rate is multiplied by this after every iteration.
    pub decay: f64,
    pub weights: Weights,
    /// Keypoints below this confidence are left out of E_joints.
    pub min_confidence: f32,
    /// Erosion of the person masks before the depth term, mask pixels (the reference: 2).
    pub mask_erode_px: i32,
    /// Re-rasterise the bodies for the depth term every this many iterations; in between the
    /// fragments (which pixels each body covers, by which triangle) are kept while the depths
    /// follow the vertices. Bodies move little per iteration; rasterising is most of the cost.
    pub raster_every: usize,
}

impl Default for OptimizeConfig {
    fn default() -> Self {
        Self {
            iterations: 250,
            learning_rate: 0.01,
            alpha: 0.5,
            momentum: 0.9,
            decay: 0.99,
            weights: Weights::default(),
            min_confidence: 0.5,
            mask_erode_px: 2,
            raster_every: 5,
        }
    }
}

/// What one person brings to the problem.
struct PersonTerms {
    id: usize,
    /// Video frames with a body, and per such frame: the regressor pose, whether it was matched
    /// there (not filled), the keypoints and the eroded mask on the depth grid.
    frames: Vec<usize>,
    pose_hat: Vec<Vec<f64>>,
    matched: Vec<bool>,
    keypoints: Vec<[[f32; 3]; 17]>,
    masks: Vec<Option<Vec<bool>>>,
    betas_hat: Vec<f64>,
}

/// The optimised values.
pub struct Solution {
    pub people: Vec<SolvedPerson>,
    pub z_range: Vec<(f64, f64)>,
    /// Final value of each term.
    pub energy: Vec<(&'static str, f64)>,
    /// Each term's value at every iteration (before its step), in the order of `energy`.
    pub history: Vec<Vec<f64>>,
}

pub struct SolvedPerson {
    pub id: usize,
    pub betas: Vec<f64>,
    pub scale: f64,
    pub frames: Vec<usize>,
    pub pose: Vec<Vec<f64>>,
    pub transl: Vec<DVec3>,
}

/// Offsets of each variable block in the flat state vector.
struct Layout {
    num_betas: usize,
    /// Per person: start of [β, x], start of its frames' [θ, Γ] blocks.
    person: Vec<(usize, usize)>,
    range: usize,
    len: usize,
}

const FRAME_BLOCK: usize = 75;

impl Layout {
    fn new(people: &[PersonTerms], num_betas: usize, num_frames: usize) -> Self {
        let mut offset = 0;
        let mut person = Vec::new();
        for p in people {
            let shape = offset;
            offset += num_betas + 1;
            person.push((shape, offset));
            offset += FRAME_BLOCK * p.frames.len();
        }
        let range = offset;
        Self { num_betas, person, range, len: range + 2 * num_frames }
    }

    fn betas(&self, n: usize) -> std::ops::Range<usize> {
        self.person[n].0..self.person[n].0 + self.num_betas
    }

    fn scale(&self, n: usize) -> usize {
        self.person[n].0 + self.num_betas
    }

    fn frame(&self, n: usize, i: usize) -> usize {
        self.person[n].1 + FRAME_BLOCK * i
    }
}

/// One person-frame's contribution.
struct FrameTerms {
    joints: f64,
    depth: f64,
    d_pose: Vec<f64>,
    d_transl: DVec3,
    d_betas: Vec<f64>,
    d_scale: f64,
    frame: usize,
    d_range: depth::RangeGradient,
}

/// Runs the optimisation from `start` (the baseline's people, in `tracks.people` order).
/// Called after every iteration with its index and each term's value.
pub type Progress<'a> = &'a (dyn Fn(usize, &[(&'static str, f64)]) + Sync);

#[allow(clippy::too_many_arguments)]
pub fn optimize(
    obs: &Observations,
    tracks: &Tracks,
    start: &[(usize, FittedPerson)],
    model: &BodyModel,
    k: &Intrinsics,
    use_betas: bool,
    config: &OptimizeConfig,
    progress: Option<Progress<'_>>,
) -> Result<Solution, crate::body::BodyError> {
    let coco = JointSet::coco17(model)?;
    let grid = obs.depth.as_ref().map(|d| (d.shape()[2], d.shape()[1]));
    let k_grid = grid
        .map(|(w, h)| k.scaled(w as f64 / f64::from(obs.meta.width), h as f64 / f64::from(obs.meta.height)));
    let people: Vec<PersonTerms> = start
        .iter()
        .map(|(n, fitted)| person_terms(obs, tracks, *n, fitted, grid, config.mask_erode_px))
        .collect();
    let layout = Layout::new(&people, model.num_betas(), obs.meta.num_frames);

    // The start: the baseline's values; the depth range as the reference starts it.
    let mut x = vec![0.0; layout.len];
    for (n, (_, fitted)) in start.iter().enumerate() {
        x[layout.betas(n)].copy_from_slice(&fitted.betas);
        for (i, f) in fitted.frames.iter().enumerate() {
            let o = layout.frame(n, i);
            x[o..o + 72].copy_from_slice(&f.pose);
            x[o + 72..o + 75].copy_from_slice(&f.transl.to_array());
        }
    }
    for t in 0..obs.meta.num_frames {
        let far = start
            .iter()
            .filter_map(|(_, p)| p.frames.iter().find(|f| f.index == t).map(|f| f.transl.z))
            .fold(2.0f64, f64::max);
        x[layout.range + 2 * t] = 1.0;
        x[layout.range + 2 * t + 1] = 2.0 * far;
    }

    let mut square = vec![0.0; layout.len];
    let mut velocity = vec![0.0; layout.len];
    let mut learning_rate = config.learning_rate;
    let mut history = Vec::with_capacity(config.iterations);
    let mut last = Vec::new();
    let mut fragments: Vec<Option<Vec<depth::Fragment>>> = Vec::new();
    let problem = Problem {
        layout: &layout,
        people: &people,
        obs,
        model,
        coco: &coco,
        k,
        k_grid,
        grid,
        use_betas,
        config,
    };
    for iteration in 0..config.iterations {
        let refresh = iteration % config.raster_every.max(1) == 0;
        let (grad, terms) = evaluate(&problem, &x, &mut fragments, refresh);
        history.push(terms.iter().map(|t| t.1).collect());
        if let Some(report) = progress {
            report(iteration, &terms);
        }
        last = terms;
        // RMSprop with momentum (PyTorch's formulation).
        for i in 0..layout.len {
            square[i] = config.alpha * square[i] + (1.0 - config.alpha) * grad[i] * grad[i];
            velocity[i] = config.momentum * velocity[i] + grad[i] / (square[i].sqrt() + 1e-8);
            x[i] -= learning_rate * velocity[i];
        }
        learning_rate *= config.decay;
    }
    let (_, terms) = evaluate(&problem, &x, &mut fragments, true);
    if !terms.is_empty() {
        last = terms;
    }

    let solved = people
        .iter()
        .enumerate()
        .map(|(n, p)| SolvedPerson {
            id: p.id,
            betas: x[layout.betas(n)].to_vec(),
            scale: 1.1f64.powf(x[layout.scale(n)]),
            frames: p.frames.clone(),
            pose: (0..p.frames.len())
                .map(|i| x[layout.frame(n, i)..layout.frame(n, i) + 72].to_vec())
                .collect(),
            transl: (0..p.frames.len())
                .map(|i| DVec3::from_slice(&x[layout.frame(n, i) + 72..layout.frame(n, i) + 75]))
                .collect(),
        })
        .collect();
    let z_range = (0..obs.meta.num_frames).map(|t| range_of(&x, &layout, t).0).collect();
    Ok(Solution { people: solved, z_range, energy: last, history })
}

fn person_terms(
    obs: &Observations,
    tracks: &Tracks,
    n: usize,
    fitted: &FittedPerson,
    grid: Option<(usize, usize)>,
    erode_px: i32,
) -> PersonTerms {
    let person = &tracks.people[n];
    let frames: Vec<usize> = fitted.frames.iter().map(|f| f.index).collect();
    let masks = frames
        .iter()
        .map(|&t| {
            let (w, h) = grid?;
            let frame = &person.frames[t];
            if !frame.valid || frame.instances.is_empty() {
                return None;
            }
            let mask = tracks.person_mask(obs, n, t, erode_px)?;
            // Nearest mask pixel for each depth-grid pixel centre (the grids may differ).
            let (mw, mh) = mask.dimensions();
            Some(
                (0..w * h)
                    .map(|i| {
                        let (c, r) = (i % w, i / w);
                        let mc = (((c as f64 + 0.5) * f64::from(mw) / w as f64) as u32).min(mw - 1);
                        let mr = (((r as f64 + 0.5) * f64::from(mh) / h as f64) as u32).min(mh - 1);
                        mask.get_pixel(mc, mr).0[0] > 0
                    })
                    .collect(),
            )
        })
        .collect();
    PersonTerms {
        id: person.id,
        pose_hat: fitted.frames.iter().map(|f| f.pose.clone()).collect(),
        matched: frames.iter().map(|&t| person.frames[t].valid && !person.frames[t].body_filled).collect(),
        keypoints: frames
            .iter()
            .map(|&t| if person.frames[t].valid { person.frames[t].keypoints } else { [[0.0; 3]; 17] })
            .collect(),
        masks,
        betas_hat: fitted.betas.clone(),
        frames,
    }
}

/// (z_near, z_far) of frame t and their derivatives with respect to (a, b).
fn range_of(x: &[f64], layout: &Layout, t: usize) -> ((f64, f64), (f64, f64)) {
    let (near, d_near) = softplus(x[layout.range + 2 * t]);
    let (gap, d_gap) = softplus(x[layout.range + 2 * t + 1]);
    ((near, near + 1.0 + gap), (d_near, d_gap))
}

/// What every evaluation of the energy reads, fixed for the whole optimisation.
struct Problem<'a> {
    layout: &'a Layout,
    people: &'a [PersonTerms],
    obs: &'a Observations,
    model: &'a BodyModel,
    coco: &'a JointSet,
    k: &'a Intrinsics,
    /// The intrinsics and size of the depth grid, when the cache has depth.
    k_grid: Option<Intrinsics>,
    grid: Option<(usize, usize)>,
    use_betas: bool,
    config: &'a OptimizeConfig,
}

/// The energy's terms at `x` and its gradient. Fragments are re-rasterised when `refresh` (or on
/// the first call) and kept in `fragment_cache` otherwise.
fn evaluate(
    problem: &Problem<'_>,
    x: &[f64],
    fragment_cache: &mut Vec<Option<Vec<depth::Fragment>>>,
    refresh: bool,
) -> (Vec<f64>, Vec<(&'static str, f64)>) {
    let Problem { layout, people, obs, model, coco, k, k_grid, grid, use_betas, config } = *problem;
    let w = config.weights;
    let tasks: Vec<(usize, usize)> =
        people.iter().enumerate().flat_map(|(n, p)| (0..p.frames.len()).map(move |i| (n, i))).collect();
    let refresh = refresh || fragment_cache.len() != tasks.len();
    if fragment_cache.len() != tasks.len() {
        *fragment_cache = vec![None; tasks.len()];
    }
    let cache: &[Option<Vec<depth::Fragment>>] = fragment_cache;
    let results: Vec<(FrameTerms, Option<Vec<depth::Fragment>>)> = tasks
        .par_iter()
        .enumerate()
        .map(|(task, &(n, i))| {
            let p = &people[n];
            let t = p.frames[i];
            let o = layout.frame(n, i);
            let betas = &x[layout.betas(n)];
            let scale = 1.1f64.powf(x[layout.scale(n)]);
            let params = BodyParams {
                betas,
                pose: &x[o..o + 72],
                scale,
                transl: DVec3::from_slice(&x[o + 72..o + 75]),
            };
            let posed = model.forward(&params, Vertices::All);
            let mut d_vertices = vec![DVec3::ZERO; posed.vertices.len()];
            let mut d_joints = vec![DVec3::ZERO; posed.joints.len()];

            let support: Vec<DVec3> = coco.support.iter().map(|&v| posed.vertices[v as usize]).collect();
            let points = coco.evaluate(&posed.joints, &support);
            let mut d_points = vec![DVec3::ZERO; points.len()];
            let joints = energy::joints::energy(
                &points,
                &p.keypoints[i],
                config.min_confidence,
                k,
                w.joints,
                &mut d_points,
            );
            let mut d_support = vec![DVec3::ZERO; support.len()];
            coco.backward(&d_points, &mut d_joints, &mut d_support);
            for (&v, d) in coco.support.iter().zip(&d_support) {
                d_vertices[v as usize] += *d;
            }

            let mut d_range = depth::RangeGradient::default();
            let mut depth_value = 0.0;
            let mut fresh = None;
            if let (Some(mask), Some(kg), Some((gw, gh)), Some(disparity), true) =
                (&p.masks[i], k_grid, grid, obs.depth.as_ref(), w.depth > 0.0)
            {
                let frags = match (&cache[task], refresh) {
                    (Some(kept), false) => kept,
                    _ => fresh.insert(depth::fragments(&posed.vertices, &model.faces, &kg, gw, gh, mask)),
                };
                let frame = disparity.index_axis(ndarray::Axis(0), t);
                let frame = frame.as_standard_layout();
                let ((zn, zf), _) = range_of(x, layout, t);
                depth_value = depth::energy(
                    frags,
                    &posed.vertices,
                    &model.faces,
                    frame.as_slice().expect("standard layout"),
                    zn,
                    zf,
                    w.depth,
                    &mut d_vertices,
                    &mut d_range,
                );
            }
            let g = model.backward(&params, Vertices::All, &d_vertices, &d_joints);
            let terms = FrameTerms {
                joints,
                depth: depth_value,
                d_pose: g.pose,
                d_transl: g.transl,
                d_betas: g.betas,
                d_scale: g.scale,
                frame: t,
                d_range,
            };
            (terms, fresh)
        })
        .collect();
    let results: Vec<FrameTerms> = results
        .into_iter()
        .enumerate()
        .map(|(task, (terms, fresh))| {
            if let Some(f) = fresh {
                fragment_cache[task] = Some(f);
            }
            terms
        })
        .collect();

    let mut grad = vec![0.0; layout.len];
    let mut range_grad = vec![(0.0, 0.0); obs.meta.num_frames];
    let (mut e_joints, mut e_depth) = (0.0, 0.0);
    for (&(n, i), r) in tasks.iter().zip(&results) {
        e_joints += r.joints;
        e_depth += r.depth;
        let o = layout.frame(n, i);
        for (g, d) in grad[o..o + 72].iter_mut().zip(&r.d_pose) {
            *g += d;
        }
        for a in 0..3 {
            grad[o + 72 + a] += r.d_transl[a];
        }
        for (g, d) in grad[layout.betas(n)].iter_mut().zip(&r.d_betas) {
            *g += d;
        }
        let s = 1.1f64.powf(x[layout.scale(n)]);
        grad[layout.scale(n)] += r.d_scale * s * 1.1f64.ln();
        range_grad[r.frame].0 += r.d_range.z_near;
        range_grad[r.frame].1 += r.d_range.z_far;
    }
    // z_near = softplus(a), z_far = z_near + 1 + softplus(b).
    for (t, (dn, df)) in range_grad.iter().enumerate() {
        let (_, (sa, sb)) = range_of(x, layout, t);
        grad[layout.range + 2 * t] += (dn + df) * sa;
        grad[layout.range + 2 * t + 1] += df * sb;
    }

    let (mut e_smpl, mut e_speed) = (0.0, 0.0);
    let mut scales = Vec::with_capacity(people.len());
    for (n, p) in people.iter().enumerate() {
        for i in 0..p.frames.len() {
            if p.matched[i] {
                let o = layout.frame(n, i);
                let (xs, gs) = (&x[o..o + 72], &mut grad[o..o + 72]);
                e_smpl += energy::prior::l1(xs, &p.pose_hat[i], w.smpl, gs);
            }
        }
        let b = layout.betas(n);
        if use_betas {
            let (xs, gs) = (&x[b.clone()], &mut grad[b]);
            e_smpl += energy::prior::l1(xs, &p.betas_hat, w.smpl * p.frames.len() as f64, gs);
        } else {
            // The regressor's β is in another shape space: a N(0, I) prior instead.
            for j in b {
                e_smpl += 0.5 * w.smpl * x[j] * x[j];
                grad[j] += w.smpl * x[j];
            }
        }
        let transl: Vec<DVec3> = (0..p.frames.len())
            .map(|i| DVec3::from_slice(&x[layout.frame(n, i) + 72..layout.frame(n, i) + 75]))
            .collect();
        let mut d = vec![DVec3::ZERO; transl.len()];
        e_speed += energy::speed::energy(&transl, &p.frames, w.speed, &mut d);
        for (i, g) in d.iter().enumerate() {
            let o = layout.frame(n, i) + 72;
            for a in 0..3 {
                grad[o + a] += g[a];
            }
        }
        scales.push(x[layout.scale(n)]);
    }
    let mut d_scales = vec![0.0; scales.len()];
    // Disabling the scale term leaves the scales free (the group term goes with it).
    let e_scale = if w.scale > 0.0 { energy::scale::energy(&scales, w.scale, &mut d_scales) } else { 0.0 };
    for (n, g) in d_scales.iter().enumerate() {
        grad[layout.scale(n)] += g;
    }
    let terms = vec![
        ("joints", e_joints),
        ("depth", e_depth),
        ("smpl", e_smpl),
        ("scale", e_scale),
        ("speed", e_speed),
    ];
    (grad, terms)
}
