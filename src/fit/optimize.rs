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
//! The bodies are posed over a decimated subset of the model's vertices (`crate::body::decimate`)
//! and rendered with the matching coarse mesh: at the working resolution a person is a few dozen
//! pixels tall, and posing every vertex of the model would be nearly all of the time.

use glam::DVec3;
use rayon::prelude::*;

use super::energy::{self, Weights, depth, softplus};
use super::init::FittedPerson;
use crate::associate::Tracks;
use crate::body::{BodyGradient, BodyModel, BodyParams, JointSet, Vertices};
use crate::filter::{OneEuroParams, one_euro_forward_backward};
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
    /// follow the vertices. Bodies move little per iteration; rasterising is costly.
    pub raster_every: usize,
    /// Frames of one person evaluated together; the unit of parallel work and of memory.
    pub chunk_frames: usize,
    /// Energy II starts at this iteration: the scene cloud is built, contact and slip switch on.
    pub scene_from: usize,
    /// The scene cloud is rebuilt from the current depth ranges every this many iterations.
    pub scene_every: usize,
    /// The temporal term starts here, and its 1€-filtered targets are refreshed every
    /// `temporal_every` iterations after (the reference: 50 and 25).
    pub temporal_from: usize,
    pub temporal_every: usize,
    /// The 1€ filter of the temporal term's targets, on vertex positions in metres (the
    /// reference's: 0.001 Hz, β 0.5, 1 Hz), run forward and backward with a constant step.
    pub temporal_filter: OneEuroParams,
    /// ζ: a body's lowest vertex is in contact when within this of the scene, metres.
    pub contact_zeta_m: f64,
    /// Scene points averaged for the contact target (the reference: 32).
    pub contact_neighbours: usize,
    /// Without depth: a planted foot is in contact with the floor found from the people when
    /// within this of it, metres (wider than ζ: that floor is estimated, not observed).
    pub floor_zeta_m: f64,
    /// Without depth: the camera's height above the floor when the user knows it, metres; it
    /// replaces the stature prior as the scene's gauge.
    pub camera_height_m: Option<f64>,
    /// Softness of the silhouette's edges, pixels² (see `energy::silhouette`).
    pub silhouette_sigma_px2: f64,
    /// Cell side of the coarser mesh the silhouette term draws, metres: its cost grows with the
    /// triangles (about 0.26 µs each per call), and at the working resolution 8 cm still keeps an
    /// IoU of 0.90 with the full body's outline (0.93 at 6 cm for twice the time).
    pub silhouette_cell_m: f64,
    /// The silhouette term reads every this-many-th video frame, with its weight multiplied to
    /// match: it is the costliest term per frame, and what it fixes beyond the depth and joints
    /// terms — size, shape, the limbs' outline — changes slowly over frames (1 = every frame).
    pub silhouette_frame_stride: usize,
    /// People whose mask covers less than this fraction of the grid sit the silhouette term out
    /// (the reference: 0.5 %).
    pub silhouette_min_area: f64,
    /// Cell side of the decimated mesh the fit poses and renders, metres (see
    /// `crate::body::decimate`); 0 poses and renders the model's full mesh.
    pub mesh_cell_m: f64,
    /// Every person starts at this scale, with the baseline's translations multiplied by it
    /// (the same picture, a scene this much larger): a start whose metric scale is wrong, for
    /// robustness experiments (`mocap bench fit --start-scale`). 1 = the baseline's.
    pub start_scale: f64,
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
            chunk_frames: 16,
            scene_from: 30,
            scene_every: 10,
            temporal_from: 50,
            temporal_every: 25,
            temporal_filter: OneEuroParams { min_cutoff_hz: 0.001, beta: 0.5, d_cutoff_hz: 1.0 },
            contact_zeta_m: 0.2,
            contact_neighbours: 32,
            floor_zeta_m: 0.5,
            camera_height_m: None,
            silhouette_sigma_px2: 1.0,
            silhouette_min_area: 0.005,
            silhouette_cell_m: 0.08,
            silhouette_frame_stride: 3,
            mesh_cell_m: crate::body::decimate::DEFAULT_CELL_M,
            start_scale: 1.0,
        }
    }
}

/// What one person brings to the problem.
struct PersonTerms {
    id: usize,
    /// Video frames with a body, and per such frame: the regressor pose, whether it was matched
    /// there (not filled), the keypoints, the eroded mask (depth term) and the whole mask
    /// (silhouette term) on the depth grid.
    frames: Vec<usize>,
    pose_hat: Vec<Vec<f64>>,
    matched: Vec<bool>,
    keypoints: Vec<[[f32; 3]; 17]>,
    masks: Vec<Option<BitMask>>,
    silhouettes: Vec<Option<BitMask>>,
    betas_hat: Vec<f64>,
    /// Per frame: a foot is planted (from the 2D ankles' speed), for the floor without depth.
    planted: Vec<bool>,
    /// The planes through the camera that hold the person's upright 2D axis in planted frames
    /// (`floor::axis_planes`): the image's verticals for the floor's normal.
    axis_planes: Vec<DVec3>,
}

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
    /// Without depth: the floor found from the people's feet at the end, and the camera height
    /// the stature prior implied at the start (to compare with a height the user gave).
    pub people_floor: Option<Plane>,
    pub stature_camera_height_m: Option<f64>,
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

    fn translation(&self, x: &[f64], n: usize, i: usize) -> DVec3 {
        DVec3::from_slice(&x[self.frame(n, i) + 72..self.frame(n, i) + 75])
    }
}

/// Frames posed together while the temporal term's targets are made.
const TEMPORAL_POSE_FRAMES: usize = 64;

