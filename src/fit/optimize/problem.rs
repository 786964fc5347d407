//! What every evaluation of the energy reads, fixed for the whole optimisation, and what changes
//! from one iteration to the next besides the state vector.

use glam::DVec3;
use rayon::prelude::*;

use super::OptimizeConfig;
use super::layout::{Layout, scale, scale_variable};
use super::people::PersonData;
use super::subset::PoseSubset;
use crate::associate::Tracks;
use crate::body::{BodyModel, BodyParams, JointSet, Vertices};
use crate::filter::one_euro_forward_backward;
use crate::fit::energy;
use crate::fit::floor::SizedPerson;
use crate::fit::init::FittedPerson;
use crate::fit::scene::{Background, Plane, SceneCloud, SceneConfig};
use crate::gpu::{GroundTerms, JointsTerm, LowestVertex, Skinning, TemporalTerm};
use crate::observe::Observations;
use crate::video::Intrinsics;

/// Frames posed together while the temporal term's targets are made.
const TEMPORAL_POSE_FRAMES: usize = 64;

/// A contiguous run of one person's frames (indices into `PersonData::frames`): the unit of
/// parallel work and of memory.
#[derive(Debug, Clone, Copy)]
pub struct Chunk {
    pub person: usize,
    pub start: usize,
    pub end: usize,
}

/// Where [`Problem::planted_feet`] reads each foot's range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FeetRanges {
    /// Where the body is now.
    AsPlaced,
    /// At the person's range smoothed over time (`fit::range_smoothing`).
    Smoothed,
}

pub struct Problem<'a> {
    pub layout: Layout,
    pub people: Vec<PersonData>,
    /// Per video frame, the (person, frame index) pairs present.
    pub frame_people: Vec<Vec<(usize, usize)>>,
    pub subset: PoseSubset,
    pub chunks: Vec<Chunk>,
    pub background: Option<Background>,
    pub scene_config: SceneConfig,
    pub obs: &'a Observations,
    pub model: &'a BodyModel,
    /// The COCO-17 keypoint regressor, sparsified.
    pub coco: JointSet,
    /// The camera, at the video's resolution, and the video's size in pixels.
    pub k: &'a Intrinsics,
    pub image_size: (f64, f64),
    /// The working grid of the image terms (the depth map's, else the masks'): its intrinsics
    /// and (columns, rows).
    pub k_grid: Option<Intrinsics>,
    pub grid: Option<(usize, usize)>,
    /// The regressor's β are in the body model's shape space (else a N(0, I) prior holds β).
    pub use_betas: bool,
    pub config: &'a OptimizeConfig,
    /// The GPU's skinning when the fit runs there (`--device`), else the CPU poses the bodies.
    pub skinning: Option<&'a Skinning<'a>>,
    /// The joints and temporal terms' kernels, beside the GPU's skinning (on the vertices it
    /// poses).
    pub joints_kernel: Option<JointsTerm<'a>>,
    pub temporal_kernel: Option<TemporalTerm<'a>>,
    /// The bodies' lowest vertices (their footing), and the floor and slip terms on the people's
    /// floor, beside the GPU's skinning.
    pub footing_kernel: Option<LowestVertex<'a>>,
    pub ground_kernel: Option<GroundTerms<'a>>,
}

/// What changes from iteration to iteration besides the state: the scene (energy II) and the
/// temporal term's target velocities (per person, [frames][subset][3]; zero where a frame has
/// no predecessor).
pub struct IterationState<'a> {
    /// Each term's weight in force (the configured ones, the depth's lowered on the people's
    /// floor: `OptimizeConfig::depth_weight_on_people_floor`).
    pub weights: &'a energy::Weights,
    pub scene: Option<&'a SceneCloud>,
    /// Without depth: the floor found from the people (energy II's counterpart of the scene).
    pub floor: Option<&'a Plane>,
    pub targets: Option<&'a [Vec<f32>]>,
}

