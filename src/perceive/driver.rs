//! `mocap perceive`: frames are decoded on their own thread and handed over a bounded channel
//! (so decoding overlaps inference and at most a few frames are in memory), every model of the
//! manifest runs on each frame in kind order — each model on its own thread, so consecutive frames
//! overlap in different models — and the observations stream into the cache in frame order.

use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

use serde_json::json;

use super::PerceiveError;
use super::appearance;
use super::families::lift::Lifter;
use super::families::missed::MissedPeople;
use super::families::{FrameInput, FrameState, Grid, run_model};
use super::manifest::{Family, Kind, Manifest};
use super::model::Model;
use super::preprocess::{InputSize, plan_frame};
use super::runtime::{RuntimeOptions, init_runtime};
use super::timing::ModelTiming;
use crate::observe::{
    CacheSpec, CacheWriter, DepthEncoding, FrameObservation, META_FILE, ModelRecord, ModelSet,
};
use crate::video::{DecodeOptions, Decoder, Frame, Intrinsics, VideoError, probe};

/// A frame on its way down the models: its index in the cache, its pixels, what was found so far.
type StageItem = Result<(usize, Frame, FrameState), PerceiveError>;

/// Frames decoded ahead of inference: enough to hide decoding jitter, few enough to bound memory.
const DECODE_AHEAD: usize = 3;

#[derive(Debug, Clone, PartialEq)]
pub struct PerceiveConfig {
    /// Frame range and stride. Its size is what the models' pre-processing starts from (the
    /// original size is best; a smaller one decodes faster); outputs are in original pixels anyway.
    pub decode: DecodeOptions,
    /// Depth and mask grids as a fraction of the video size. Default 0.125, the reference's 1/8.
    pub working_scale: f64,
    /// At most this many people per frame and model (best scores first).
    pub max_people: usize,
    /// Recorded in meta.json (perception itself does not need them).
    pub intrinsics: Option<Intrinsics>,
    pub runtime: RuntimeOptions,
    pub show_progress: bool,
    /// The body model the `blazepose` regressor family lifts its landmarks onto (needed only by
    /// manifests with that family).
    pub body_model: Option<PathBuf>,
}

impl Default for PerceiveConfig {
    fn default() -> Self {
        Self {
            decode: DecodeOptions::new(),
            working_scale: 0.125,
            max_people: 16,
            intrinsics: None,
            runtime: RuntimeOptions::default(),
            show_progress: false,
            body_model: None,
        }
    }
}

#[derive(Debug, Clone)]
pub struct PerceiveSummary {
    pub out: PathBuf,
    pub frames: usize,
    pub seconds: f64,
    /// Frames per second over the whole run (decode, inference, writing).
    pub fps: f64,
    /// Per model, mean ms per frame.
    pub models: Vec<ModelTiming>,
    /// People the pose model missed (`pose2d+detector` boxes): `(crops tried, people posed)`.
    pub missed: Option<(usize, usize)>,
    /// Time the inference loop waited for decoded frames, ms per frame.
    pub decode_wait_ms: f64,
    /// `(cols, rows)` of the depth/mask grid.
    pub grid: (usize, usize),
}

impl fmt::Display for PerceiveSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "perceived {} frames in {:.2} s ({:.2} frames/s) → {}",
            self.frames,
            self.seconds,
            self.fps,
            self.out.display()
        )?;
        for model in &self.models {
            writeln!(f, "  {model}")?;
        }
        if let Some((tried, posed)) = self.missed {
            writeln!(
                f,
                "  people the pose model missed: {posed} person-frames posed from {tried} crops tried"
            )?;
        }
        write!(
            f,
            "  waiting for decoded frames: {:.2} ms/frame; grid {}x{}",
            self.decode_wait_ms, self.grid.0, self.grid.1
        )
    }
}