/// The vertices the fit poses: the decimated render mesh's, then the keypoint regressor's
/// support that the mesh lacks.
struct PoseSubset {
    ids: Vec<u32>,
    /// Render triangles, indices into `ids`.
    faces: Vec<[u32; 3]>,
    /// Where each of the COCO set's support vertices is in `ids`.
    support: Vec<usize>,
    /// The temporal term's vertices: every `TEMPORAL_STRIDE`-th of the render mesh's, as model
    /// ids and as positions in `ids`.
    temporal_ids: Vec<u32>,
    temporal: Vec<usize>,
    /// The silhouette term's coarser mesh, indices into `ids`, with its edge table.
    outline: energy::silhouette::MeshEdges,
}

/// The temporal term reads every this-many-th vertex of the render mesh (about 200 of 1 600):
/// velocities of neighbouring vertices hardly differ, and the term's own backward pass costs
/// in proportion.
const TEMPORAL_STRIDE: usize = 8;

impl PoseSubset {
    fn new(model: &BodyModel, coco: &JointSet, cell_m: f64, outline_cell_m: f64) -> Self {
        let decimated = |cell: f64| {
            if cell > 0.0 {
                crate::body::decimate::decimate(model, cell)
            } else {
                crate::body::decimate::RenderMesh::full(model)
            }
        };
        let mesh = decimated(cell_m);
        let coarse = decimated(outline_cell_m);
        let render = mesh.vertices.len();
        let mut ids = mesh.vertices;
        let mut position: std::collections::HashMap<u32, usize> =
            ids.iter().enumerate().map(|(i, &v)| (v, i)).collect();
        let mut place = |v: u32| {
            *position.entry(v).or_insert_with(|| {
                ids.push(v);
                ids.len() - 1
            })
        };
        let support = coco.support.iter().map(|&v| place(v)).collect();
        let coarse_index: Vec<u32> = coarse.vertices.iter().map(|&v| place(v) as u32).collect();
        let outline_faces: Vec<[u32; 3]> =
            coarse.faces.iter().map(|f| f.map(|c| coarse_index[c as usize])).collect();
        let outline = energy::silhouette::MeshEdges::new(&outline_faces);
        let temporal: Vec<usize> = (0..render).step_by(TEMPORAL_STRIDE).collect();
        let temporal_ids = temporal.iter().map(|&i| ids[i]).collect();
        Self { ids, faces: mesh.faces, support, temporal_ids, temporal, outline }
    }
}

/// A contiguous run of one person's frames (indices into `PersonTerms::frames`).
#[derive(Debug, Clone, Copy)]
struct Chunk {
    person: usize,
    start: usize,
    end: usize,
}

/// The terms' values summed over what one evaluation covered.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    joints: f64,
    depth: f64,
    silhouette: f64,
    contact: f64,
    slip: f64,
    temporal: f64,
    floor: f64,
}

impl std::ops::AddAssign for Sums {
    fn add_assign(&mut self, o: Self) {
        self.joints += o.joints;
        self.depth += o.depth;
        self.silhouette += o.silhouette;
        self.contact += o.contact;
        self.slip += o.slip;
        self.temporal += o.temporal;
        self.floor += o.floor;
    }
}

/// Seconds of CPU time spent per part of the evaluation, summed over threads and iterations.
#[derive(Debug, Clone, Copy, Default)]
pub struct PartTimes {
    /// LBS forward over the posed subset.
    pub pose: f64,
    pub joints: f64,
    /// Rasterising the bodies into depth fragments (every `raster_every` iterations).
    pub raster: f64,
    pub depth: f64,
    pub silhouette: f64,
    /// Nearest scene points and the contact term.
    pub contact: f64,
    /// Slip and temporal, the terms over consecutive frames.
    pub pairs: f64,
    /// LBS backward.
    pub backward: f64,
    /// Scene cloud rebuilds and temporal target refreshes (wall time).
    pub scene: f64,
    pub targets: f64,
}

impl std::ops::AddAssign for PartTimes {
    fn add_assign(&mut self, o: Self) {
        self.pose += o.pose;
        self.joints += o.joints;
        self.raster += o.raster;
        self.depth += o.depth;
        self.silhouette += o.silhouette;
        self.contact += o.contact;
        self.pairs += o.pairs;
        self.backward += o.backward;
        self.scene += o.scene;
        self.targets += o.targets;
    }
}

impl PartTimes {
    /// (name, seconds) pairs, for result.json's timings.
    pub fn named(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("pose_cpu_s", self.pose),
            ("joints_cpu_s", self.joints),
            ("raster_cpu_s", self.raster),
            ("depth_cpu_s", self.depth),
            ("silhouette_cpu_s", self.silhouette),
            ("contact_cpu_s", self.contact),
            ("pairs_cpu_s", self.pairs),
            ("backward_cpu_s", self.backward),
            ("scene_s", self.scene),
            ("targets_s", self.targets),
        ]
    }
}

/// One chunk's contribution: the values, each posed body's gradient (by frame index, the frame
/// before the chunk included when it was posed), the depth-range gradient per video frame, and
/// freshly rasterised fragments.
struct ChunkResult {
    sums: Sums,
    times: PartTimes,
    bodies: Vec<(usize, BodyGradient)>,
    range: Vec<(usize, depth::RangeGradient)>,
    fragments: Vec<(usize, Vec<depth::Fragment>)>,
}