impl IterationState<'_> {
    /// Whether terms of `stage` run in this state.
    pub fn has_begun(&self, stage: energy::Stage) -> bool {
        match stage {
            energy::Stage::EnergyOne => true,
            energy::Stage::EnergyTwo => self.scene.is_some() || self.floor.is_some(),
            energy::Stage::Temporal => self.targets.is_some(),
        }
    }

    /// Gravity, a unit vector pointing down: the scene's, the people's floor's, or the camera's y.
    pub fn gravity(&self) -> DVec3 {
        match (self.scene, self.floor) {
            (Some(scene), _) => scene.gravity(),
            (None, Some(floor)) => -floor.normal,
            (None, None) => DVec3::Y,
        }
    }
}

impl<'a> Problem<'a> {
    /// The problem of fitting `start` (the baseline's people, in `tracks.people` order).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        obs: &'a Observations,
        tracks: &Tracks,
        start: &[(usize, FittedPerson)],
        model: &'a BodyModel,
        k: &'a Intrinsics,
        use_betas: bool,
        config: &'a OptimizeConfig,
        skinning: Option<&'a Skinning<'a>>,
    ) -> Result<Self, super::super::FitError> {
        // 32 vertices per keypoint move no keypoint of the open body by more than 5 mm (see
        // tests/body_joints.rs) and pose 500 vertices instead of its regressor's 8 000.
        let coco = JointSet::coco17(model)?.sparsified(32);
        let depth_grid = obs.depth.as_ref().map(|d| (d.dim().2, d.dim().1));
        let mask_grid = obs.masks.as_ref().map(|m| (m.dim().2, m.dim().1));
        let grid = depth_grid.or(mask_grid).filter(|&(w, h)| w > 0 && h > 0);
        let (width, height) = (f64::from(obs.meta.width), f64::from(obs.meta.height));
        let k_grid = grid.map(|(w, h)| k.scaled(w as f64 / width, h as f64 / height));
        let people: Vec<PersonData> = start
            .iter()
            .map(|(n, fitted)| PersonData::new(obs, tracks, *n, fitted, grid, k, config))
            .collect();
        let layout =
            Layout::new(people.iter().map(|p| p.frames.len()), model.num_betas(), obs.meta.num_frames);
        let subset = PoseSubset::new(model, &coco, config.mesh_cell_m, config.silhouette_cell_m);
        let joints_kernel =
            skinning.map(|s| JointsTerm::new(s.gpu(), &coco, &subset.support, s.precision())).transpose()?;
        let temporal_kernel =
            skinning.map(|s| TemporalTerm::new(s.gpu(), &subset.temporal, s.precision())).transpose()?;
        let footing_kernel = skinning.map(|s| LowestVertex::new(s.gpu(), s.precision())).transpose()?;
        let ground_kernel = skinning.map(|s| GroundTerms::new(s.gpu(), s.precision())).transpose()?;
        // Which pixels are background in which frame does not change during the fit; only the
        // depth ranges that turn disparity into depth do.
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
        Ok(Self {
            layout,
            people,
            frame_people,
            subset,
            chunks,
            background,
            scene_config,
            obs,
            model,
            coco,
            k,
            image_size: (width, height),
            k_grid,
            grid,
            use_betas,
            config,
            skinning,
            joints_kernel,
            temporal_kernel,
            footing_kernel,
            ground_kernel,
        })
    }

    /// The start: the baseline's values (at `config.start_scale`); the depth range as the
    /// reference starts it.
    pub fn start(&self, start: &[(usize, FittedPerson)]) -> Vec<f64> {
        let layout = &self.layout;
        let mut x = vec![0.0; layout.len];
        let k = self.config.start_scale;
        for (n, (_, fitted)) in start.iter().enumerate() {
            x[layout.betas(n)].copy_from_slice(&fitted.betas);
            x[layout.scale(n)] = scale_variable(k);
            for (i, f) in fitted.frames.iter().enumerate() {
                let o = layout.frame(n, i);
                x[o..o + 72].copy_from_slice(&f.pose);
                x[o + 72..o + 75].copy_from_slice(&(f.transl * k).to_array());
            }
        }
        for t in 0..self.obs.meta.num_frames {
            let far = start
                .iter()
                .filter_map(|(_, p)| p.frames.iter().find(|f| f.index == t).map(|f| f.transl.z * k))
                .fold(2.0f64, f64::max);
            x[layout.range + 2 * t] = 1.0;
            x[layout.range + 2 * t + 1] = 2.0 * far;
        }
        x
    }

    /// The body parameters of person n's frame i in state `x`.
    pub fn params<'x>(&self, x: &'x [f64], n: usize, i: usize) -> BodyParams<'x> {
        let o = self.layout.frame(n, i);
        BodyParams {
            betas: &x[self.layout.betas(n)],
            pose: &x[o..o + 72],
            scale: scale(x[self.layout.scale(n)]),
            transl: DVec3::from_slice(&x[o + 72..o + 75]),
        }
    }

    /// The posed subset's vertices, as the body model takes them.
    pub fn vertices(&self) -> Vertices<'_> {
        Vertices::Subset(&self.subset.ids)
    }

    /// Per person, the lowest vertex (along `gravity`) of their body in every planted frame, and
    /// their height (metres, at their current shape and scale). With `ranges` at
    /// [`FeetRanges::Smoothed`] each foot is read at the person's range smoothed over time
    /// (`fit::range_smoothing`: for bodies placed frame by frame, as at the start).
    pub fn planted_feet(&self, x: &[f64], gravity: DVec3, ranges: FeetRanges) -> Vec<SizedPerson> {
        self.people
            .par_iter()
            .enumerate()
            .map(|(n, p)| {
                let planted: Vec<usize> = (0..p.frames.len()).filter(|&i| p.planted[i]).collect();
                let factors = match ranges {
                    FeetRanges::AsPlaced => None,
                    FeetRanges::Smoothed => {
                        let translations: Vec<DVec3> =
                            (0..p.frames.len()).map(|i| self.layout.translation(x, n, i)).collect();
                        Some(crate::fit::range_smoothing::smoothed_range_factors(
                            &p.frames,
                            &translations,
                            self.obs.meta.fps,
                        ))
                    }
                };
                // A few frames at a time, posed together; their β blended once for all of them.
                let rest = self.model.shaped_rest(&x[self.layout.betas(n)], self.vertices());
                let feet = planted
                    .chunks(crate::body::CHUNK)
                    .flat_map(|frames| {
                        let params: Vec<BodyParams<'_>> =
                            frames.iter().map(|&i| self.params(x, n, i)).collect();
                        self.model.forward_shaped(&params, self.vertices(), &rest)
                    })
                    .zip(&planted)
                    .filter_map(|(body, &i)| {
                        let factor = factors.as_ref().map_or(1.0, |f| f[i]);
                        energy::contact::lowest(&body.vertices, gravity)
                            .map(|low| body.vertices[low] * factor)
                    })
                    .collect();
                SizedPerson {
                    feet,
                    height_m: scale(x[self.layout.scale(n)]) * self.model.height_m(&x[self.layout.betas(n)]),
                    axes: p.axis_planes.clone(),
                }
            })
            .collect()
    }

    /// (z_near, z_far) per video frame.
    pub fn ranges(&self, x: &[f64]) -> Vec<(f64, f64)> {
        (0..self.obs.meta.num_frames).map(|t| self.layout.range_of(x, t).0).collect()
    }

    /// The scene cloud under the current depth ranges.
    pub fn scene(&self, x: &[f64]) -> Option<SceneCloud> {
        let background = self.background.as_ref()?;
        let k_grid = self.k_grid.as_ref().filter(|_| self.obs.depth.is_some())?;
        Some(SceneCloud::from_background(background, &self.ranges(x), k_grid, &self.scene_config))
    }

    /// The temporal term's targets: each person's posed subset over their frames, 1€-filtered
    /// per coordinate (forward and backward, constant step), differenced between consecutive frames.
    pub fn temporal_targets(&self, x: &[f64]) -> Vec<Vec<f32>> {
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
    pub fn nearer_masks(&self, x: &[f64], n: usize, i: usize, len: usize) -> Vec<bool> {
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

    /// The index of person-frame (n, i) among all person-frames (person-major).
    pub fn task_index(&self, n: usize, i: usize) -> usize {
        self.people[..n].iter().map(|p| p.frames.len()).sum::<usize>() + i
    }

    /// All person-frames.
    pub fn person_frames(&self) -> usize {
        self.people.iter().map(|p| p.frames.len()).sum()
    }
}