pub fn perceive(
    video: &Path,
    manifest: &Manifest,
    out: &Path,
    config: &PerceiveConfig,
) -> Result<PerceiveSummary, PerceiveError> {
    config.decode.validate()?;
    if !(config.working_scale.is_finite() && config.working_scale > 0.0 && config.working_scale <= 1.0) {
        return Err(PerceiveError::InvalidOption(format!(
            "the working scale must be in (0, 1], got {}",
            config.working_scale
        )));
    }
    if config.max_people == 0 {
        return Err(PerceiveError::InvalidOption("max people must be at least 1".into()));
    }
    let runtime = init_runtime(&config.runtime)?;
    let info = probe(video)?;
    if config.decode.range.start as u64 >= info.frame_count {
        return Err(PerceiveError::InvalidOption(format!(
            "{}: the frame range starts at frame {}, but the video has {} frames",
            video.display(),
            config.decode.range.start,
            info.frame_count
        )));
    }
    let rotated = config.decode.ignore_rotation && info.rotation_deg % 180 == 90;
    let video_size = if rotated { (info.height, info.width) } else { (info.width, info.height) };
    let grid = Grid::new(video_size, config.working_scale);
    let decoded_size = config.decode.size.resolve(video_size.0, video_size.1);

    let lifter = lifter_for(manifest, config, video_size)?;
    let shared = shared_lift(manifest);
    let runtime_options = share_cores(&config.runtime, manifest, shared.is_some());
    // What association will count as a pose (the pose family's calibration, else its defaults):
    // the missed people's crops skip boxes smaller than it keeps, and colours are sampled
    // between the keypoints it counts as confident.
    let association = crate::associate::AssociateConfig::default();
    let calibration = manifest.get(Kind::Pose2d).and_then(|m| m.calibration.as_ref());
    let min_extent = calibration.map_or(association.min_pose_extent, |c| c.min_pose_extent);
    let keypoint_threshold = calibration.map_or(association.joint_confidence, |c| c.joint_confidence);
    let mut models = Vec::new();
    for spec in &manifest.models {
        if shared.is_some() && spec.kind == Kind::Regressor {
            continue; // it reads the segment model's runs
        }
        let companion = shared.filter(|_| spec.kind == Kind::Segment);
        let mut model = Model::load_sharing(spec, companion, &runtime_options)?;
        model.missed = MissedPeople::new(f64::from(min_extent));
        let (w, h) = match spec.input.size {
            InputSize::Fixed(w, h) => (w, h),
            size @ InputSize::LongSide { .. } => {
                plan_frame(decoded_size.0, decoded_size.1, size, spec.input.resize).0
            }
        };
        model.warm_up(w, h)?;
        models.push(model);
    }

    let record = |kind: Kind| {
        let sha256 = |spec: &crate::perceive::manifest::ModelSpec| {
            models.iter().find(|m| m.spec.file == spec.file).map(|m| m.sha256.clone())
        };
        manifest.get(kind).map(|spec| ModelRecord {
            id: spec.id.clone(),
            sha256: sha256(spec),
            shape_space: (kind == Kind::Regressor).then(|| regressor_shape_space(lifter.as_ref())),
        })
    };
    let stride = config.decode.stride.max(1);
    let spec = CacheSpec {
        width: video_size.0,
        height: video_size.1,
        // The cache's frames are every `stride`-th video frame.
        fps: info.fps / stride as f64,
        intrinsics: config.intrinsics,
        models: ModelSet {
            depth: record(Kind::Depth),
            pose2d: record(Kind::Pose2d),
            regressor: record(Kind::Regressor),
            segment: record(Kind::Segment),
        },
        extra: pose_calibration_entry(manifest),
        depth: record(Kind::Depth).map(|_| (grid.rows, grid.cols, DepthEncoding::F32)),
        masks: record(Kind::Segment).map(|_| (grid.rows, grid.cols)),
    };
    let mut writer = CacheWriter::create(out, spec)?;

    let expected_frames = expected_frames(info.frame_count, &config.decode);
    let progress = config.show_progress.then(|| progress_bar(expected_frames));
    let started = Instant::now();
    let mut waited = Duration::ZERO;
    let (sender, receiver) = mpsc::sync_channel::<Result<Frame, VideoError>>(DECODE_AHEAD);
    let decode_options = config.decode;
    let video_path = video.to_owned();
    // The decoder is opened inside its thread: FFmpeg's contexts stay on the thread that uses them.
    let decoding = thread::spawn(move || match Decoder::open(&video_path, decode_options) {
        Ok(decoder) => {
            for frame in decoder {
                if sender.send(frame).is_err() {
                    break; // inference stopped (an error); stop decoding too
                }
            }
        }
        Err(e) => {
            let _ = sender.send(Err(e));
        }
    });

    let (max_people, lifter) = (config.max_people, lifter.as_ref());
    let result = thread::scope(|scope| {
        // One thread per model, in manifest order, each handing its frame on to the next: a
        // frame's pose model runs while the previous frame's crops go through the segment model,
        // so the models overlap on separate cores.
        let mut upstream = {
            let (tx, rx) = mpsc::sync_channel::<StageItem>(1);
            let waited = &mut waited;
            scope.spawn(move || {
                for index in 0.. {
                    let wait = Instant::now();
                    let Ok(frame) = receiver.recv() else { break };
                    *waited += wait.elapsed();
                    let item = frame.map(|f| (index, f, FrameState::default())).map_err(PerceiveError::from);
                    let failed = item.is_err();
                    if tx.send(item).is_err() || failed {
                        break;
                    }
                }
            });
            rx
        };
        for model in models.iter_mut() {
            let (tx, rx) = mpsc::sync_channel::<StageItem>(1);
            scope.spawn(move || {
                for item in upstream {
                    let item = item.and_then(|(index, frame, mut state)| {
                        let input = FrameInput {
                            index,
                            image: &frame.image,
                            video: video_size,
                            grid,
                            max_people,
                            lifter,
                        };
                        run_model(model, &input, &mut state)?;
                        Ok((index, frame, state))
                    });
                    let failed = item.is_err();
                    if tx.send(item).is_err() || failed {
                        break; // the writer stopped, or this frame failed: stop the chain
                    }
                }
            });
            upstream = rx;
        }
        for item in upstream {
            let (_, frame, mut state) = item?;
            for pose in &mut state.detections.poses {
                let own = state.masks.as_ref().and_then(|labels| {
                    appearance::OwnCells::of(labels, video_size, &pose.keypoints, keypoint_threshold)
                });
                pose.appearance = appearance::describe(
                    &frame.image,
                    video_size,
                    &pose.keypoints,
                    keypoint_threshold,
                    own.as_ref(),
                );
            }
            writer.push(FrameObservation {
                detections: state.detections,
                depth: state.depth.as_ref().map(|d| d.view()),
                masks: state.masks.as_ref().map(|m| m.view()),
            })?;
            if let Some(bar) = &progress {
                bar.inc(1);
            }
        }
        Ok::<(), PerceiveError>(())
    });
    let _ = decoding.join();
    if let Some(bar) = &progress {
        bar.finish_and_clear();
    }
    result?;

    let frames = writer.num_frames();
    let seconds = started.elapsed().as_secs_f64();
    let timings: Vec<ModelTiming> = models
        .iter()
        .map(|m| ModelTiming::new(m.spec.kind.name(), &m.spec.id, m.provider, &m.times, frames))
        .collect();
    let out = writer.finish()?;
    let summary = PerceiveSummary {
        out,
        frames,
        seconds,
        fps: frames as f64 / seconds.max(1e-9),
        models: timings,
        missed: models.iter().find(|m| m.missed.tried > 0).map(|m| (m.missed.tried, m.missed.posed)),
        decode_wait_ms: waited.as_secs_f64() * 1e3 / frames.max(1) as f64,
        grid: (grid.cols, grid.rows),
    };
    let perception = json!({
        "runtime": { "library": runtime.library, "version": runtime.version, "providers": runtime.providers },
        "manifest": manifest.path,
        "source_frames": { "start": config.decode.range.start, "stride": stride },
        "working_scale": config.working_scale,
        "max_people": config.max_people,
        "seconds": summary.seconds,
        "fps": summary.fps,
        "decode_wait_ms": summary.decode_wait_ms,
        "timings_ms_per_frame": summary.models,
        "missed_people": summary.missed.map(|(tried, posed)| json!({ "crops_tried": tried, "posed": posed })),
    });
    add_to_meta(&summary.out, "perception", perception)?;
    Ok(summary)
}