/// Called after every iteration with its index and each term's value.
pub type Progress<'a> = &'a (dyn Fn(usize, &[(&'static str, f64)]) + Sync);

use super::floor::{Gauge, SizedPerson, normal_from_walkers, plane_with_normal, size_from_floor};
use super::scene::{Background, Plane, SceneCloud, SceneConfig};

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
    progress: Option<Progress<'_>>,
) -> Result<Solution, crate::body::BodyError> {
    // 32 vertices per keypoint move no keypoint of the open body by more than 5 mm (see
    // tests/body_joints.rs) and pose 500 vertices instead of its regressor's 8 000.
    let coco = JointSet::coco17(model)?.sparsified(32);
    let grid = obs.depth.as_ref().map(|d| (d.dim().2, d.dim().1)).filter(|&(w, h)| w > 0 && h > 0);
    let k_grid = grid
        .map(|(w, h)| k.scaled(w as f64 / f64::from(obs.meta.width), h as f64 / f64::from(obs.meta.height)));
    let people: Vec<PersonTerms> =
        start.iter().map(|(n, fitted)| person_terms(obs, tracks, *n, fitted, grid, config)).collect();
    let layout = Layout::new(&people, model.num_betas(), obs.meta.num_frames);
    let subset = PoseSubset::new(model, &coco, config.mesh_cell_m, config.silhouette_cell_m);
    // Which pixels are background in which frame does not change during the fit; only the depth
    // ranges that turn disparity into depth do.
    let scene_config = SceneConfig { k_nearest: config.contact_neighbours, ..SceneConfig::default() };
    let background = Background::from_observations(obs, &scene_config);
    let mut frame_people = vec![Vec::new(); obs.meta.num_frames];
    for (n, p) in people.iter().enumerate() {
        for (i, &t) in p.frames.iter().enumerate() {
            frame_people[t].push((n, i));
        }
    }
    let chunk = config.chunk_frames.max(1);
    let chunks: Vec<Chunk> = people
        .iter()
        .enumerate()
        .flat_map(|(n, p)| {
            (0..p.frames.len()).step_by(chunk).map(move |s| Chunk {
                person: n,
                start: s,
                end: (s + chunk).min(p.frames.len()),
            })
        })
        .collect();

    // The start: the baseline's values; the depth range as the reference starts it.
    let mut x = vec![0.0; layout.len];
    for (n, (_, fitted)) in start.iter().enumerate() {
        x[layout.betas(n)].copy_from_slice(&fitted.betas);
        let k = config.start_scale;
        x[layout.scale(n)] = k.ln() / 1.1f64.ln();
        for (i, f) in fitted.frames.iter().enumerate() {
            let o = layout.frame(n, i);
            x[o..o + 72].copy_from_slice(&f.pose);
            x[o + 72..o + 75].copy_from_slice(&(f.transl * k).to_array());
        }
    }
    for t in 0..obs.meta.num_frames {
        let far = start
            .iter()
            .filter_map(|(_, p)| {
                p.frames.iter().find(|f| f.index == t).map(|f| f.transl.z * config.start_scale)
            })
            .fold(2.0f64, f64::max);
        x[layout.range + 2 * t] = 1.0;
        x[layout.range + 2 * t + 1] = 2.0 * far;
    }

    let problem = Problem {
        layout: &layout,
        people: &people,
        frame_people: &frame_people,
        subset: &subset,
        chunks: &chunks,
        background: background.as_ref(),
        scene_config: &scene_config,
        obs,
        model,
        coco: &coco,
        k,
        k_grid,
        grid,
        use_betas,
        config,
    };
    let mut times = PartTimes::default();
    // Without depth the floor comes from the people (`fit::floor`): found with everyone's size
    // at the start, then refitted as the bodies move.
    let floor_wanted = obs.depth.is_none() && (config.weights.floor > 0.0 || config.weights.stature > 0.0);
    let gauge = config.camera_height_m.map_or(Gauge::Stature, Gauge::CameraHeight);
    let mut people_floor: Option<Plane> = None;
    if floor_wanted {
        let clock = std::time::Instant::now();
        match size_from_floor(&problem.planted_feet(&x, DVec3::Y), gauge) {
            Some(sizing) => {
                for (n, k) in sizing.factors.iter().enumerate() {
                    x[layout.scale(n)] += k.ln() / 1.1f64.ln();
                    for i in 0..people[n].frames.len() {
                        let o = layout.frame(n, i) + 72;
                        for v in &mut x[o..o + 3] {
                            *v *= k;
                        }
                    }
                }
                people_floor = Some(sizing.floor);
            }
            None => log::warn!(
                "too few planted feet to find a floor (nobody walks, or the feet do not lie on one plane): \
                 the fit runs without a floor, everyone at the body model's mean size"
            ),
        }
        times.scene += clock.elapsed().as_secs_f64();
    }
    let mut square = vec![0.0; layout.len];
    let mut velocity = vec![0.0; layout.len];
    let mut learning_rate = config.learning_rate;
    let mut history = Vec::with_capacity(config.iterations);
    let mut fragments: Vec<Option<Vec<depth::Fragment>>> = Vec::new();
    let mut scene: Option<SceneCloud> = None;
    let mut targets: Option<Vec<Vec<f32>>> = None;
    let energy_two = config.weights.contact > 0.0 || config.weights.slip > 0.0;
    let started = std::time::Instant::now();
    for iteration in 0..config.iterations {
        if people_floor.is_some()
            && iteration > config.scene_from
            && (iteration - config.scene_from).is_multiple_of(config.scene_every.max(1))
        {
            let clock = std::time::Instant::now();
            people_floor = refit_floor(&problem, &x, people_floor, config.camera_height_m);
            times.scene += clock.elapsed().as_secs_f64();
        }
        if energy_two
            && iteration >= config.scene_from
            && (iteration - config.scene_from).is_multiple_of(config.scene_every.max(1))
        {
            let clock = std::time::Instant::now();
            scene = problem.scene(&x);
            times.scene += clock.elapsed().as_secs_f64();
        }
        if config.weights.temporal > 0.0
            && iteration >= config.temporal_from
            && (iteration - config.temporal_from).is_multiple_of(config.temporal_every.max(1))
        {
            let clock = std::time::Instant::now();
            targets = Some(problem.temporal_targets(&x));
            times.targets += clock.elapsed().as_secs_f64();
        }
        let refresh = iteration.is_multiple_of(config.raster_every.max(1));
        let floor_now = people_floor.filter(|_| iteration >= config.scene_from);
        let state =
            IterationState { scene: scene.as_ref(), floor: floor_now.as_ref(), targets: targets.as_deref() };
        let (grad, terms) = evaluate(&problem, &state, &x, &mut fragments, refresh, &mut times);
        history.push(terms.iter().map(|t| t.1).collect());
        if let Some(report) = progress {
            report(iteration, &terms);
        }
        // RMSprop with momentum (PyTorch's formulation).
        for i in 0..layout.len {
            square[i] = config.alpha * square[i] + (1.0 - config.alpha) * grad[i] * grad[i];
            velocity[i] = config.momentum * velocity[i] + grad[i] / (square[i].sqrt() + 1e-8);
            x[i] -= learning_rate * velocity[i];
        }
        learning_rate *= config.decay;
    }
    let seconds = started.elapsed().as_secs_f64();
    let state =
        IterationState { scene: scene.as_ref(), floor: people_floor.as_ref(), targets: targets.as_deref() };
    let (_, last) = evaluate(&problem, &state, &x, &mut fragments, true, &mut PartTimes::default());
    // The scene under the final depth ranges (built even when energy II is off: it is an output).
    let scene = problem.scene(&x);

    let solved: Vec<SolvedPerson> = people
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
            transl: (0..p.frames.len()).map(|i| layout.translation(&x, n, i)).collect(),
        })
        .collect();
    let z_range = (0..obs.meta.num_frames).map(|t| range_of(&x, &layout, t).0).collect();
    // The camera height adults of average stature would give, with the people as fitted.
    let heights: Vec<f64> = solved.iter().map(|p| p.scale * model.height_m(&p.betas)).collect();
    let stature_camera_height_m = people_floor
        .zip(super::floor::adult_mean_height(&heights))
        .map(|(floor, mean)| floor.offset * super::floor::ADULT_STATURE_M / mean);
    Ok(Solution {
        people: solved,
        z_range,
        energy: last,
        history,
        scene,
        people_floor,
        stature_camera_height_m,
        times,
        seconds,
    })
}

/// A row-major mask on the depth grid, one bit per pixel of the box around its set pixels:
/// every person-frame keeps two for the whole fit, and a person covers a small part of the
/// picture (about 200 bytes each for a child on 160 × 90, instead of 14 400 as `Vec<bool>`).
#[derive(Debug, Clone)]
struct BitMask {
    /// The grid's width and pixel count.
    width: usize,
    len: usize,
    /// The box: first column and row, columns and rows (0 × 0 when nothing is set).
    x0: usize,
    y0: usize,
    columns: usize,
    rows: usize,
    /// Row-major bits of the box.
    words: Vec<u64>,
}

impl BitMask {
    /// `pixels`: row-major, `width` columns.
    fn from_bools(pixels: &[bool], width: usize) -> Self {
        let set = || pixels.iter().enumerate().filter(|(_, p)| **p).map(|(i, _)| (i % width, i / width));
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        for (x, y) in set() {
            (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x + 1), y1.max(y + 1));
        }
        if x1 == 0 {
            (x0, y0) = (0, 0); // nothing set: an empty box
        }
        let (columns, rows) = (x1 - x0, y1 - y0);
        let mut words = vec![0u64; (columns * rows).div_ceil(64)];
        for (x, y) in set() {
            let i = (y - y0) * columns + (x - x0);
            words[i / 64] |= 1 << (i % 64);
        }
        Self { width, len: pixels.len(), x0, y0, columns, rows, words }
    }

    fn count(&self) -> usize {
        self.words.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Sets every pixel of this mask in `out` (row-major, the grid's size).
    fn paint_into(&self, out: &mut [bool]) {
        for r in 0..self.rows {
            for c in 0..self.columns {
                let i = r * self.columns + c;
                if self.words[i / 64] >> (i % 64) & 1 == 1 {
                    out[(self.y0 + r) * self.width + self.x0 + c] = true;
                }
            }
        }
    }

    fn to_bools(&self) -> Vec<bool> {
        let mut out = vec![false; self.len];
        self.paint_into(&mut out);
        out
    }
}

/// Nearest-neighbour resampling of a mask onto the depth grid (pixel centres).
fn resample(mask: &image::GrayImage, (w, h): (usize, usize)) -> Vec<bool> {
    let (mw, mh) = mask.dimensions();
    (0..w * h)
        .map(|i| {
            let (c, r) = (i % w, i / w);
            let mc = (((c as f64 + 0.5) * f64::from(mw) / w as f64) as u32).min(mw - 1);
            let mr = (((r as f64 + 0.5) * f64::from(mh) / h as f64) as u32).min(mh - 1);
            mask.get_pixel(mc, mr).0[0] > 0
        })
        .collect()
}

fn person_terms(
    obs: &Observations,
    tracks: &Tracks,
    n: usize,
    fitted: &FittedPerson,
    grid: Option<(usize, usize)>,
    config: &OptimizeConfig,
) -> PersonTerms {
    let erode_px = config.mask_erode_px;
    let person = &tracks.people[n];
    let frames: Vec<usize> = fitted.frames.iter().map(|f| f.index).collect();
    let mask_at = |t: usize, erode: i32| {
        let grid = grid?;
        let frame = &person.frames[t];
        if !frame.valid || frame.instances.is_empty() {
            return None;
        }
        Some(BitMask::from_bools(&resample(&tracks.person_mask(obs, n, t, erode)?, grid), grid.0))
    };
    PersonTerms {
        id: person.id,
        pose_hat: fitted.frames.iter().map(|f| f.pose.clone()).collect(),
        matched: frames.iter().map(|&t| person.frames[t].valid && !person.frames[t].body_filled).collect(),
        keypoints: frames
            .iter()
            .map(|&t| if person.frames[t].valid { person.frames[t].keypoints } else { [[0.0; 3]; 17] })
            .collect(),
        masks: frames.iter().map(|&t| mask_at(t, erode_px)).collect(),
        silhouettes: frames.iter().map(|&t| mask_at(t, 0)).collect(),
        betas_hat: fitted.betas.clone(),
        planted: Vec::new(),
        axis_planes: Vec::new(),
        frames,
    }
    .with_planted(obs.meta.fps, &super::camera(obs), config.min_confidence)
}

impl PersonTerms {
    fn with_planted(mut self, fps: f64, k: &Intrinsics, min_confidence: f32) -> Self {
        self.planted = super::floor::planted_frames(&self.keypoints, &self.frames, fps, min_confidence);
        self.axis_planes = super::floor::axis_planes(&self.keypoints, &self.planted, k, min_confidence);
        self
    }
}

/// The floor refitted to the planted feet of the bodies as they are now; the old one when the
/// feet no longer determine a plane. With a known camera height the plane keeps that offset.
fn refit_floor(
    problem: &Problem<'_>,
    x: &[f64],
    old: Option<Plane>,
    camera_height_m: Option<f64>,
) -> Option<Plane> {
    let gravity = old.map_or(DVec3::Y, |f| -f.normal);
    let people: Vec<Vec<DVec3>> = problem.planted_feet(x, gravity).into_iter().map(|p| p.feet).collect();
    let all: Vec<DVec3> = people.iter().flatten().copied().collect();
    let axes: Vec<DVec3> = problem.people.iter().flat_map(|p| p.axis_planes.iter().copied()).collect();
    let refitted = normal_from_walkers(&people, &axes).and_then(|n| plane_with_normal(n, &all));
    let mut plane = refitted.or(old)?;
    if let Some(h) = camera_height_m {
        plane.offset = h;
    }
    Some(plane)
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
    /// Per video frame, the (person, frame index) pairs present.
    frame_people: &'a [Vec<(usize, usize)>],
    subset: &'a PoseSubset,
    chunks: &'a [Chunk],
    background: Option<&'a Background>,
    scene_config: &'a SceneConfig,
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

/// What changes from iteration to iteration besides the state: the scene (energy II) and the
/// temporal term's target velocities (per person, [frames][subset][3]; zero where a frame has
/// no predecessor).
struct IterationState<'a> {
    scene: Option<&'a SceneCloud>,
    /// Without depth: the floor found from the people (energy II's counterpart of the scene).
    floor: Option<&'a Plane>,
    targets: Option<&'a [Vec<f32>]>,
}

impl Problem<'_> {
    fn params<'x>(&self, x: &'x [f64], n: usize, i: usize) -> BodyParams<'x> {
        let o = self.layout.frame(n, i);
        BodyParams {
            betas: &x[self.layout.betas(n)],
            pose: &x[o..o + 72],
            scale: 1.1f64.powf(x[self.layout.scale(n)]),
            transl: DVec3::from_slice(&x[o + 72..o + 75]),
        }
    }

    /// Per person, the lowest vertex (along `gravity`) of their body in every planted frame, and
    /// their height (metres, at their current shape and scale).
    fn planted_feet(&self, x: &[f64], gravity: DVec3) -> Vec<SizedPerson> {
        let vertices = Vertices::Subset(&self.subset.ids);
        self.people
            .par_iter()
            .enumerate()
            .map(|(n, p)| {
                let feet = (0..p.frames.len())
                    .filter(|&i| p.planted[i])
                    .filter_map(|i| {
                        let body = self.model.forward(&self.params(x, n, i), vertices);
                        energy::contact::lowest(&body.vertices, gravity).map(|low| body.vertices[low])
                    })
                    .collect();
                let scale = 1.1f64.powf(x[self.layout.scale(n)]);
                SizedPerson {
                    feet,
                    height_m: scale * self.model.height_m(&x[self.layout.betas(n)]),
                    axes: p.axis_planes.clone(),
                }
            })
            .collect()
    }

    /// The scene cloud under the current depth ranges.
    fn scene(&self, x: &[f64]) -> Option<SceneCloud> {
        let ranges: Vec<(f64, f64)> =
            (0..self.obs.meta.num_frames).map(|t| range_of(x, self.layout, t).0).collect();
        Some(SceneCloud::from_background(self.background?, &ranges, &self.k_grid?, self.scene_config))
    }

    /// The temporal term's targets: each person's posed subset over their frames, 1€-filtered
    /// per coordinate (forward and backward, constant step), differenced between consecutive frames.
    fn temporal_targets(&self, x: &[f64]) -> Vec<Vec<f32>> {
        let count = self.subset.temporal.len();
        let channels = count * 3;
        let dt = 1.0 / self.obs.meta.fps;
        self.people
            .iter()
            .enumerate()
            .map(|(n, p)| {
                let frames = p.frames.len();
                // The vertex positions, [channel][frame] (channel = vertex · 3 + axis), posed a
                // few frames at a time: a posed body is far larger than the few vertices kept.
                let mut positions = vec![0.0f32; channels * frames];
                for first in (0..frames).step_by(TEMPORAL_POSE_FRAMES) {
                    let last = (first + TEMPORAL_POSE_FRAMES).min(frames);
                    let params: Vec<BodyParams<'_>> = (first..last).map(|i| self.params(x, n, i)).collect();
                    let posed =
                        self.model.forward_batch(&params, Vertices::Subset(&self.subset.temporal_ids));
                    for (i, body) in (first..last).zip(&posed) {
                        for (v, p) in body.vertices.iter().enumerate() {
                            for a in 0..3 {
                                positions[(v * 3 + a) * frames + i] = p[a] as f32;
                            }
                        }
                    }
                }
                // Runs of consecutive video frames are filtered apart: a gap is not a step.
                let mut runs = Vec::new();
                let mut run_start = 0;
                for i in 1..=frames {
                    if i == frames || p.frames[i] != p.frames[i - 1] + 1 {
                        runs.push(run_start..i);
                        run_start = i;
                    }
                }
                // Each channel in place: filtered forward-backward, then its steps between
                // consecutive frames (0 at a run's first frame).
                positions.par_chunks_mut(frames.max(1)).for_each(|channel| {
                    for run in &runs {
                        let samples: Vec<f64> = channel[run.clone()].iter().map(|&v| f64::from(v)).collect();
                        let filtered =
                            one_euro_forward_backward(&samples, None, dt, self.config.temporal_filter);
                        channel[run.start] = 0.0;
                        for (k, w) in filtered.windows(2).enumerate() {
                            channel[run.start + k + 1] = (w[1] - w[0]) as f32;
                        }
                    }
                });
                // The targets are [frame][vertex][axis].
                let mut targets = vec![0.0f32; frames * channels];
                for (channel, steps) in positions.chunks(frames.max(1)).enumerate() {
                    for (i, step) in steps.iter().enumerate() {
                        targets[i * channels + channel] = *step;
                    }
                }
                targets
            })
            .collect()
    }

    /// Row-major mask of the pixels covered by the observed masks of the people nearer to the
    /// camera than person `n` in its frame `i` (by current translation depth).
    fn nearer_masks(&self, x: &[f64], n: usize, i: usize, len: usize) -> Vec<bool> {
        let t = self.people[n].frames[i];
        let z = self.layout.translation(x, n, i).z;
        let mut excluded = vec![false; len];
        for &(m, j) in &self.frame_people[t] {
            if m == n || self.layout.translation(x, m, j).z >= z {
                continue;
            }
            if let Some(mask) = &self.people[m].silhouettes[j] {
                mask.paint_into(&mut excluded);
            }
        }
        excluded
    }

    /// Poses, scores and differentiates one chunk of one person's frames.
    fn evaluate_chunk(
        &self,
        state: &IterationState<'_>,
        x: &[f64],
        chunk: Chunk,
        kept: &[Option<Vec<depth::Fragment>>],
        refresh: bool,
    ) -> ChunkResult {
        let Problem { people, subset, obs, model, coco, k, k_grid, grid, config, .. } = *self;
        let w = config.weights;
        let p = &people[chunk.person];
        let n = chunk.person;
        // The frame before the chunk is posed again when a pair term needs it.
        let grounded = state.scene.is_some() || state.floor.is_some();
        let pairs_active = (grounded && w.slip > 0.0) || (state.targets.is_some() && w.temporal > 0.0);
        let first =
            if pairs_active && chunk.start > 0 && p.frames[chunk.start] == p.frames[chunk.start - 1] + 1 {
                chunk.start - 1
            } else {
                chunk.start
            };
        let indices: Vec<usize> = (first..chunk.end).collect();
        let params: Vec<BodyParams<'_>> = indices.iter().map(|&i| self.params(x, n, i)).collect();
        let vertices = Vertices::Subset(&subset.ids);
        let mut times = PartTimes::default();
        let mut clock = std::time::Instant::now();
        // Adds the time since the last lap to `slot`.
        let mut lap = |slot: &mut f64| {
            let now = std::time::Instant::now();
            *slot += (now - clock).as_secs_f64();
            clock = now;
        };
        let posed: Vec<crate::body::PosedBody> = params.iter().map(|q| model.forward(q, vertices)).collect();
        lap(&mut times.pose);
        let mut d_vertices: Vec<Vec<DVec3>> =
            posed.iter().map(|b| vec![DVec3::ZERO; b.vertices.len()]).collect();
        let mut d_joints: Vec<Vec<DVec3>> = posed.iter().map(|b| vec![DVec3::ZERO; b.joints.len()]).collect();
        let mut sums = Sums::default();
        let mut range = Vec::new();
        let mut fresh = Vec::new();
        let gravity = match (state.scene, state.floor) {
            (Some(scene), _) => scene.gravity(),
            (None, Some(floor)) => -floor.normal,
            (None, None) => DVec3::Y,
        };
        // Per posed body: its lowest vertex, when in contact with the scene.
        let mut contact: Vec<Option<usize>> = vec![None; posed.len()];

        for (b, &i) in indices.iter().enumerate() {
            if i < chunk.start {
                continue;
            }
            let t = p.frames[i];
            let body = &posed[b];
            // E_joints.
            let support: Vec<DVec3> = subset.support.iter().map(|&s| body.vertices[s]).collect();
            let points = coco.evaluate(&body.joints, &support);
            let mut d_points = vec![DVec3::ZERO; points.len()];
            sums.joints += energy::joints::energy(
                &points,
                &p.keypoints[i],
                config.min_confidence,
                k,
                w.joints,
                &mut d_points,
            );
            let mut d_support = vec![DVec3::ZERO; support.len()];
            coco.backward(&d_points, &mut d_joints[b], &mut d_support);
            for (&s, d) in subset.support.iter().zip(&d_support) {
                d_vertices[b][s] += *d;
            }

            lap(&mut times.joints);

            // E_depth and E_silhouette, on the depth grid.
            if let (Some(kg), Some((gw, gh)), Some(disparity)) = (k_grid, grid, obs.depth.as_ref()) {
                if let (Some(mask), true) = (&p.masks[i], w.depth > 0.0) {
                    let task = self.task_index(n, i);
                    let frags = match (&kept[i - chunk.start], refresh) {
                        (Some(f), false) => f,
                        _ => {
                            fresh.push((
                                task,
                                depth::fragments(
                                    &body.vertices,
                                    &subset.faces,
                                    &kg,
                                    gw,
                                    gh,
                                    &mask.to_bools(),
                                ),
                            ));
                            lap(&mut times.raster);
                            &fresh.last().expect("just pushed").1
                        }
                    };
                    let values = disparity.sample(t, frags.iter().map(|f| f.pixel as usize));
                    let ((zn, zf), _) = range_of(x, self.layout, t);
                    let mut d_range = depth::RangeGradient::default();
                    sums.depth += depth::energy(
                        frags,
                        &body.vertices,
                        &subset.faces,
                        &values,
                        zn,
                        zf,
                        w.depth,
                        &mut d_vertices[b],
                        &mut d_range,
                    );
                    range.push((t, d_range));
                    lap(&mut times.depth);
                }
                let stride = config.silhouette_frame_stride.max(1);
                if let (Some(target), true) =
                    (&p.silhouettes[i], w.silhouette > 0.0 && t.is_multiple_of(stride))
                    && target.count() as f64 >= config.silhouette_min_area * (gw * gh) as f64
                {
                    let excluded = self.nearer_masks(x, n, i, gw * gh);
                    let normaliser = excluded.iter().filter(|&&e| !e).count() as f64 + 1.0;
                    sums.silhouette += energy::silhouette::energy(
                        &body.vertices,
                        &subset.outline,
                        &kg,
                        gw,
                        gh,
                        &target.to_bools(),
                        &excluded,
                        normaliser,
                        config.silhouette_sigma_px2,
                        w.silhouette * stride as f64,
                        &mut d_vertices[b],
                    );
                }
            }

            lap(&mut times.silhouette);

            // E_contact.
            if let (Some(scene), Some(low)) = (state.scene, energy::contact::lowest(&body.vertices, gravity))
                && let Some((target, _)) = scene.nearest_mean(body.vertices[low], config.contact_neighbours)
            {
                if (body.vertices[low] - target).length() < config.contact_zeta_m {
                    contact[b] = Some(low);
                }
                if w.contact > 0.0 {
                    let mut d = DVec3::ZERO;
                    sums.contact += energy::contact::energy(
                        body.vertices[low],
                        target,
                        gravity,
                        config.contact_zeta_m,
                        w.contact,
                        &mut d,
                    );
                    d_vertices[b][low] += d;
                }
            }
            // E_floor: the same against the people's floor when there is no scene.
            if let (None, Some(floor), Some(low)) =
                (state.scene, state.floor, energy::contact::lowest(&body.vertices, gravity))
                && w.floor > 0.0
            {
                let mut d = DVec3::ZERO;
                let (e, in_contact) = energy::floor::energy(
                    body.vertices[low],
                    floor,
                    p.planted[i],
                    config.floor_zeta_m,
                    w.floor,
                    &mut d,
                );
                sums.floor += e;
                d_vertices[b][low] += d;
                if in_contact {
                    contact[b] = Some(low);
                }
            }
            lap(&mut times.contact);
        }

        // The pair terms, over consecutive video frames (b − 1, b). The temporal term's gradient
        // goes through a backward pass of its own, of which only the pose part is kept: a
        // person's size and shape are constant over time, so velocities say nothing about them,
        // and with the targets held between refreshes the term would pin them (measured on the
        // family scene: the child stayed 28 % too tall instead of 7 %); the translations'
        // smoothness is E_speed's and E_slip's.
        let mut d_temporal: Vec<Vec<DVec3>> = vec![vec![DVec3::ZERO; subset.temporal.len()]; posed.len()];
        for b in 1..posed.len() {
            let (i, before) = (indices[b], indices[b - 1]);
            if p.frames[i] != p.frames[before] + 1 {
                continue;
            }
            let (head, tail) = d_vertices.split_at_mut(b);
            let (d_before, d_now) = (&mut head[b - 1], &mut tail[0]);
            if let (Some(low), true) = (contact[b], w.slip > 0.0) {
                sums.slip += energy::slip::energy(
                    posed[b].vertices[low],
                    posed[b - 1].vertices[low],
                    w.slip,
                    &mut d_now[low],
                    &mut d_before[low],
                );
            }
            if let (Some(targets), true) = (state.targets, w.temporal > 0.0) {
                let floats = subset.temporal.len() * 3;
                let pick = |b: usize| -> Vec<DVec3> {
                    subset.temporal.iter().map(|&v| posed[b].vertices[v]).collect()
                };
                let (head, tail) = d_temporal.split_at_mut(b);
                sums.temporal += energy::temporal::energy(
                    &pick(b),
                    &pick(b - 1),
                    &targets[n][i * floats..(i + 1) * floats],
                    w.temporal,
                    &mut tail[0],
                    &mut head[b - 1],
                );
            }
        }

        lap(&mut times.pairs);
        let temporal_vertices = Vertices::Subset(&subset.temporal_ids);
        let bodies = indices
            .iter()
            .zip(&params)
            .zip(d_vertices.iter().zip(&d_joints))
            .zip(&d_temporal)
            .map(|(((&i, q), (dv, dj)), dt)| {
                let mut g = model.backward(q, vertices, dv, dj);
                if state.targets.is_some() && w.temporal > 0.0 {
                    let pose_only = model.backward(q, temporal_vertices, dt, &[]);
                    for (a, d) in g.pose.iter_mut().zip(&pose_only.pose) {
                        *a += d;
                    }
                }
                (i, g)
            })
            .collect();
        lap(&mut times.backward);
        ChunkResult { sums, times, bodies, range, fragments: fresh }
    }

    /// The index of person-frame (n, i) among all person-frames (person-major).
    fn task_index(&self, n: usize, i: usize) -> usize {
        self.people[..n].iter().map(|p| p.frames.len()).sum::<usize>() + i
    }
}

