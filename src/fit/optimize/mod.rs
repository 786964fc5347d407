//! The whole-video optimisation of the paper: energy I (joints, depth, silhouette, SMPL prior,
//! scale, speed) from the first iteration, energy II (contact, slip, temporal) once the scene
//! exists, minimised by RMSprop from the baseline's start. Every iteration evaluates every
//! person-frame (the silhouette every third frame), sums the gradient over the sequence, and
//! takes one step.
//!
//! Variables: per person β (the model's shape coefficients) and x with scale s = 1.1ˣ; per
//! person-frame θ (72) and Γ (3); per frame a, b with z_near = softplus(a) and
//! z_far = z_near + 1 + softplus(b). Unlike the reference, z_far's gradient reaches z_near too
//! (the reference detaches it): the range moves as one when the far end needs it.
//!
//! No mesh of the whole video is ever held: the gradient is accumulated over chunks of
//! consecutive frames of one person, each posed, scored and differentiated on its own (with the
//! frame before it posed again for the terms that pair consecutive frames), so posed vertices
//! and their gradients are bounded by the thread count. What grows with the video is small per
//! person-frame: the state (75 values and two optimiser moments), the depth fragments kept
//! between re-rasterisations, two masks, the temporal term's target velocities and each chunk's
//! parameter gradient before it is summed.
//!
//! The parts, one per file: [`config`] (the settings), [`layout`] (the state vector and the
//! variables' transforms), [`people`] and [`mask`] (what each person brings), [`subset`] (the
//! vertices posed), [`problem`] (what every evaluation reads), [`evaluate`] (one evaluation of
//! the registry's terms, `crate::fit::energy::TERMS`), [`rmsprop`] (the step).
//!
//! The bodies are posed over a decimated subset of the model's vertices (`crate::body::decimate`)
//! and rendered with the matching coarse mesh: at the working resolution a person is a few dozen
//! pixels tall, and posing every vertex of the model would be nearly all of the time.

use glam::DVec3;

mod config;
mod evaluate;
mod gauge;
mod layout;
mod mask;
mod people;
mod problem;
mod rmsprop;
mod subset;

pub use config::{FloorFrom, OptimizeConfig};
pub use evaluate::{PartTimes, evaluate};
pub use layout::{Layout, chain_scale, scale};
pub use people::PersonData;
pub use problem::{FeetRanges, IterationState, Problem};
pub use rmsprop::RmsProp;

use self::layout::scale_variable;
use self::rmsprop::Step;
use super::energy::Weights;
use super::floor::{
    FeetFrom, Gauge, feet_settle_the_tilt, normal_from_walkers, plane_with_normal, second_look_normal,
    size_with_normal,
};
use super::init::FittedPerson;
use super::range_smoothing::{StartRanges, start_floor};
use super::scene::{Plane, SceneCloud};
use crate::associate::Tracks;
use crate::body::BodyModel;
use crate::gpu::{RmsPropOnGpu, Skinning};
use crate::observe::Observations;
use crate::render::fragments::Fragment;
use crate::video::Intrinsics;

