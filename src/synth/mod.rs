//! Synthetic scenes with ground truth: people of all sizes from the open body model walking and
//! standing in a room, rendered with a z-buffer, and observed through noise models that mimic the
//! real networks (monocular disparity, a 2D pose detector, an adult-biased SMPL regressor with a
//! ROMP camera, an instance segmenter). The output is an observation cache (`DIR/obs/`), the truth
//! (`DIR/gt.json`) and optionally a flat-shaded video (`DIR/video.mp4`).
//!
//! With `noise = 0` every observation is exact: keypoints are the projected joints, masks the
//! rendered people, the disparity maps back to the true depth through DESIGN eq. 3 with the
//! frame's true z range, and the regressor reports the true pose, shape and a least-squares
//! weak-perspective camera.

mod capture;
mod motion;
mod noise;
mod rng;
mod scene;
mod truth;
mod video;
mod view;

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::{DMat3, DVec3};
use rayon::prelude::*;
use thiserror::Error;

use crate::body::rotation::axis_angle;
use crate::body::{BodyError, BodyModel, BodyParams, JointSet, Vertices};
use crate::observe::{
    CacheError, CacheSpec, CacheWriter, DepthEncoding, FrameDetections, FrameObservation, ModelRecord,
    ModelSet,
};
use crate::render::raster::{Mesh, Raster};
use crate::video::Intrinsics;

pub use rng::{Purpose, Rng};
pub use scene::{Rig, SCENE_NAMES};
pub use truth::{FrameTruth, PersonTruth, Truth};
pub use view::View;

#[derive(Debug, Error)]
pub enum SynthError {
    #[error("unknown scene {name:?}; the scenes are {known}")]
    UnknownScene { name: String, known: String },

    #[error("the body model has no preset {preset:?} (scenes need the open body model's presets)")]
    MissingPreset { preset: String },

    #[error("invalid synthetic scene option: {0}")]
    InvalidOption(String),

    #[error(transparent)]
    Body(#[from] BodyError),

    #[error(transparent)]
    Cache(#[from] CacheError),

    #[error("{}: cannot read", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    #[error("{}: not a synthetic scene's truth (gt.json): {reason}", path.display())]
    BadTruth { path: PathBuf, reason: String },

    #[error("{}: cannot write", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    #[error("writing the video with the ffmpeg command failed: {0}")]
    Video(String),
}

/// The share of keypoints placed wrong in a `--hard` scene unless `--outliers` says otherwise.
pub const HARD_OUTLIERS: f64 = 0.05;

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct SynthConfig {
    pub scene: String,
    pub frames: usize,
    pub fps: f64,
    pub seed: u64,
    /// 0 = exact observations, 1 = realistic (the default); the noise models scale with it.
    pub noise: f64,
    /// Also write `video.mp4` (flat-shaded RGB).
    pub video: bool,
    /// Video size in pixels.
    pub width: u32,
    pub height: u32,
    /// Depth and mask grids as a fraction of the video size.
    pub working_scale: f64,
    /// Write no disparity (the cache of a user without a depth model).
    pub no_depth: bool,
    /// The share of visible keypoints the 2D detector puts, as confident as ever, somewhere else
    /// (heavy tails: see `noise::pose`). 0, the default, leaves the default noise model as it is;
    /// `mocap synth --hard` and `mocap bench fit --hard` take [`HARD_OUTLIERS`] unless told.
    pub outliers: f64,
    /// A scene built like the held-out benchmark's: the camera's height, tilt, roll and lens drawn
    /// from the seed ([`View::drawn`]); keypoint errors that wander and bursts of misses, a
    /// disparity with a smooth spatial error field and more blur, and a regressor from another
    /// shape space (`noise::hard`). Off by default: the default scenes are as they were.
    pub hard: bool,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            scene: "family".into(),
            frames: 150,
            fps: 30.0,
            seed: 1,
            noise: 1.0,
            video: false,
            width: 640,
            height: 360,
            working_scale: 0.25,
            no_depth: false,
            outliers: 0.0,
            hard: false,
        }
    }
}