/// The energy's terms at `x` and its gradient. Fragments are re-rasterised when `refresh` (or on
/// the first call) and kept in `fragment_cache` otherwise.
fn evaluate(
    problem: &Problem<'_>,
    state: &IterationState<'_>,
    x: &[f64],
    fragment_cache: &mut Vec<Option<Vec<depth::Fragment>>>,
    refresh: bool,
    times: &mut PartTimes,
) -> (Vec<f64>, Vec<(&'static str, f64)>) {
    let Problem { layout, people, obs, use_betas, config, .. } = *problem;
    let w = config.weights;
    let tasks: usize = people.iter().map(|p| p.frames.len()).sum();
    let refresh = refresh || fragment_cache.len() != tasks;
    if fragment_cache.len() != tasks {
        *fragment_cache = vec![None; tasks];
    }
    let cache: &[Option<Vec<depth::Fragment>>] = fragment_cache;
    let results: Vec<ChunkResult> = problem
        .chunks
        .par_iter()
        .map(|&chunk| {
            let from = problem.task_index(chunk.person, chunk.start);
            let to = from + chunk.end - chunk.start;
            problem.evaluate_chunk(state, x, chunk, &cache[from..to], refresh)
        })
        .collect();

    // Summed in chunk order, so the result does not depend on the thread count.
    let mut grad = vec![0.0; layout.len];
    let mut range_grad = vec![(0.0, 0.0); obs.meta.num_frames];
    let mut sums = Sums::default();
    for (chunk, r) in problem.chunks.iter().zip(results) {
        let n = chunk.person;
        sums += r.sums;
        *times += r.times;
        let s = 1.1f64.powf(x[layout.scale(n)]);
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
            grad[layout.scale(n)] += g.scale * s * 1.1f64.ln();
        }
        for (t, d) in r.range {
            range_grad[t].0 += d.z_near;
            range_grad[t].1 += d.z_far;
        }
        for (task, f) in r.fragments {
            fragment_cache[task] = Some(f);
        }
    }
    let ranges: Vec<(f64, f64)> = (0..obs.meta.num_frames).map(|t| range_of(x, layout, t).0).collect();
    let e_range =
        if obs.depth.is_some() { energy::range::energy(&ranges, w.range, &mut range_grad) } else { 0.0 };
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
            // The regressor's β is in another shape space: a N(0, I) prior instead, weighted by the
            // frames as the L1 term is.
            let weight = w.smpl * p.frames.len() as f64;
            for j in b {
                e_smpl += 0.5 * weight * x[j] * x[j];
                grad[j] += weight * x[j];
            }
        }
        let transl: Vec<DVec3> = (0..p.frames.len()).map(|i| layout.translation(x, n, i)).collect();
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
    // E_stature: the gauge without depth (a scene with depth takes its size from the depth).
    let e_stature = if obs.depth.is_none() && w.stature > 0.0 && problem.config.camera_height_m.is_none() {
        let model = problem.model;
        let shapes: Vec<(f64, Vec<f64>)> =
            (0..people.len()).map(|n| model.height_with_gradient(&x[layout.betas(n)])).collect();
        let scales: Vec<f64> = (0..people.len()).map(|n| 1.1f64.powf(x[layout.scale(n)])).collect();
        let heights: Vec<f64> = shapes.iter().zip(&scales).map(|((h, _), s)| h * s).collect();
        let person_frames: usize = people.iter().map(|p| p.frames.len()).sum();
        let mut d_heights = vec![0.0; heights.len()];
        let e = energy::stature::energy(&heights, w.stature * person_frames as f64, &mut d_heights);
        for (n, ((_, d_shape), d)) in shapes.iter().zip(&d_heights).enumerate() {
            // h = s·H(β), s = 1.1^x.
            grad[layout.scale(n)] += d * heights[n] * 1.1f64.ln();
            for (g, dh) in grad[layout.betas(n)].iter_mut().zip(d_shape) {
                *g += d * scales[n] * dh;
            }
        }
        e
    } else {
        0.0
    };
    let terms = vec![
        ("joints", sums.joints),
        ("depth", sums.depth),
        ("silhouette", sums.silhouette),
        ("smpl", e_smpl),
        ("scale", e_scale),
        ("speed", e_speed),
        ("contact", sums.contact),
        ("slip", sums.slip),
        ("temporal", sums.temporal),
        ("range", e_range),
        ("floor", sums.floor),
        ("stature", e_stature),
    ];
    (grad, terms)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bit_masks_keep_every_pixel() {
        // 13 × 10 grids: a scattered mask, a small blob (its box only is stored), nothing.
        let a: Vec<bool> = (0..130).map(|i| i % 3 == 0 || i == 129).collect();
        let b: Vec<bool> =
            (0..130).map(|i| (3..6).contains(&(i % 13)) && (4..9).contains(&(i / 13))).collect();
        for mask in [&a, &b, &vec![false; 130]] {
            let m = BitMask::from_bools(mask, 13);
            assert_eq!(&m.to_bools(), mask);
            assert_eq!(m.count(), mask.iter().filter(|&&p| p).count());
        }
        assert_eq!(BitMask::from_bools(&b, 13).words.len(), 1, "3 × 5 box: one word");
        let mut union = BitMask::from_bools(&a, 13).to_bools();
        BitMask::from_bools(&b, 13).paint_into(&mut union);
        let expected: Vec<bool> = a.iter().zip(&b).map(|(x, y)| *x || *y).collect();
        assert_eq!(union, expected);
    }
}