/// The models run side by side (one thread each), so unless the user chose, each gets its share
/// of the cores for its operators: two models on two cores run one thread each, instead of four
/// threads spinning over two cores (measured: 2.2 frames/s against 2.65 on the street clip).
fn share_cores(options: &RuntimeOptions, manifest: &Manifest, lift_shared: bool) -> RuntimeOptions {
    let mut options = options.clone();
    if options.intra_threads.is_none() {
        let running = manifest.models.len() - usize::from(lift_shared);
        let cores = thread::available_parallelism().map_or(1, |n| n.get());
        options.intra_threads = Some((cores / running.max(1)).max(1));
    }
    options
}

/// meta.json's record of the 2D pose model's association thresholds (README "Association").
fn pose_calibration_entry(manifest: &Manifest) -> serde_json::Map<String, serde_json::Value> {
    let mut extra = serde_json::Map::new();
    if let Some(calibration) = manifest.get(Kind::Pose2d).and_then(|m| m.calibration.as_ref())
        && let Ok(value) = serde_json::to_value(calibration)
    {
        extra.insert(crate::observe::POSE_CALIBRATION_KEY.into(), value);
    }
    extra
}

/// The `blazepose` regressor that can ride on the segment model's runs: the manifest's segment
/// is `topdown-mask` on the same file, boxes, crop expansion and input as the regressor.
fn shared_lift(manifest: &Manifest) -> Option<&crate::perceive::manifest::ModelSpec> {
    let regressor = manifest.get(Kind::Regressor)?;
    let segment = manifest.get(Kind::Segment)?;
    match (&regressor.family, &segment.family) {
        (
            Family::RegressorBlazepose { boxes, expand, .. },
            Family::SegmentTopdown { boxes: segment_boxes, expand: segment_expand, .. },
        ) if boxes == segment_boxes
            && expand == segment_expand
            && regressor.file == segment.file
            && regressor.input.size == segment.input.size
            && regressor.input.resize == segment.input.resize
            && regressor.input.format == segment.input.format =>
        {
            Some(regressor)
        }
        _ => None,
    }
}