impl SynthConfig {
    /// Scene `scene` built as `mocap synth --hard` builds it: the video size drawn from the seed,
    /// [`HARD_OUTLIERS`] of the keypoints wild.
    pub fn hard(scene: &str, seed: u64, frames: usize) -> Self {
        let (width, height) = View::drawn_size(seed);
        Self {
            scene: scene.to_owned(),
            frames,
            seed,
            width,
            height,
            hard: true,
            outliers: HARD_OUTLIERS,
            ..Self::default()
        }
    }

    pub fn validate(&self) -> Result<(), SynthError> {
        let bad = |m: String| Err(SynthError::InvalidOption(m));
        if self.frames == 0 {
            return bad("at least one frame".into());
        }
        crate::limits::check_fps(self.fps)
            .map_err(|reason| SynthError::InvalidOption(format!("fps: {reason}")))?;
        if !(self.noise.is_finite() && (0.0..=5.0).contains(&self.noise)) {
            return bad(format!("noise must be in [0, 5], got {:?}", self.noise));
        }
        if !(self.outliers.is_finite() && (0.0..=0.5).contains(&self.outliers)) {
            return bad(format!("outliers must be a share in [0, 0.5], got {:?}", self.outliers));
        }
        if self.width < 32 || self.height < 32 || self.width > 4096 || self.height > 4096 {
            return bad(format!(
                "video size {}x{} must be between 32 and 4096 px a side",
                self.width, self.height
            ));
        }
        if !(self.working_scale > 0.0 && self.working_scale <= 1.0) {
            return bad(format!("working scale must be in (0, 1], got {:?}", self.working_scale));
        }
        if self.video && (self.width % 2 == 1 || self.height % 2 == 1) {
            return bad(format!(
                "video size {}x{} must be even for H.264 (yuv420p)",
                self.width, self.height
            ));
        }
        // Depth (float32) and masks (uint8) at the working size for every frame, and the frames'
        // detections and truth (a few kilobytes each), before anything is made.
        let (w, h) = self.working_size();
        let per_frame = (w * h * 5) as u128 + 8192;
        crate::limits::check_memory(&format!("{} frames", self.frames), per_frame * self.frames as u128)
            .map_err(SynthError::InvalidOption)?;
        scene::scene(&self.scene, self.seed, &self.view()).map(|_| ())
    }

    /// The camera and picture of this scene.
    pub fn view(&self) -> View {
        if self.hard {
            View::drawn(self.seed, self.width, self.height)
        } else {
            View::standard(self.width, self.height)
        }
    }

    fn working_size(&self) -> (usize, usize) {
        let side = |v: u32| ((f64::from(v) * self.working_scale).round() as usize).max(1);
        (side(self.width), side(self.height))
    }
}

/// What was written.
#[derive(Debug, Clone)]
pub struct SynthSummary {
    pub dir: PathBuf,
    pub frames: usize,
    pub people: Vec<(String, f64)>,
    pub video: Option<PathBuf>,
    pub seconds: f64,
}

/// One person of the scene, fixed for the whole video.
struct Person {
    spec: scene::PersonSpec,
    betas: Vec<f64>,
    scale: f64,
    height_m: f64,
    colour: [u8; 3],
    /// Per frame: where the pelvis stands on the floor (world x, z), the heading and the pose;
    /// walkers' positions integrated from the planted foot so that feet do not slide (see
    /// [`plan_trajectory`]).
    placements: Vec<motion::PersonState>,
}

/// Everything computed for one frame.
struct FrameOutput {
    truth: FrameTruth,
    people: Vec<truth::PersonFrame>,
    detections: FrameDetections,
    disparity: ndarray::Array2<f32>,
    masks: ndarray::Array2<u8>,
    rgb: Option<Vec<u8>>,
}

/// A piece of the room in the camera frame: vertices, triangles, colour.
struct StaticMesh {
    vertices: Vec<DVec3>,
    faces: Vec<[u32; 3]>,
    colour: [u8; 3],
}

/// Frames rendered in parallel before being written in order.
const FRAME_CHUNK: usize = 16;

const PERSON_COLOURS: [[u8; 3]; 6] =
    [[200, 80, 60], [60, 140, 200], [230, 180, 40], [120, 190, 90], [170, 90, 190], [90, 200, 200]];

