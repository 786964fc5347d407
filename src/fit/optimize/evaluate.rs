//! One evaluation of the whole energy and its gradient: chunks of one person's frames posed,
//! scored by the person-frame and pair terms and differentiated on their own (in parallel), then
//! the person and global terms over the state vector, everything summed in a fixed order.

use glam::DVec3;
use rayon::prelude::*;

use super::layout::chain_scale;
use super::problem::{Chunk, IterationState, Problem};
use crate::body::{BodyGradient, BodyParams, PosedBody, ShapedRest, Vertices};
use crate::fit::energy::joints::Observed;
use crate::fit::energy::{
    self, FrameAt, FrameGradient, GlobalAt, GlobalGradient, PairAt, PairGradient, PersonAt, Scope, TERMS,
    depth,
};
use crate::gpu::{
    GpuError, Ground, GroundBody, GroundGradient, JointsFrame, JointsGradient, Skinning, TemporalBody,
};
use crate::render::fragments::Fragment;

/// Seconds of CPU time spent per part of the evaluation, summed over threads and iterations.
#[derive(Debug, Clone, PartialEq)]
pub struct PartTimes {
    /// LBS forward over the posed subset.
    pub pose: f64,
    /// Each term's own time, in `TERMS` order (the depth term's without its rasterising).
    pub terms: Vec<f64>,
    /// Rasterising the bodies into depth fragments (every `raster_every` iterations).
    pub raster: f64,
    /// The bodies' lowest vertices and their nearest scene points (`Footing`).
    pub footing: f64,
    /// LBS backward.
    pub backward: f64,
    /// The optimiser's step (RMSprop).
    pub step: f64,
    /// Scene cloud rebuilds and temporal target refreshes (wall time).
    pub scene: f64,
    pub targets: f64,
}

impl Default for PartTimes {
    fn default() -> Self {
        Self {
            pose: 0.0,
            terms: vec![0.0; TERMS.len()],
            raster: 0.0,
            footing: 0.0,
            backward: 0.0,
            step: 0.0,
            scene: 0.0,
            targets: 0.0,
        }
    }
}

impl std::ops::AddAssign<&PartTimes> for PartTimes {
    fn add_assign(&mut self, o: &PartTimes) {
        self.pose += o.pose;
        for (a, b) in self.terms.iter_mut().zip(&o.terms) {
            *a += b;
        }
        self.raster += o.raster;
        self.footing += o.footing;
        self.backward += o.backward;
        self.step += o.step;
        self.scene += o.scene;
        self.targets += o.targets;
    }
}

impl PartTimes {
    /// (name, seconds) pairs, for result.json's timings.
    pub fn named(&self) -> Vec<(String, f64)> {
        let mut out = vec![("pose_cpu_s".to_string(), self.pose)];
        out.extend(TERMS.iter().zip(&self.terms).map(|(t, s)| (format!("{}_cpu_s", t.name()), *s)));
        out.extend([
            ("raster_cpu_s".to_string(), self.raster),
            ("footing_cpu_s".to_string(), self.footing),
            ("backward_cpu_s".to_string(), self.backward),
            ("step_cpu_s".to_string(), self.step),
            ("scene_s".to_string(), self.scene),
            ("targets_s".to_string(), self.targets),
        ]);
        out
    }
}

/// A stopwatch whose laps are added to the slots they are charged to.
struct Laps(std::time::Instant);

impl Laps {
    fn start() -> Self {
        Self(std::time::Instant::now())
    }

    /// Adds the time since the last lap to `slot`.
    fn charge(&mut self, slot: &mut f64) {
        let now = std::time::Instant::now();
        *slot += (now - self.0).as_secs_f64();
        self.0 = now;
    }
}