/// The optimised values.
pub struct Solution {
    pub people: Vec<SolvedPerson>,
    pub z_range: Vec<(f64, f64)>,
    /// Final value of each term.
    pub energy: Vec<(&'static str, f64)>,
    /// Each term's value at every iteration (before its step), in the order of `energy`.
    pub history: Vec<Vec<f64>>,
    /// The scene at the end, when the cache has depth.
    pub scene: Option<SceneCloud>,
    /// The floor found from the people's feet at the end (none where the scene cloud's is used),
    /// and the camera height the stature prior implied (to compare with a height the user gave).
    pub people_floor: Option<Plane>,
    pub stature_camera_height_m: Option<f64>,
    /// Each term's weight as the fit used it (the depth's lowered where the people's floor
    /// holds the feet: `OptimizeConfig::depth_weight_on_people_floor`).
    pub weights: Weights,
    pub times: PartTimes,
    /// Wall time of the iterations.
    pub seconds: f64,
}

pub struct SolvedPerson {
    pub id: usize,
    pub betas: Vec<f64>,
    pub scale: f64,
    pub frames: Vec<usize>,
    pub pose: Vec<Vec<f64>>,
    pub transl: Vec<DVec3>,
}

/// Called after every iteration with its index and each term's value.
pub type Progress<'a> = &'a (dyn Fn(usize, &[(&'static str, f64)]) + Sync);

/// Runs the optimisation from `start` (the baseline's people, in `tracks.people` order).
#[allow(clippy::too_many_arguments)]
pub fn optimize(
    obs: &Observations,
    tracks: &Tracks,
    start: &[(usize, FittedPerson)],
    model: &BodyModel,
    k: &Intrinsics,
    use_betas: bool,
    config: &OptimizeConfig,
    skinning: Option<&Skinning<'_>>,
    progress: Option<Progress<'_>>,
) -> Result<Solution, super::FitError> {
    let problem = Problem::new(obs, tracks, start, model, k, use_betas, config, skinning)?;
    let layout = &problem.layout;
    let mut x = problem.start(start);
    let mut times = PartTimes::default();
    let weight = |name: &str| config.weights.get(name).unwrap_or(0.0);
    // The floor comes from the people (`fit::floor`): found with everyone's size at the start,
    // then refitted as the bodies move. With depth too, unless the paper's scene cloud is asked
    // for: the cloud's floor bends with the depth network's errors (issue #14's hard scenes: 1 m
    // too high and 10° off on one), the people's feet do not. Where they give no floor (nobody
    // walks) the feet meet nothing: measured, contact and slip against the cloud did worse than
    // no contact there (README "The floor with depth").
    let floor_from = match config.floor_from {
        FloorFrom::People
            if obs.depth.is_some()
                && (obs.meta.num_frames as f64) < super::floor::MIN_CLIP_S_WITH_DEPTH * obs.meta.fps =>
        {
            log::info!(
                "a clip under {} s: the feet stand on the scene cloud, not on a floor from the people's few steps",
                super::floor::MIN_CLIP_S_WITH_DEPTH
            );
            FloorFrom::Scene
        }
        chosen => chosen,
    };
    let floor_wanted = (obs.depth.is_none() || floor_from == FloorFrom::People)
        && (weight("floor") > 0.0 || weight("stature") > 0.0);
    // With depth and no known camera height the scene's metric scale is anchored by gauge moves
    // (`gauge`): at the start, before each rebuild of the scene and at the end.
    let anchored = obs.depth.is_some() && config.camera_height_m.is_none() && weight("stature") > 0.0;
    let gauge = config.camera_height_m.map_or(Gauge::Stature, Gauge::CameraHeight);
    let mut people_floor: Option<Plane> = None;
    // Whether the start's feet settle the floor's tilt without the image's verticals.
    let mut start_feet_settle_tilt = false;
    if floor_wanted {
        let clock = std::time::Instant::now();
        let as_placed = problem.planted_feet(&x, DVec3::Y, FeetRanges::AsPlaced);
        let smoothed = match config.start_ranges {
            StartRanges::AsPlaced => Vec::new(),
            StartRanges::Smoothed | StartRanges::Either => {
                problem.planted_feet(&x, DVec3::Y, FeetRanges::Smoothed)
            }
        };
        match start_floor(&as_placed, &smoothed, gauge, config.start_ranges) {
            Some((sizing, reading)) => {
                log::debug!(
                    "floor from the people at the start ({reading:?} ranges): {}; size factors {:?}",
                    super::floor::CameraPose::from_floor(&sizing.floor),
                    sizing.factors
                );
                resize(&problem, &mut x, &sizing.factors);
                people_floor = Some(sizing.floor);
                let people = if reading == StartRanges::Smoothed { &smoothed } else { &as_placed };
                start_feet_settle_tilt = feet_settle_the_tilt(people);
            }
            None if obs.depth.is_some() => log::info!(
                "too few planted feet to find a floor from the people (nobody walks, or the feet do not lie on one plane): \
                 the fit runs without contact (the scene cloud is still built, as an output)"
            ),
            None => log::warn!(
                "too few planted feet to find a floor (nobody walks, or the feet do not lie on one plane): \
                 the fit runs without a floor, everyone at the body model's mean size"
            ),
        }
        times.scene += clock.elapsed().as_secs_f64();
    }
    let mut weights = config.weights.clone();
    if people_floor.is_some()
        && obs.depth.is_some()
        && let Some(depth) = weights.get_mut("depth")
    {
        *depth *= config.depth_weight_on_people_floor;
        log::debug!(
            "the feet hold a floor: the depth term's weight ×{}",
            config.depth_weight_on_people_floor
        );
    }
    if anchored {
        let k = gauge::anchor(&problem, &mut x);
        scale_floor(&mut people_floor, k);
        log::debug!("the scene's scale at the start: ×{k:.4} to the adults' likeliest statures");
    }
    let mut rmsprop = match skinning {
        Some(s) => Step::Gpu(RmsPropOnGpu::new(
            s.gpu(),
            layout.len,
            (config.learning_rate, config.alpha, config.momentum, config.decay),
            s.precision(),
        )?),
        None => Step::Cpu(RmsProp::new(
            layout.len,
            config.learning_rate,
            config.alpha,
            config.momentum,
            config.decay,
        )),
    };
    let mut history = Vec::with_capacity(config.iterations.min(crate::limits::MAX_ITERATIONS));
    let mut fragments: Vec<Option<Vec<Fragment>>> = Vec::new();
    let mut scene: Option<SceneCloud> = None;
    let mut targets: Option<Vec<Vec<f32>>> = None;
    // The scene cloud is built when a term of energy II reads it and the feet stand on it (not
    // on the people's floor).
    let wants = |stage: super::energy::Stage| {
        super::energy::TERMS.iter().any(|t| t.stage() == stage && weight(t.name()) > 0.0)
    };
    let (energy_two, temporal) =
        (wants(super::energy::Stage::EnergyTwo), wants(super::energy::Stage::Temporal));
    let scene_in_loop = energy_two && floor_from == FloorFrom::Scene && obs.depth.is_some();
    let started = std::time::Instant::now();
    for iteration in 0..config.iterations {
        let due =
            |from: usize, every: usize| iteration >= from && (iteration - from).is_multiple_of(every.max(1));
        if anchored && iteration > 0 && due(config.scene_from, config.scene_every) {
            let k = gauge::anchor(&problem, &mut x);
            scale_floor(&mut people_floor, k);
            log::debug!("iteration {iteration}: the scene's scale ×{k:.4} to the adults' likeliest statures");
        }
        // With depth the tilt is never refitted: it is looked at once more, here, from the bodies
        // energy I has fitted, before the floor first holds their feet (`floor::second_look_normal`).
        if config.second_floor_look
            && obs.depth.is_some()
            && !config.refit_floor_tilt
            && start_feet_settle_tilt
            && iteration == config.scene_from
            && let Some(floor) = people_floor
        {
            let clock = std::time::Instant::now();
            let people = problem.planted_feet(&x, -floor.normal, FeetRanges::AsPlaced);
            let sizing = second_look_normal(&people).and_then(|n| size_with_normal(&people, n, gauge));
            if let Some(sizing) = sizing {
                log::debug!(
                    "iteration {iteration}: the floor looked at again from the fitted bodies: {}; size factors {:?}",
                    super::floor::CameraPose::from_floor(&sizing.floor),
                    sizing.factors
                );
                resize(&problem, &mut x, &sizing.factors);
                people_floor = Some(sizing.floor);
                if anchored {
                    let k = gauge::anchor(&problem, &mut x);
                    scale_floor(&mut people_floor, k);
                }
            }
            times.scene += clock.elapsed().as_secs_f64();
        }
        if config.refit_floor
            && people_floor.is_some()
            && iteration > config.scene_from
            && due(config.scene_from, config.scene_every)
        {
            let clock = std::time::Instant::now();
            people_floor = refit_floor(&problem, &x, people_floor, config);
            times.scene += clock.elapsed().as_secs_f64();
        }
        if scene_in_loop && due(config.scene_from, config.scene_every) {
            let clock = std::time::Instant::now();
            scene = problem.scene(&x);
            times.scene += clock.elapsed().as_secs_f64();
        }
        if temporal && due(config.temporal_from, config.temporal_every) {
            let clock = std::time::Instant::now();
            targets = Some(problem.temporal_targets(&x));
            times.targets += clock.elapsed().as_secs_f64();
        }
        let refresh = iteration.is_multiple_of(config.raster_every.max(1));
        let floor_now = people_floor.filter(|_| iteration >= config.scene_from);
        let state = IterationState {
            weights: &weights,
            scene: scene.as_ref(),
            floor: floor_now.as_ref(),
            targets: targets.as_deref(),
        };
        let (grad, terms) = evaluate(&problem, &state, &x, &mut fragments, refresh, &mut times)?;
        history.push(terms.iter().map(|t| t.1).collect());
        if let Some(report) = progress {
            report(iteration, &terms);
        }
        let clock = std::time::Instant::now();
        rmsprop.step(&mut x, &grad)?;
        times.step += clock.elapsed().as_secs_f64();
    }
    let seconds = started.elapsed().as_secs_f64();
    if anchored {
        // A last move: the picture terms cannot tell, and the adults then average the prior.
        let k = gauge::anchor(&problem, &mut x);
        scale_floor(&mut people_floor, k);
        log::debug!("the scene's scale at the end: ×{k:.4}");
    }
    let state = IterationState {
        weights: &weights,
        scene: scene.as_ref(),
        floor: people_floor.as_ref(),
        targets: targets.as_deref(),
    };
    let (_, last) = evaluate(&problem, &state, &x, &mut fragments, true, &mut PartTimes::default())?;
    // The scene under the final depth ranges (built even when energy II is off: it is an output).
    let scene = problem.scene(&x);

    let solved: Vec<SolvedPerson> = problem
        .people
        .iter()
        .enumerate()
        .map(|(n, p)| SolvedPerson {
            id: p.id,
            betas: x[layout.betas(n)].to_vec(),
            scale: scale(x[layout.scale(n)]),
            frames: p.frames.clone(),
            pose: (0..p.frames.len()).map(|i| x[layout.pose(n, i)].to_vec()).collect(),
            transl: (0..p.frames.len()).map(|i| layout.translation(&x, n, i)).collect(),
        })
        .collect();
    let z_range = problem.ranges(&x);
    // The camera height the stature prior would give, with the people as fitted.
    let heights: Vec<f64> = solved.iter().map(|p| p.scale * model.height_m(&p.betas)).collect();
    let stature_camera_height_m =
        people_floor.zip(super::floor::stature_gauge(&heights)).map(|(floor, k)| floor.offset * k);
    Ok(Solution {
        people: solved,
        z_range,
        energy: last,
        history,
        scene,
        people_floor,
        stature_camera_height_m,
        weights,
        times,
        seconds,
    })
}

/// Every person `factors[n]` times larger and farther (the same picture).
fn resize(problem: &Problem<'_>, x: &mut [f64], factors: &[f64]) {
    let layout = &problem.layout;
    for (n, k) in factors.iter().enumerate() {
        x[layout.scale(n)] += scale_variable(*k);
        for i in 0..problem.people[n].frames.len() {
            let o = layout.frame(n, i) + 72;
            for v in &mut x[o..o + 3] {
                *v *= k;
            }
        }
    }
}

/// The floor after a gauge move of `k` (everyone k times larger and farther): k times farther.
fn scale_floor(floor: &mut Option<Plane>, k: f64) {
    if let Some(plane) = floor {
        plane.offset *= k;
    }
}

/// The floor refitted to the planted feet of the bodies as they are now; the old one when the
/// feet no longer determine a plane. With depth its tilt is refitted only with
/// `OptimizeConfig::refit_floor_tilt` (else the old normal is kept and only the height follows the
/// feet); with a known camera height the plane keeps that offset.
fn refit_floor(
    problem: &Problem<'_>,
    x: &[f64],
    old: Option<Plane>,
    config: &OptimizeConfig,
) -> Option<Plane> {
    let gravity = old.map_or(DVec3::Y, |f| -f.normal);
    let people: Vec<Vec<DVec3>> =
        problem.planted_feet(x, gravity, FeetRanges::AsPlaced).into_iter().map(|p| p.feet).collect();
    let all: Vec<DVec3> = people.iter().flatten().copied().collect();
    let normal = match old {
        // Without depth nothing but the image and the priors moves the bodies: their feet may turn it.
        Some(floor) if !config.refit_floor_tilt && problem.obs.depth.is_some() => Some(floor.normal),
        _ => {
            let axes: Vec<DVec3> =
                problem.people.iter().flat_map(|p| p.axis_planes.iter().copied()).collect();
            normal_from_walkers(&people, &axes, FeetFrom::FittedBodies)
        }
    };
    let mut plane = normal.and_then(|n| plane_with_normal(n, &all)).or(old)?;
    if let Some(h) = config.camera_height_m {
        plane.offset = h;
    }
    log::debug!("floor refitted from the bodies: {}", super::floor::CameraPose::from_floor(&plane));
    Some(plane)
}

#[cfg(test)]
mod tests;