/// Generates the scene into `dir` (created if needed): `obs/`, `gt.json` and, if asked, `video.mp4`.
pub fn synthesize(dir: &Path, config: &SynthConfig, model: &BodyModel) -> Result<SynthSummary, SynthError> {
    config.validate()?;
    let started = Instant::now();
    let view = config.view();
    let spec = scene::scene(&config.scene, config.seed, &view)?;
    let (rig, intrinsics) = (view.rig, view.intrinsics);
    let (ww, wh) = config.working_size();
    let working =
        intrinsics.scaled(ww as f64 / f64::from(config.width), wh as f64 / f64::from(config.height));
    let coco = JointSet::coco17(model)?;

    let preset =
        |name: &str| model.preset(name).ok_or_else(|| SynthError::MissingPreset { preset: name.to_owned() });
    let adult_mean: Vec<f64> = {
        let (m, f) = (preset("adult_male")?, preset("adult_female")?);
        m.betas.iter().zip(&f.betas).map(|(a, b)| 0.5 * (a + b)).collect()
    };
    let people: Vec<Person> = spec
        .people
        .iter()
        .enumerate()
        .map(|(n, p)| {
            let betas = preset(p.preset)?.betas.clone();
            // Individual size within ±3 % (σ) of the preset's, so scale is not always exactly 1,
            // unless the scene sets the height.
            let scale = match p.height_m {
                Some(h) => h / model.height_m(&betas),
                None => {
                    let mut rng = Rng::stream(config.seed, Purpose::PersonSize, &[n as u64]);
                    (1.0 + 0.03 * rng.normal()).clamp(0.9, 1.1)
                }
            };
            let height_m = scale * model.height_m(&betas);
            let mut person = Person {
                spec: p.clone(),
                betas,
                scale,
                height_m,
                colour: PERSON_COLOURS[n % PERSON_COLOURS.len()],
                placements: Vec::new(),
            };
            plan_trajectory(&mut person, model, config)?;
            Ok(person)
        })
        .collect::<Result<_, SynthError>>()?;

    let blocks: Vec<StaticMesh> = spec
        .blocks
        .iter()
        .map(|b| {
            let (v, faces) = scene::block_mesh(b);
            StaticMesh {
                vertices: v.into_iter().map(|p| rig.to_camera(p)).collect(),
                faces,
                colour: b.colour,
            }
        })
        .collect();

    // obs/, gt.json and video.mp4 are one scene: written into a staging directory and published
    // together, so an interrupted run leaves the previous scene whole (never one seed's
    // observations beside another's truth).
    crate::observe::check_replaceable(&dir.join("obs"))?;
    let staging = crate::atomic::Staging::new(dir)
        .map_err(|source| SynthError::Write { path: dir.to_owned(), source })?;
    let mut models = ModelSet::default();
    let synthetic = |what: &str| ModelRecord {
        id: format!("mocap-synth/{what} (noise {})", config.noise),
        sha256: None,
        shape_space: None,
    };
    models.depth = (!config.no_depth).then(|| synthetic("disparity"));
    models.pose2d = Some(synthetic("pose2d"));
    // The regressor's β are the scene model's own β (with noise), or, with --hard, a foreign
    // space's: named as no body model's, so that the fit never reads them as its own.
    let shape_space = if config.hard { noise::hard::FOREIGN_SHAPE_SPACE } else { model.shape_space() };
    models.regressor = Some(ModelRecord {
        shape_space: Some(shape_space.to_owned()),
        ..synthetic(&format!("regressor, {shape_space} shape space"))
    });
    models.segment = Some(synthetic("segment"));
    let mut extra = serde_json::Map::new();
    extra.insert(
        "synthetic".into(),
        serde_json::json!({
            "scene": spec.name, "seed": config.seed, "noise": config.noise, "outliers": config.outliers,
            "hard": config.hard
        }),
    );
    let cache = CacheSpec {
        width: config.width,
        height: config.height,
        fps: config.fps,
        intrinsics: Some(intrinsics),
        models,
        extra,
        depth: (!config.no_depth).then_some((wh, ww, DepthEncoding::U16)),
        masks: Some((wh, ww)),
    };
    let context = FrameContext {
        config,
        model,
        coco: &coco,
        rig,
        intrinsics,
        working,
        working_size: (ww, wh),
        people: &people,
        blocks: &blocks,
        adult_mean: &adult_mean,
    };
    let mut truth = Truth::new(config, spec.name, &rig, &intrinsics);
    for (n, p) in people.iter().enumerate() {
        truth.people.push(PersonTruth::new(n, p.spec.preset, &p.betas, p.scale, p.height_m));
    }
    // Errors name the files the scene is to become, not the staging directory.
    let names = write_scene(&staging, &context, cache, truth).map_err(|e| named_as_published(e, &staging))?;
    staging.publish(&names).map_err(|(path, source)| SynthError::Write { path, source })?;
    // An earlier scene's video does not belong to this one.
    let video = dir.join("video.mp4");
    if !config.video {
        let _ = std::fs::remove_file(&video);
    }
    Ok(SynthSummary {
        dir: dir.to_owned(),
        frames: config.frames,
        people: people.iter().map(|p| (p.spec.preset.to_owned(), p.height_m)).collect(),
        video: config.video.then_some(video),
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// Renders every frame into `staging`: the observation cache obs/, gt.json and, when asked,
/// video.mp4. Returns the names to publish.
fn write_scene(
    staging: &crate::atomic::Staging,
    context: &FrameContext<'_>,
    cache: CacheSpec,
    mut truth: Truth,
) -> Result<Vec<String>, SynthError> {
    let config = context.config;
    let mut cache = CacheWriter::create(&staging.path("obs"), cache)?;
    let mut writer = if config.video {
        Some(video::VideoWriter::start(&staging.path("video.mp4"), config.width, config.height, config.fps)?)
    } else {
        None
    };
    for chunk_start in (0..config.frames).step_by(FRAME_CHUNK) {
        let chunk_end = (chunk_start + FRAME_CHUNK).min(config.frames);
        let outputs: Vec<FrameOutput> =
            (chunk_start..chunk_end).into_par_iter().map(|t| context.frame(t)).collect();
        for out in outputs {
            cache.push(FrameObservation {
                detections: out.detections,
                depth: (!config.no_depth).then(|| out.disparity.view()),
                masks: Some(out.masks.view()),
            })?;
            if let (Some(w), Some(rgb)) = (writer.as_mut(), out.rgb.as_ref()) {
                w.push(rgb)?;
            }
            truth.frames.push(out.truth);
            for (person, frame) in truth.people.iter_mut().zip(out.people) {
                person.push(frame);
            }
        }
    }
    cache.finish()?;
    truth.write(&staging.path("gt.json"))?;
    let mut names = vec!["obs".to_owned(), "gt.json".to_owned()];
    if let Some(w) = writer {
        w.finish()?;
        names.push("video.mp4".into());
    }
    Ok(names)
}

/// A write error inside `staging`, named by the path it was to be published as.
fn named_as_published(error: SynthError, staging: &crate::atomic::Staging) -> SynthError {
    match error {
        SynthError::Write { path, source } => {
            SynthError::Write { path: staging.published_name(&path), source }
        }
        SynthError::Cache(CacheError::Write { path, source }) => {
            SynthError::Cache(CacheError::Write { path: staging.published_name(&path), source })
        }
        other => other,
    }
}

/// Puts a frame's poses, bodies and mask instances each in an order of its own (bodies carry no
/// `pose_index`), relabelling the mask grid to the instances' new order.
fn shuffle(detections: &mut FrameDetections, masks: &mut ndarray::Array2<u8>, rng: &mut Rng) {
    fn reorder<T: Clone>(items: &mut Vec<T>, order: &[usize]) {
        *items = order.iter().map(|&i| items[i].clone()).collect();
    }
    let order = rng.permutation(detections.poses.len());
    reorder(&mut detections.poses, &order);
    let order = rng.permutation(detections.bodies.len());
    reorder(&mut detections.bodies, &order);
    let order = rng.permutation(detections.instances.len());
    reorder(&mut detections.instances, &order);
    // Old label order[i] + 1 becomes label i + 1 (0 stays background).
    let mut relabel = [0u8; 256];
    for (i, &old) in order.iter().enumerate() {
        relabel[old + 1] = (i + 1) as u8;
    }
    masks.mapv_inplace(|l| relabel[usize::from(l)]);
}

/// Plans where a person stands in every frame. Standing people stay put. Walkers follow their
/// path's heading, but their position advances by what the planted (lower) foot pushes back,
/// so the stance foot stays where it is on the floor — the root motion is the steps' — with a 2 %
/// per-frame pull back onto the path against drift (about 1 mm of slide a frame at most).
/// Performers of a capture follow its root; their height above the floor is the capture's, offset
/// once so that their planted feet (the lowest foot point still on the ground, median over the
/// video) are on the floor: a jump still leaves it; no frame goes into it ([`FrameContext`]).
fn plan_trajectory(person: &mut Person, model: &BodyModel, config: &SynthConfig) -> Result<(), SynthError> {
    let feet_ids = crate::body::foot_vertices(model)
        .ok_or_else(|| SynthError::InvalidOption("the body model has no foot vertices".into()))?;
    let rest = vec![0.0; crate::body::NUM_POSE_PARAMS];
    let rest_joints = model
        .forward(
            &BodyParams { betas: &person.betas, pose: &rest, scale: person.scale, transl: DVec3::ZERO },
            Vertices::Subset(&[]),
        )
        .joints;
    // Hip to knee to ankle, the left leg.
    let leg_m = (rest_joints[1] - rest_joints[4]).length() + (rest_joints[4] - rest_joints[7]).length();
    let feet = |local_pose: &[f64], yaw: f64, lean: DMat3| -> Vec<DVec3> {
        let mut pose = local_pose.to_vec();
        pose[..3].copy_from_slice(&axis_angle(&(DMat3::from_rotation_y(yaw) * lean)).to_array());
        let params =
            BodyParams { betas: &person.betas, pose: &pose, scale: person.scale, transl: DVec3::ZERO };
        let posed = model.forward(&params, Vertices::Subset(&feet_ids));
        posed.vertices.iter().map(|v| *v - posed.joints[0]).collect()
    };
    let cycle_m = motion::gait_cycle_m(&person.spec, |pose| feet(pose, 0.0, DMat3::IDENTITY)).max(0.1);
    let mut placements = Vec::with_capacity(config.frames);
    let mut previous: Option<(glam::DVec2, Vec<DVec3>)> = None;
    for t in 0..config.frames {
        let mut state = motion::person_state(&person.spec, cycle_m, leg_m, t as f64 / config.fps);
        if let scene::Path::Walk { .. } = &person.spec.path {
            let now = feet(&state.local_pose, state.yaw, state.lean);
            state.position = match &previous {
                Some((last, last_feet)) => {
                    let stance = motion::stance_side(last_feet);
                    let side = stance * 3..stance * 3 + 3;
                    let push: DVec3 =
                        last_feet[side.clone()].iter().zip(&now[side]).map(|(a, b)| *a - *b).sum::<DVec3>()
                            / 3.0;
                    let planted = *last + glam::DVec2::new(push.x, push.z);
                    planted + (state.position - planted) * 0.02
                }
                None => state.position,
            };
            previous = Some((state.position, now));
        }
        placements.push(state);
    }
    if let scene::Path::Capture { at, .. } = &person.spec.path {
        // The performance centred on its spot.
        let mean =
            placements.iter().map(|s| s.position).sum::<glam::DVec2>() / placements.len().max(1) as f64;
        for s in &mut placements {
            s.position += glam::DVec2::new(at.0, at.1) - mean;
        }
        // Where each frame's lowest foot point is, in the world, and its height with the
        // capture's pelvis height; planted = that point moves under 0.25 m/s along the floor.
        let lowest: Vec<DVec3> = placements
            .iter()
            .map(|s| {
                let foot = feet(&s.local_pose, s.yaw, s.lean).into_iter().min_by(|a, b| a.y.total_cmp(&b.y));
                let foot = foot.unwrap_or(DVec3::ZERO);
                DVec3::new(s.position.x, s.pelvis_height_m.unwrap_or(0.0), s.position.y) + foot
            })
            .collect();
        let mut planted: Vec<f64> = (0..lowest.len())
            .filter(|&t| {
                let next = lowest.get(t + 1).or_else(|| t.checked_sub(1).map(|p| &lowest[p]));
                next.is_some_and(|n| (n.x - lowest[t].x).hypot(n.z - lowest[t].z) * config.fps < 0.25)
            })
            .map(|t| lowest[t].y)
            .collect();
        if planted.is_empty() {
            planted = lowest.iter().map(|p| p.y).collect();
        }
        planted.sort_by(f64::total_cmp);
        let offset = -planted[planted.len() / 2];
        for s in &mut placements {
            s.pelvis_height_m = s.pelvis_height_m.map(|h| h + offset);
        }
    }
    person.placements = placements;
    Ok(())
}

/// What every frame needs, shared read-only by the rendering threads.
struct FrameContext<'a> {
    config: &'a SynthConfig,
    model: &'a BodyModel,
    coco: &'a JointSet,
    rig: Rig,
    intrinsics: Intrinsics,
    working: Intrinsics,
    working_size: (usize, usize),
    people: &'a [Person],
    blocks: &'a [StaticMesh],
    adult_mean: &'a [f64],
}

/// A posed person in the camera frame.
struct Posed {
    pose: Vec<f64>,
    transl: DVec3,
    vertices: Vec<DVec3>,
    joints: Vec<DVec3>,
    keypoints: Vec<DVec3>,
}

impl FrameContext<'_> {
    fn label_of_person(&self, n: usize) -> u16 {
        (self.blocks.len() + 1 + n) as u16
    }

    fn pose_person(&self, person: &Person, t: usize) -> Posed {
        let state = &person.placements[t];
        let r_wc = self.rig.world_to_camera();
        let mut pose = state.local_pose.clone();
        let root = r_wc * DMat3::from_rotation_y(state.yaw) * state.lean;
        pose[..3].copy_from_slice(&axis_angle(&root).to_array());
        let params =
            BodyParams { betas: &person.betas, pose: &pose, scale: person.scale, transl: DVec3::ZERO };
        let posed = self.model.forward(&params, Vertices::All);
        // Put the pelvis above the person's floor position, low enough for the lowest vertex to
        // touch the floor (or at the capture's height, but never into the floor): with pelvis at
        // P (world), a camera-frame vertex v lands at R_wcᵀ·(v − s·J₀) + P.
        let pelvis = posed.joints[0];
        let r_cw = r_wc.transpose();
        let lowest = posed.vertices.iter().map(|v| (r_cw * (*v - pelvis)).y).fold(f64::INFINITY, f64::min);
        let height = state.pelvis_height_m.map_or(-lowest, |h| h.max(-lowest));
        let pelvis_world = DVec3::new(state.position.x, height, state.position.y);
        let transl = self.rig.to_camera(pelvis_world) - pelvis;
        let vertices: Vec<DVec3> = posed.vertices.iter().map(|v| *v + transl).collect();
        let joints: Vec<DVec3> = posed.joints.iter().map(|j| *j + transl).collect();
        let support: Vec<DVec3> = self.coco.support.iter().map(|&i| vertices[i as usize]).collect();
        let keypoints = self.coco.evaluate(&joints, &support);
        Posed { pose, transl, vertices, joints, keypoints }
    }

    fn frame(&self, t: usize) -> FrameOutput {
        let config = self.config;
        let t_s = t as f64 / config.fps;
        let level = config.noise;
        let posed: Vec<Posed> = self.people.iter().map(|p| self.pose_person(p, t)).collect();

        // The truth at the working resolution: depth and who covers each pixel.
        let (ww, wh) = self.working_size;
        let mut raster = Raster::new(ww, wh);
        let meshes = self.meshes(&posed);
        raster.draw(&self.working, &meshes);
        let first_person = self.label_of_person(0);
        let person_at = |i: usize| {
            let l = raster.label[i];
            (l >= first_person).then(|| usize::from(l - first_person))
        };

        let (z_near, z_far) =
            raster.depth.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &z| (lo.min(z), hi.max(z)));
        let disparity = if config.hard {
            let field = noise::hard::depth_field(config.seed, t, ww, wh);
            let depth: Vec<f64> =
                raster.depth.iter().zip(&field).map(|(z, f)| z * (1.0 + level * (f - 1.0))).collect();
            noise::disparity(
                &depth,
                ww,
                wh,
                level,
                1.5,
                &mut Rng::stream(config.seed, Purpose::Disparity, &[t as u64]),
            )
        } else {
            noise::disparity(
                &raster.depth,
                ww,
                wh,
                level,
                0.7,
                &mut Rng::stream(config.seed, Purpose::Disparity, &[t as u64]),
            )
        };
        let person_map: Vec<Option<usize>> = (0..ww * wh).map(person_at).collect();
        let to_original = f64::from(config.width) / ww as f64;
        let mut mask_rng = Rng::stream(config.seed, Purpose::Masks, &[t as u64]);
        let (mut masks, instances) = noise::masks(&person_map, ww, wh, to_original, level, &mut mask_rng);

        let mut detections = FrameDetections { instances, ..Default::default() };
        let mut people = Vec::with_capacity(posed.len());
        for (n, (person, p)) in self.people.iter().zip(&posed).enumerate() {
            let projected: Vec<[f64; 2]> = p.keypoints.iter().map(|k| self.project(*k)).collect();
            let visibility: Vec<noise::Visibility> = p
                .keypoints
                .iter()
                .zip(&projected)
                .map(|(k, uv)| self.visibility(&raster, n, *k, *uv))
                .collect();
            let mut rng = Rng::stream(config.seed, Purpose::Detection, &[t as u64, n as u64]);
            let observed = if config.hard { self.drifted(&projected, n, t) } else { projected.clone() };
            let missed = config.hard && level > 0.0 && noise::hard::in_miss_burst(config.seed, n, t);
            let pose =
                (!missed).then(|| noise::pose(&observed, &visibility, level, config.outliers, &mut rng));
            if let Some(pose) = pose.flatten() {
                detections.poses.push(pose);
                if let Some(body) = self.regressor_body(person, p, &projected, &visibility, &mut rng) {
                    detections.bodies.push(body);
                }
            }
            people.push(truth::PersonFrame {
                pose: p.pose.clone(),
                transl: p.transl.to_array(),
                joints: p.joints.iter().map(|j| j.to_array()).collect(),
                keypoints_px: projected,
                visible: visibility.iter().filter(|v| **v == noise::Visibility::Visible).count(),
            });
        }
        let mut rng = Rng::stream(config.seed, Purpose::FalsePose, &[t as u64]);
        if rng.chance(0.03 * level) {
            detections.poses.push(noise::false_pose(config.width, config.height, &mut rng));
        }
        // Networks list people in their own order, not the scene's: nothing downstream may
        // lean on it.
        shuffle(&mut detections, &mut masks, &mut Rng::stream(config.seed, Purpose::Order, &[t as u64]));
        let rgb = config.video.then(|| self.shade(&posed));
        FrameOutput {
            truth: FrameTruth { time_s: t_s, z_near, z_far },
            people,
            detections,
            disparity,
            masks,
            rgb,
        }
    }

    fn meshes<'m>(&'m self, posed: &'m [Posed]) -> Vec<Mesh<'m>> {
        let mut meshes: Vec<Mesh> = self
            .blocks
            .iter()
            .enumerate()
            .map(|(b, m)| Mesh { vertices: &m.vertices, faces: &m.faces, label: (b + 1) as u16 })
            .collect();
        for (n, p) in posed.iter().enumerate() {
            meshes.push(Mesh {
                vertices: &p.vertices,
                faces: &self.model.faces,
                label: self.label_of_person(n),
            });
        }
        meshes
    }

    /// Keypoints with their `--hard` wandering error (scaled by the noise level and the person's
    /// image height).
    fn drifted(&self, projected: &[[f64; 2]], person: usize, t: usize) -> Vec<[f64; 2]> {
        let (lo, hi) = projected
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[1]), hi.max(p[1])));
        let size = self.config.noise * (hi - lo).max(1.0);
        projected
            .iter()
            .enumerate()
            .map(|(j, p)| {
                let d = noise::hard::drift(self.config.seed, person, j, t);
                [p[0] + size * d[0], p[1] + size * d[1]]
            })
            .collect()
    }

    fn project(&self, p: DVec3) -> [f64; 2] {
        let k = &self.intrinsics;
        [k.fx * p.x / p.z + k.cx, k.fy * p.y / p.z + k.cy]
    }

    /// Out of frame, hidden behind another surface (by more than 8 cm), or visible.
    fn visibility(&self, raster: &Raster, person: usize, point: DVec3, uv: [f64; 2]) -> noise::Visibility {
        let (w, h) = (f64::from(self.config.width), f64::from(self.config.height));
        if point.z <= 0.0 || !(0.0..w).contains(&uv[0]) || !(0.0..h).contains(&uv[1]) {
            return noise::Visibility::OutOfFrame;
        }
        let s = raster.width as f64 / w;
        let (c, r) = ((uv[0] * s) as usize, (uv[1] * s) as usize);
        let i = r.min(raster.height - 1) * raster.width + c.min(raster.width - 1);
        let covered_by_other =
            raster.label[i] != self.label_of_person(person) && raster.depth[i] < point.z - 0.08;
        if covered_by_other { noise::Visibility::Occluded } else { noise::Visibility::Visible }
    }

    /// The regressor's estimate of a detected person (see `noise` for the error models).
    fn regressor_body(
        &self,
        person: &Person,
        posed: &Posed,
        projected: &[[f64; 2]],
        visibility: &[noise::Visibility],
        rng: &mut Rng,
    ) -> Option<crate::observe::BodyEstimate> {
        let level = self.config.noise;
        if rng.chance(0.03 * level) {
            return None;
        }
        let pose = noise::regressor_pose(&posed.pose, level, rng);
        let betas = noise::regressor_betas(&person.betas, self.adult_mean, level, rng);
        let betas = if self.config.hard { noise::hard::foreign_betas(&betas) } else { betas };
        // The regressor's own body, at its own (adult-biased) size, relative to its pelvis.
        let pose64: Vec<f64> = pose.iter().map(|&v| f64::from(v)).collect();
        let betas64: Vec<f64> = betas.iter().map(|&v| f64::from(v)).collect();
        let params = BodyParams { betas: &betas64, pose: &pose64, scale: 1.0, transl: DVec3::ZERO };
        let own = self.model.forward(&params, Vertices::Subset(&self.coco.support));
        let keypoints = self.coco.evaluate(&own.joints, &own.vertices);
        let relative: Vec<DVec3> = keypoints.iter().map(|k| *k - own.joints[0]).collect();
        let weights: Vec<f64> =
            visibility.iter().map(|v| f64::from(u8::from(*v == noise::Visibility::Visible))).collect();
        let camera =
            noise::weak_perspective(&relative, projected, &weights, self.config.width, self.config.height)?;
        let kp: Vec<[f32; 3]> =
            projected.iter().zip(&weights).map(|(p, w)| [p[0] as f32, p[1] as f32, *w as f32]).collect();
        let bbox = noise::keypoint_box(&kp)?;
        Some(noise::body(pose, betas, camera, bbox, 0.9))
    }

    /// The flat-shaded RGB frame at the video size.
    fn shade(&self, posed: &[Posed]) -> Vec<u8> {
        let (w, h) = (self.config.width as usize, self.config.height as usize);
        let mut raster = Raster::new(w, h);
        let meshes = self.meshes(posed);
        raster.draw(&self.intrinsics, &meshes);
        let light = DVec3::new(-0.3, -0.8, -0.5).normalize();
        let mut rgb = vec![0u8; w * h * 3];
        for i in 0..w * h {
            let label = usize::from(raster.label[i]);
            if label == 0 {
                continue;
            }
            let mesh = &meshes[label - 1];
            let face = mesh.faces[raster.triangle[i] as usize];
            let [a, b, c] = face.map(|k| mesh.vertices[k as usize]);
            let normal = (b - a).cross(c - a).normalize_or_zero();
            let shade = 0.35 + 0.65 * normal.dot(light).abs();
            let colour = if label <= self.blocks.len() {
                self.blocks[label - 1].colour
            } else {
                self.people[label - 1 - self.blocks.len()].colour
            };
            for k in 0..3 {
                rgb[3 * i + k] = (f64::from(colour[k]) * shade).min(255.0) as u8;
            }
        }
        rgb
    }
}