/// The terms that run in one evaluation, with their weights and their index in `TERMS`.
#[derive(Clone)]
struct Active<'t> {
    frame: Vec<(usize, f64, &'t dyn energy::PersonFrameTerm)>,
    pair: Vec<(usize, f64, &'t dyn energy::PairTerm)>,
    person: Vec<(usize, f64, &'t dyn energy::PersonTerm)>,
    global: Vec<(usize, f64, &'t dyn energy::GlobalTerm)>,
}

impl Active<'static> {
    /// The terms switched on (weight > 0) whose stage has begun in `state`.
    fn new(state: &IterationState<'_>) -> Self {
        let mut active = Self { frame: Vec::new(), pair: Vec::new(), person: Vec::new(), global: Vec::new() };
        for (k, term) in TERMS.iter().enumerate() {
            let weight = state.weights.at(k);
            if weight <= 0.0 || !state.has_begun(term.stage()) {
                continue;
            }
            match term.scope() {
                Scope::PersonFrame(t) => active.frame.push((k, weight, t)),
                Scope::Pair(t) => active.pair.push((k, weight, t)),
                Scope::Person(t) => active.person.push((k, weight, t)),
                Scope::Global(t) => active.global.push((k, weight, t)),
            }
        }
        active
    }
}

impl Active<'_> {
    /// The running person-frame term named `name`: its index in `TERMS` and its weight.
    fn frame_term(&self, name: &str) -> Option<(usize, f64)> {
        self.frame.iter().find(|(k, _, _)| TERMS[*k].name() == name).map(|&(k, weight, _)| (k, weight))
    }

    /// The running pair term named `name`: its index in `TERMS` and its weight.
    fn pair_term(&self, name: &str) -> Option<(usize, f64)> {
        self.pair.iter().find(|(k, _, _)| TERMS[*k].name() == name).map(|&(k, weight, _)| (k, weight))
    }

    /// These terms less `TERMS[k]` (which runs elsewhere: on the GPU).
    fn without(&self, k: usize) -> Self {
        let mut out = self.clone();
        out.frame.retain(|(j, _, _)| *j != k);
        out.pair.retain(|(j, _, _)| *j != k);
        out
    }
}

/// One chunk's contribution: each term's value (in `TERMS` order), each posed body's gradient
/// (by frame index, the frame before the chunk included when it was posed), the depth-range
/// gradient per video frame, and freshly rasterised fragments (by person-frame index).
struct ChunkResult {
    values: Vec<f64>,
    times: PartTimes,
    bodies: Vec<(usize, BodyGradient)>,
    range: Vec<(usize, depth::RangeGradient)>,
    fragments: Vec<(usize, Vec<Fragment>)>,
}

/// The lowest vertex of `body` (`lowest`, where the GPU found it) and whether it stands on the
/// ground of `state`.
fn footing(
    problem: &Problem<'_>,
    state: &IterationState<'_>,
    body: &PosedBody,
    planted: bool,
    gravity: DVec3,
    lowest: Option<Option<usize>>,
) -> Option<energy::Footing> {
    let config = problem.config;
    let vertex = lowest.unwrap_or_else(|| energy::contact::lowest(&body.vertices, gravity))?;
    let foot = body.vertices[vertex];
    match (state.scene, state.floor) {
        (Some(scene), _) => {
            let target = scene.nearest_mean(foot, config.contact_neighbours).map(|(t, _)| t);
            let in_contact = target.is_some_and(|t| (foot - t).length() < config.contact_zeta_m);
            Some(energy::Footing { vertex, scene_target: target, in_contact })
        }
        (None, Some(floor)) => Some(energy::Footing {
            vertex,
            scene_target: None,
            in_contact: energy::floor::in_contact(floor.height(foot), planted, config.floor_zeta_m),
        }),
        (None, None) => None,
    }
}

/// Per-body gradient vectors as the slices the batched LBS backward takes.
fn slices(per_body: &[Vec<DVec3>]) -> Vec<&[DVec3]> {
    per_body.iter().map(Vec::as_slice).collect()
}

/// The frames of a chunk that are posed: the chunk's, and the frame before it again when a pair
/// term needs it.
fn posed_indices(problem: &Problem<'_>, active: &Active<'_>, chunk: Chunk) -> Vec<usize> {
    let p = &problem.people[chunk.person];
    let first = if !active.pair.is_empty()
        && chunk.start > 0
        && p.frames[chunk.start] == p.frames[chunk.start - 1] + 1
    {
        chunk.start - 1
    } else {
        chunk.start
    };
    (first..chunk.end).collect()
}

/// A chunk scored by the terms, before the backward pass: dL/d(vertices) and dL/d(joints) of
/// each posed body and, for the pose-only pair terms, dL/d(temporal subset).
struct Scored {
    values: Vec<f64>,
    times: PartTimes,
    indices: Vec<usize>,
    d_vertices: Vec<Vec<DVec3>>,
    d_joints: Vec<Vec<DVec3>>,
    d_pose_only: Option<Vec<Vec<DVec3>>>,
    range: Vec<(usize, depth::RangeGradient)>,
    fragments: Vec<(usize, Vec<Fragment>)>,
}

/// What the GPU computed of a chunk's terms, by posed body.
#[derive(Clone, Copy, Default)]
struct OnDevice<'a> {
    /// The joints term's index in `TERMS` and each body's value and gradients.
    joints: Option<(usize, &'a [JointsGradient])>,
    /// The temporal term's index and the value of each pair, by the body it ends at (its
    /// gradient goes straight to the pose-only backward pass).
    temporal: Option<(usize, &'a [f64])>,
    /// Each body's lowest vertex along gravity, for its footing.
    lowest: Option<&'a [Option<usize>]>,
    /// On the people's floor, the floor and slip terms (their indices in `TERMS`, where they
    /// run) and what they give each body; the CPU then needs no footing.
    ground: Option<(Option<usize>, Option<usize>, &'a [GroundGradient])>,
}

/// Scores one chunk of one person's frames, posed at `indices` (see [`posed_indices`]).
#[allow(clippy::too_many_arguments)]
fn score_chunk(
    problem: &Problem<'_>,
    state: &IterationState<'_>,
    active: &Active<'_>,
    x: &[f64],
    chunk: Chunk,
    kept: &[Option<Vec<Fragment>>],
    refresh: bool,
    indices: Vec<usize>,
    posed: &[PosedBody],
    on_device: OnDevice<'_>,
) -> Scored {
    let subset = &problem.subset;
    let n = chunk.person;
    let p = &problem.people[n];
    let mut times = PartTimes::default();
    let mut lap = Laps::start();
    let mut d_vertices: Vec<Vec<DVec3>> = posed.iter().map(|b| vec![DVec3::ZERO; b.vertices.len()]).collect();
    let mut d_joints: Vec<Vec<DVec3>> = posed.iter().map(|b| vec![DVec3::ZERO; b.joints.len()]).collect();
    let mut values = vec![0.0; TERMS.len()];
    let mut range = Vec::new();
    let mut fresh = Vec::new();
    let gravity = state.gravity();
    let grounded = state.scene.is_some() || state.floor.is_some();
    let mut footings: Vec<Option<energy::Footing>> = vec![None; posed.len()];

    for (b, &i) in indices.iter().enumerate() {
        if i < chunk.start {
            continue;
        }
        // The joints term as the GPU computed it (the first term, so the gradients start from it
        // exactly as the CPU's start from its own).
        if let Some((k, gradients)) = on_device.joints {
            let g = &gradients[b];
            values[k] += g.value;
            d_joints[b].copy_from_slice(&g.joints);
            for (&s, d) in subset.support.iter().zip(&g.support) {
                d_vertices[b][s] += *d;
            }
        }
        if grounded && on_device.ground.is_none() {
            let lowest = on_device.lowest.map(|l| l[b]);
            footings[b] = footing(problem, state, &posed[b], p.planted[i], gravity, lowest);
            lap.charge(&mut times.footing);
        }
        let kept_fragments = if refresh { None } else { kept[i - chunk.start].as_deref() };
        let at = FrameAt {
            problem,
            state,
            x,
            person: n,
            index: i,
            frame: p.frames[i],
            body: &posed[b],
            gravity,
            footing: footings[b],
            kept_fragments,
        };
        let mut d_range = None;
        let mut fresh_fragments = None;
        for &(k, weight, term) in &active.frame {
            let mut raster_seconds = 0.0;
            let mut grad = FrameGradient {
                vertices: &mut d_vertices[b],
                joints: &mut d_joints[b],
                range: &mut d_range,
                fresh_fragments: &mut fresh_fragments,
                raster_seconds: &mut raster_seconds,
            };
            term.add(&at, weight, &mut values[k], &mut grad);
            lap.charge(&mut times.terms[k]);
            times.raster += raster_seconds;
            times.terms[k] -= raster_seconds;
        }
        // The floor term as the GPU computed it: the last person-frame term, so its gradient
        // comes after the CPU's terms' as it would on the CPU.
        if let Some((Some(k), _, ground)) = on_device.ground {
            let g = &ground[b];
            values[k] += g.floor_value;
            d_vertices[b][g.vertex] += g.floor;
        }
        if let Some(d) = d_range {
            range.push((p.frames[i], d));
        }
        if let Some(f) = fresh_fragments {
            fresh.push((problem.task_index(n, i), f));
        }
    }

    // The pair terms, over consecutive video frames (b − 1, b). A pose-only term's gradient goes
    // through a backward pass of its own over the temporal subset, of which only θ is kept.
    let pose_only = active.pair.iter().any(|(_, _, t)| t.pose_only());
    let mut d_pose_only: Vec<Vec<DVec3>> =
        vec![vec![DVec3::ZERO; if pose_only { subset.temporal.len() } else { 0 }]; posed.len()];
    for b in 1..posed.len() {
        let (i, before) = (indices[b], indices[b - 1]);
        if p.frames[i] != p.frames[before] + 1 {
            continue;
        }
        // The slip term as the GPU computed it: the first pair term, so before the CPU's.
        if let Some((_, Some(k), ground)) = on_device.ground {
            let g = &ground[b];
            values[k] += g.slip_value;
            d_vertices[b][g.vertex] += g.slip;
            d_vertices[b - 1][g.vertex] -= g.slip;
        }
        if let Some((k, pair_values)) = on_device.temporal {
            values[k] += pair_values[b];
        }
        let (head, tail) = d_vertices.split_at_mut(b);
        let (head_pose, tail_pose) = d_pose_only.split_at_mut(b);
        let at = PairAt {
            problem,
            state,
            person: n,
            index: i,
            before: &posed[b - 1],
            now: &posed[b],
            footing_now: footings[b],
        };
        let mut grad = PairGradient {
            before: &mut head[b - 1],
            now: &mut tail[0],
            pose_only_before: &mut head_pose[b - 1],
            pose_only_now: &mut tail_pose[0],
        };
        for &(k, weight, term) in &active.pair {
            term.add(&at, weight, &mut values[k], &mut grad);
            lap.charge(&mut times.terms[k]);
        }
    }

    Scored {
        values,
        times,
        indices,
        d_vertices,
        d_joints,
        d_pose_only: pose_only.then_some(d_pose_only),
        range,
        fragments: fresh,
    }
}

/// A person's shape, blended once an iteration for all of their chunks: at the posed vertices,
/// and at the temporal term's (`None` when it is not running).
struct PersonShape {
    posed: ShapedRest,
    temporal: Option<ShapedRest>,
}

/// Poses, scores and differentiates one chunk on this thread (the CPU path).
#[allow(clippy::too_many_arguments)]
fn evaluate_chunk(
    problem: &Problem<'_>,
    state: &IterationState<'_>,
    active: &Active<'_>,
    x: &[f64],
    chunk: Chunk,
    shape: &PersonShape,
    kept: &[Option<Vec<Fragment>>],
    refresh: bool,
) -> ChunkResult {
    let model = problem.model;
    let indices = posed_indices(problem, active, chunk);
    let params: Vec<BodyParams<'_>> = indices.iter().map(|&i| problem.params(x, chunk.person, i)).collect();
    let mut lap = Laps::start();
    let posed: Vec<PosedBody> = model.forward_shaped(&params, problem.vertices(), &shape.posed);
    let mut pose_seconds = 0.0;
    lap.charge(&mut pose_seconds);
    let scored =
        score_chunk(problem, state, active, x, chunk, kept, refresh, indices, &posed, OnDevice::default());
    let mut lap = Laps::start();
    let mut gradients = model.backward_shaped(
        &params,
        problem.vertices(),
        &shape.posed,
        &slices(&scored.d_vertices),
        &slices(&scored.d_joints),
    );
    if let Some(d_pose_only) = &scored.d_pose_only {
        let no_joints: Vec<&[DVec3]> = vec![&[]; params.len()];
        let temporal = Vertices::Subset(&problem.subset.temporal_ids);
        let rest = shape.temporal.as_ref().expect("shaped at the temporal vertices when the term runs");
        let pose = model.backward_shaped(&params, temporal, rest, &slices(d_pose_only), &no_joints);
        add_pose_only(&mut gradients, &pose);
    }
    let mut backward_seconds = 0.0;
    lap.charge(&mut backward_seconds);
    let mut result = scored.finish(gradients);
    result.times.pose += pose_seconds;
    result.times.backward += backward_seconds;
    result
}

/// A pose-only term's gradient reaches θ alone.
fn add_pose_only(gradients: &mut [BodyGradient], pose_only: &[BodyGradient]) {
    for (g, p) in gradients.iter_mut().zip(pose_only) {
        for (a, d) in g.pose.iter_mut().zip(&p.pose) {
            *a += d;
        }
    }
}

impl Scored {
    /// The chunk's result once its bodies' gradients (in `indices` order) are known.
    fn finish(self, gradients: Vec<BodyGradient>) -> ChunkResult {
        let bodies = self.indices.iter().copied().zip(gradients).collect();
        ChunkResult {
            values: self.values,
            times: self.times,
            bodies,
            range: self.range,
            fragments: self.fragments,
        }
    }
}

/// The chunks in passes of about `gpu_bodies_per_pass` bodies (enough to fill a large GPU, few
/// enough that what the CPU holds between the GPU's calls stays in the tens of MB whatever the
/// video's length): each pass posed in one batch on the GPU, scored on the CPU threads, then
/// differentiated in one batch on the GPU again.
#[allow(clippy::too_many_arguments)]
fn evaluate_on_gpu(
    problem: &Problem<'_>,
    skinning: &Skinning<'_>,
    state: &IterationState<'_>,
    active: &Active<'_>,
    x: &[f64],
    cache: &[Option<Vec<Fragment>>],
    refresh: bool,
    times: &mut PartTimes,
) -> Result<Vec<ChunkResult>, GpuError> {
    let mut results = Vec::with_capacity(problem.chunks.len());
    let mut pass: Vec<(Chunk, Vec<usize>)> = Vec::new();
    let mut bodies = 0;
    // A pass is one of the skinning's dispatches, so a pair of frames is never split between two.
    let capacity = skinning.bodies_per_dispatch(problem.vertices());
    for (k, &chunk) in problem.chunks.iter().enumerate() {
        let indices = posed_indices(problem, active, chunk);
        if !pass.is_empty() && bodies + indices.len() > capacity {
            let chunks = std::mem::take(&mut pass);
            results.extend(evaluate_pass_on_gpu(
                problem, skinning, state, active, x, cache, refresh, times, chunks,
            )?);
            bodies = 0;
        }
        bodies += indices.len();
        pass.push((chunk, indices));
        if bodies >= problem.config.gpu_bodies_per_pass || k + 1 == problem.chunks.len() {
            let chunks = std::mem::take(&mut pass);
            results.extend(evaluate_pass_on_gpu(
                problem, skinning, state, active, x, cache, refresh, times, chunks,
            )?);
            bodies = 0;
        }
    }
    Ok(results)
}

/// One pass of [`evaluate_on_gpu`]: `chunks` with the frames each poses.
#[allow(clippy::too_many_arguments)]
fn evaluate_pass_on_gpu(
    problem: &Problem<'_>,
    skinning: &Skinning<'_>,
    state: &IterationState<'_>,
    active: &Active<'_>,
    x: &[f64],
    cache: &[Option<Vec<Fragment>>],
    refresh: bool,
    times: &mut PartTimes,
    chunks: Vec<(Chunk, Vec<usize>)>,
) -> Result<Vec<ChunkResult>, GpuError> {
    let params: Vec<BodyParams<'_>> =
        chunks.iter().flat_map(|(c, ids)| ids.iter().map(|&i| problem.params(x, c.person, i))).collect();
    let mut lap = Laps::start();
    let (posed, on_device) = skinning.forward_kept(&params, problem.vertices())?;
    lap.charge(&mut times.pose);
    // The joints term on the device, on the vertices just posed there; the CPU scores the rest.
    let joints_on_gpu = problem.joints_kernel.as_ref().zip(active.frame_term("joints"));
    let (mut cpu_active, joints) = match joints_on_gpu {
        Some((kernel, (k, weight))) => {
            let frames: Vec<JointsFrame<'_>> = chunks
                .iter()
                .flat_map(|(c, ids)| ids.iter().map(move |&i| (c.person, i)))
                .zip(posed.iter().zip(&params))
                .map(|((n, i), (body, p))| JointsFrame {
                    joints: &body.joints,
                    transl: p.transl,
                    observed: Observed::of(problem, n, i),
                    weight,
                })
                .collect();
            let gradients = kernel.evaluate(&on_device, &frames)?;
            lap.charge(&mut times.terms[k]);
            (active.without(k), Some((k, gradients)))
        }
        None => (active.clone(), None),
    };
    // The bodies' lowest vertices there too, once the ground is in the energy.
    let lowest = match &problem.footing_kernel {
        Some(kernel) if state.scene.is_some() || state.floor.is_some() => {
            let transl: Vec<DVec3> = params.iter().map(|p| p.transl).collect();
            let found = kernel.lowest(&on_device, &transl, state.gravity())?;
            lap.charge(&mut times.footing);
            Some(found)
        }
        _ => None,
    };
    // On the people's floor, the floor and slip terms there too, on those vertices.
    let floor_terms = (active.frame_term("floor"), active.pair_term("slip"));
    let ground = match (&problem.ground_kernel, &lowest, state.scene, state.floor, floor_terms) {
        (_, _, _, _, (None, None)) => None,
        (Some(kernel), Some(lowest), None, Some(floor), (floor_term, slip_term)) => {
            let mut bodies = Vec::with_capacity(params.len());
            for (chunk, ids) in &chunks {
                let p = &problem.people[chunk.person];
                for (b, &i) in ids.iter().enumerate() {
                    let at = bodies.len();
                    bodies.push(GroundBody {
                        transl: params[at].transl,
                        lowest: lowest[at].expect("posed bodies have vertices"),
                        planted: p.planted[i],
                        pair: b > 0 && p.frames[i] == p.frames[ids[b - 1]] + 1,
                    });
                }
            }
            let constants = Ground {
                floor: *floor,
                zeta_m: problem.config.floor_zeta_m,
                floor_weight: floor_term.map_or(0.0, |t| t.1),
                slip_weight: slip_term.map_or(0.0, |t| t.1),
            };
            let gradients = kernel.evaluate(&on_device, &bodies, &constants)?;
            lap.charge(&mut times.footing);
            for (k, _) in floor_term.into_iter().chain(slip_term) {
                cpu_active = cpu_active.without(k);
            }
            Some((floor_term.map(|t| t.0), slip_term.map(|t| t.0), gradients))
        }
        _ => None,
    };
    // The temporal term there too, once it has targets.
    let temporal_on_gpu =
        problem.temporal_kernel.as_ref().zip(active.pair_term("temporal")).zip(state.targets);
    let temporal = match temporal_on_gpu {
        Some(((kernel, (k, weight)), targets)) => {
            let floats = problem.subset.temporal.len() * 3;
            let mut bodies = Vec::with_capacity(params.len());
            for (chunk, ids) in &chunks {
                let p = &problem.people[chunk.person];
                for (b, &i) in ids.iter().enumerate() {
                    let pair = b > 0 && p.frames[i] == p.frames[ids[b - 1]] + 1;
                    bodies.push(TemporalBody {
                        transl: params[bodies.len()].transl,
                        pair_target: pair.then(|| &targets[chunk.person][i * floats..(i + 1) * floats]),
                    });
                }
            }
            let gradients = kernel.evaluate(&on_device, &bodies, weight)?;
            lap.charge(&mut times.terms[k]);
            cpu_active = cpu_active.without(k);
            Some((k, gradients))
        }
        None => None,
    };
    drop(on_device);
    let mut posed = posed.into_iter();
    let posed: Vec<Vec<PosedBody>> =
        chunks.iter().map(|(_, ids)| posed.by_ref().take(ids.len()).collect()).collect();
    // Where each chunk's bodies begin in the pass.
    let mut starts = Vec::with_capacity(chunks.len());
    let mut first = 0;
    for (_, ids) in &chunks {
        starts.push(first);
        first += ids.len();
    }
    let scored: Vec<Scored> = chunks
        .into_par_iter()
        .zip(&posed)
        .zip(starts)
        .map(|(((chunk, ids), bodies), first)| {
            let from = problem.task_index(chunk.person, chunk.start);
            let to = from + chunk.end - chunk.start;
            let mine = first..first + ids.len();
            let on_device = OnDevice {
                joints: joints.as_ref().map(|(k, g)| (*k, &g[mine.clone()])),
                temporal: temporal.as_ref().map(|(k, g)| (*k, &g.values[mine.clone()])),
                lowest: lowest.as_ref().map(|l| &l[mine.clone()]),
                ground: ground.as_ref().map(|(f, s, g)| (*f, *s, &g[mine.clone()])),
            };
            score_chunk(
                problem,
                state,
                &cpu_active,
                x,
                chunk,
                &cache[from..to],
                refresh,
                ids,
                bodies,
                on_device,
            )
        })
        .collect();
    drop(posed);
    let mut lap = Laps::start();
    let d_vertices: Vec<&[DVec3]> = scored.iter().flat_map(|s| slices(&s.d_vertices)).collect();
    let d_joints: Vec<&[DVec3]> = scored.iter().flat_map(|s| slices(&s.d_joints)).collect();
    let mut gradients = skinning.backward(&params, problem.vertices(), &d_vertices, &d_joints)?;
    // The pose-only gradients: the GPU's temporal term's and any the CPU's pair terms made.
    let from_cpu: Option<Vec<&[DVec3]>> = scored
        .iter()
        .any(|s| s.d_pose_only.is_some())
        .then(|| scored.iter().flat_map(|s| slices(s.d_pose_only.as_deref().unwrap_or_default())).collect());
    let summed: Vec<Vec<DVec3>>;
    let d_pose_only: Option<Vec<&[DVec3]>> = match (&temporal, from_cpu) {
        (None, from_cpu) => from_cpu,
        (Some((_, g)), None) => Some(slices(&g.bodies)),
        (Some((_, g)), Some(from_cpu)) => {
            summed = g
                .bodies
                .iter()
                .zip(from_cpu)
                .map(|(a, b)| a.iter().zip(b).map(|(x, y)| *x + *y).collect())
                .collect();
            Some(slices(&summed))
        }
    };
    if let Some(d_pose_only) = d_pose_only {
        let no_joints: Vec<&[DVec3]> = vec![&[]; params.len()];
        let temporal = Vertices::Subset(&problem.subset.temporal_ids);
        add_pose_only(&mut gradients, &skinning.backward(&params, temporal, &d_pose_only, &no_joints)?);
    }
    lap.charge(&mut times.backward);
    let mut gradients = gradients.into_iter();
    Ok(scored
        .into_iter()
        .map(|s| {
            let mine = gradients.by_ref().take(s.indices.len()).collect();
            s.finish(mine)
        })
        .collect())
}

/// Each term's name and value.
pub type TermValues = Vec<(&'static str, f64)>;

/// The energy's terms at `x` (every term of `TERMS`, 0 where off) and its gradient. Fragments
/// are re-rasterised when `refresh` (or on the first call) and kept in `fragment_cache`
/// otherwise.
pub fn evaluate(
    problem: &Problem<'_>,
    state: &IterationState<'_>,
    x: &[f64],
    fragment_cache: &mut Vec<Option<Vec<Fragment>>>,
    refresh: bool,
    times: &mut PartTimes,
) -> Result<(Vec<f64>, TermValues), GpuError> {
    let layout = &problem.layout;
    let tasks = problem.person_frames();
    let refresh = refresh || fragment_cache.len() != tasks;
    if fragment_cache.len() != tasks {
        *fragment_cache = vec![None; tasks];
    }
    let active = Active::new(state);
    let cache: &[Option<Vec<Fragment>>] = fragment_cache;
    let results: Vec<ChunkResult> = match problem.skinning {
        Some(skinning) => evaluate_on_gpu(problem, skinning, state, &active, x, cache, refresh, times)?,
        None => {
            // Each person's β blended once for all of their chunks (the same bits as per chunk).
            let mut lap = Laps::start();
            let temporal = active.pair.iter().any(|(_, _, t)| t.pose_only());
            let shapes: Vec<PersonShape> = (0..problem.people.len())
                .into_par_iter()
                .map(|n| {
                    let betas = &x[layout.betas(n)];
                    PersonShape {
                        posed: problem.model.shaped_rest(betas, problem.vertices()),
                        temporal: temporal.then(|| {
                            problem.model.shaped_rest(betas, Vertices::Subset(&problem.subset.temporal_ids))
                        }),
                    }
                })
                .collect();
            lap.charge(&mut times.pose);
            problem
                .chunks
                .par_iter()
                .map(|&chunk| {
                    let from = problem.task_index(chunk.person, chunk.start);
                    let to = from + chunk.end - chunk.start;
                    evaluate_chunk(
                        problem,
                        state,
                        &active,
                        x,
                        chunk,
                        &shapes[chunk.person],
                        &cache[from..to],
                        refresh,
                    )
                })
                .collect()
        }
    };

    // Summed in chunk order, so the result does not depend on the thread count.
    let mut grad = vec![0.0; layout.len];
    let mut range_grad = vec![(0.0, 0.0); problem.obs.meta.num_frames];
    let mut values = vec![0.0; TERMS.len()];
    for (chunk, r) in problem.chunks.iter().zip(results) {
        let n = chunk.person;
        for (v, c) in values.iter_mut().zip(&r.values) {
            *v += c;
        }
        *times += &r.times;
        let s = super::layout::scale(x[layout.scale(n)]);
        for (i, g) in &r.bodies {
            let o = layout.frame(n, *i);
            for (a, d) in grad[o..o + 72].iter_mut().zip(&g.pose) {
                *a += d;
            }
            for a in 0..3 {
                grad[o + 72 + a] += g.transl[a];
            }
            for (a, d) in grad[layout.betas(n)].iter_mut().zip(&g.betas) {
                *a += d;
            }
            grad[layout.scale(n)] += chain_scale(g.scale, s);
        }
        for (t, d) in r.range {
            range_grad[t].0 += d.z_near;
            range_grad[t].1 += d.z_far;
        }
        for (task, f) in r.fragments {
            fragment_cache[task] = Some(f);
        }
    }

    let mut lap = Laps::start();
    for &(k, weight, term) in &active.person {
        for n in 0..problem.people.len() {
            term.add(&PersonAt { problem, x, person: n }, weight, &mut values[k], &mut grad);
        }
        lap.charge(&mut times.terms[k]);
    }
    let ranges = problem.ranges(x);
    for &(k, weight, term) in &active.global {
        let mut out = GlobalGradient { x: &mut grad, ranges: &mut range_grad };
        term.add(&GlobalAt { problem, x, ranges: &ranges }, weight, &mut values[k], &mut out);
        lap.charge(&mut times.terms[k]);
    }
    layout.add_range_gradient(x, &range_grad, &mut grad);
    let terms = TERMS.iter().zip(values).map(|(t, v)| (t.name(), v)).collect();
    Ok((grad, terms))
}