/// The shape space of the regressor's β: a lifter's are its body model's mean shape (β = 0 in
/// that model's space); every other regressor family outputs SMPL's parameters.
fn regressor_shape_space(lifter: Option<&Lifter>) -> String {
    lifter.map_or(crate::observe::SMPL_SHAPE_SPACE, Lifter::shape_space).to_owned()
}

fn lifter_for(
    manifest: &Manifest,
    config: &PerceiveConfig,
    video_size: (u32, u32),
) -> Result<Option<Lifter>, PerceiveError> {
    let Some(Family::RegressorBlazepose { min_score, .. }) = manifest.get(Kind::Regressor).map(|m| &m.family)
    else {
        return Ok(None);
    };
    let Some(path) = &config.body_model else {
        return Err(PerceiveError::InvalidOption(
            "the blazepose regressor family needs a body model to lift onto".into(),
        ));
    };
    let model = crate::body::BodyModel::load(path)
        .map_err(|e| PerceiveError::InvalidOption(format!("{}: {e}", path.display())))?;
    let intrinsics = config.intrinsics.unwrap_or_else(|| Intrinsics::default_for(video_size.0, video_size.1));
    Lifter::new(model, intrinsics, *min_score).map(Some)
}

/// Adds a top-level entry to a finished cache's meta.json, replacing the file atomically.
/// (The cache writer fixes meta.json's extra entries before the first frame; timings are only
/// known at the end.)
pub fn add_to_meta(dir: &Path, key: &str, value: serde_json::Value) -> Result<(), PerceiveError> {
    let path = dir.join(META_FILE);
    let io = |source: std::io::Error| {
        PerceiveError::Cache(crate::observe::CacheError::Write { path: path.clone(), source })
    };
    let text = std::fs::read_to_string(&path).map_err(io)?;
    let mut meta: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&text)
        .map_err(|e| io(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))?;
    meta.insert(key.to_owned(), value);
    let tmp = dir.join(format!(".{META_FILE}.tmp-{}", std::process::id()));
    let body = serde_json::to_string(&meta).map_err(|e| io(std::io::Error::other(e)))? + "\n";
    std::fs::write(&tmp, body).map_err(io)?;
    std::fs::rename(&tmp, &path).map_err(io)
}

fn expected_frames(frame_count: u64, decode: &DecodeOptions) -> Option<u64> {
    if frame_count == 0 {
        return None;
    }
    let end = decode.range.end.map_or(frame_count, |e| (e as u64).min(frame_count));
    let start = decode.range.start as u64;
    Some(end.saturating_sub(start).div_ceil(decode.stride.max(1) as u64))
}

fn progress_bar(total: Option<u64>) -> indicatif::ProgressBar {
    let bar = match total {
        Some(n) => indicatif::ProgressBar::new(n),
        None => indicatif::ProgressBar::new_spinner(),
    };
    let template = if total.is_some() {
        "perceive {bar:30} {pos}/{len} frames  {per_sec}  eta {eta}"
    } else {
        "perceive {spinner} {pos} frames  {per_sec}"
    };
    if let Ok(style) = indicatif::ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    bar
}
