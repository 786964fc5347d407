//! `mocap VIDEO`: the stages chained, perceive → associate → fit → export, with the observation
//! cache reused when nothing it was made from has changed.
//!
//! ```text
//! OUT/obs/       the observation cache (kept: a second run with the same inputs starts at the fit)
//! OUT/result.json, OUT/scene.ply
//! OUT/motion.glb, OUT/person_<id>.bvh, OUT/capture.npz, OUT/topview.png, OUT/overlay.mp4
//! ```
//!
//! Whether the cache can be reused is decided by a key recorded in its meta.json: a SHA-256 over
//! the video file's identity (canonical path, length, modification time), the manifest's text,
//! each model file's identity, and every perception setting. Anything else — a new model file, a
//! different frame range, a touched video — perceives again.

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime};

use sha2::{Digest, Sha256};

use super::{PipelineError, write_run};
use crate::associate::{AssociateConfig, AssociateError, Tracks, associate};
use crate::body::BodyModel;
use crate::fit::{FitConfig, Fitted, fit_with_progress, optimize::Progress};
use crate::observe::{META_FILE, read_cache};
use crate::perceive::manifest::Kind;
use crate::perceive::{Manifest, PerceiveConfig, PerceiveSummary, perceive};

/// The meta.json key holding the inputs' key.
pub const INPUTS_KEY: &str = "capture_inputs";

pub struct CaptureConfig {
    pub perceive: PerceiveConfig,
    pub fit: FitConfig,
    /// Perceive again even when the cache's inputs are unchanged.
    pub force_perceive: bool,
}

/// What each stage did and how long it took.
pub struct CaptureReport {
    /// `None` when the cache was reused.
    pub perceived: Option<PerceiveSummary>,
    /// `None` when the video had no 2D pose at all.
    pub tracks: Option<Tracks>,
    pub frames: usize,
    pub fitted: Fitted,
    pub written: Vec<PathBuf>,
    /// (stage, seconds)
    pub stage_seconds: Vec<(&'static str, f64)>,
    /// Per person: id, frames, height in metres (the fitted shape at the fitted scale).
    pub people: Vec<(usize, usize, f64)>,
}

impl fmt::Display for CaptureReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{} people over {} frames", self.people.len(), self.frames)?;
        if self.people.is_empty() {
            writeln!(f, "  {}", nobody_reason(self.tracks.as_ref()))?;
        }
        for (id, frames, height) in &self.people {
            writeln!(f, "  person {id}: {frames} frames, {height:.2} m tall")?;
        }
        match self.fitted.camera_pose() {
            Some(pose) => match self.fitted.feet_above_floor() {
                Some(feet) => writeln!(f, "  floor: {pose}; {feet}")?,
                None => writeln!(f, "  floor: {pose}")?,
            },
            None => writeln!(f, "  floor: not found")?,
        }
        if let Some(device) = self.fitted.result.provenance.get("device").and_then(|d| d.as_str()) {
            writeln!(f, "  fit on: {device}")?;
        }
        let stages: Vec<String> = self.stage_seconds.iter().map(|(s, t)| format!("{s} {t:.1} s")).collect();
        write!(f, "  time: {}", stages.join(", "))?;
        if self.perceived.is_none() {
            write!(f, " (observations reused: inputs unchanged)")?;
        }
        Ok(())
    }
}

/// Whether `manifest` can give what a capture needs: 2D poses to track people by, and a body
/// source (a crop or slot regressor, or the BlazePose lifter) for the fit to start each person
/// from. Without either, perception would run over the whole video only for the capture to find
/// nobody (no poses) or to fail at the fit (no bodies), so a capture refuses before any frame is
/// decoded. `mocap perceive` still runs such a manifest: its cache is useful on its own.
pub fn check_capture_manifest(manifest: &Manifest) -> Result<(), PipelineError> {
    let missing = |kind: Kind, why: &str| PipelineError::Manifest {
        path: manifest.path.clone(),
        reason: format!(
            "names no [{kind}] model, and {why}; add one (models/default/manifest.toml has one), or \
             run `mocap perceive` for the observations alone"
        ),
    };
    if manifest.get(Kind::Pose2d).is_none() {
        return Err(missing(Kind::Pose2d, "a capture tracks people by their 2D poses"));
    }
    if manifest.get(Kind::Regressor).is_none() {
        return Err(missing(
            Kind::Regressor,
            "the fit starts every person from a regressor's body (a crop or slot regressor, or the \
             blazepose lifter)",
        ));
    }
    Ok(())
}

/// Runs the whole capture of `video` into `out`. `progress` sees the fit's iterations.
pub fn capture(
    video: &Path,
    manifest: &Manifest,
    body_model: &Path,
    out: &Path,
    config: &CaptureConfig,
    progress: Option<Progress<'_>>,
) -> Result<CaptureReport, PipelineError> {
    check_capture_manifest(manifest)?;
    let model = BodyModel::load(body_model)?;
    // An output that cannot be written fails now, not after perception and the fit.
    crate::fit::check_outputs(out, &config.fit)?;
    let obs_dir = out.join("obs");
    let key = inputs_key(video, manifest, &config.perceive)?;
    let mut stage_seconds = Vec::new();

    let started = Instant::now();
    let reuse = !config.force_perceive && recorded_key(&obs_dir).as_deref() == Some(key.as_str());
    let perceived = if reuse {
        None
    } else {
        std::fs::create_dir_all(out).map_err(|e| PipelineError::Input {
            path: out.to_owned(),
            reason: format!("cannot create: {e}"),
        })?;
        let summary = perceive(video, manifest, &obs_dir, &config.perceive)?;
        crate::perceive::driver::add_to_meta(&obs_dir, INPUTS_KEY, serde_json::Value::String(key))?;
        stage_seconds.push(("perceive", started.elapsed().as_secs_f64()));
        Some(summary)
    };

    let started = Instant::now();
    let obs = read_cache(&obs_dir)?;
    let tracks =
        match associate(&obs, &model, &AssociateConfig::for_fit(&obs.meta, config.fit.regressor_betas)) {
            Ok(tracks) => Some(tracks),
            Err(AssociateError::NoPoses) => None,
            Err(e) => return Err(e.into()),
        };
    stage_seconds.push(("associate", started.elapsed().as_secs_f64()));

    let started = Instant::now();
    // A video with nobody in it (or nobody seen long enough to track) is a valid capture of
    // nobody: an empty result says so, rather than a failure deep in the fit.
    let fitted = match tracks.as_ref().filter(|t| !t.people.is_empty()) {
        Some(tracks) => fit_with_progress(&obs, tracks, &model, &config.fit, progress)?,
        None => Fitted::nobody(&obs, &model, nobody_reason(tracks.as_ref())),
    };
    stage_seconds.push(("fit", started.elapsed().as_secs_f64()));

    let started = Instant::now();
    let written = write_run(out, &fitted, &model, Some(video))?;
    stage_seconds.push(("export", started.elapsed().as_secs_f64()));

    let people = fitted
        .result
        .people
        .iter()
        .map(|p| (p.id, p.frames.len(), p.scale * model.height_m(&p.betas)))
        .collect();
    let frames = obs.meta.num_frames;
    Ok(CaptureReport { perceived, tracks, frames, fitted, written, stage_seconds, people })
}

/// Why a capture found nobody, for the summary and the result's provenance.
fn nobody_reason(tracks: Option<&Tracks>) -> &'static str {
    match tracks {
        None => "nobody found: the pose model saw no person in any frame",
        Some(_) => "nobody tracked: the people seen were too small, too faint or too briefly in view",
    }
}

/// The key a cache made from these inputs records (module docs).
pub fn inputs_key(
    video: &Path,
    manifest: &Manifest,
    config: &PerceiveConfig,
) -> Result<String, PipelineError> {
    let mut hash = Sha256::new();
    let mut identity = |path: &Path| -> Result<(), PipelineError> {
        let fail = |e: std::io::Error| PipelineError::Input { path: path.to_owned(), reason: e.to_string() };
        let canonical = path.canonicalize().map_err(fail)?;
        let meta = std::fs::metadata(&canonical).map_err(fail)?;
        let modified = meta
            .modified()
            .ok()
            .and_then(|t| t.duration_since(SystemTime::UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_nanos());
        hash.update(format!("{}\0{}\0{modified}\0", canonical.display(), meta.len()));
        Ok(())
    };
    identity(video)?;
    identity(&manifest.path)?;
    for spec in &manifest.models {
        identity(&spec.file)?;
    }
    if let Some(body) = &config.body_model {
        identity(body)?;
    }
    let text = std::fs::read(&manifest.path)
        .map_err(|e| PipelineError::Input { path: manifest.path.clone(), reason: e.to_string() })?;
    hash.update(&text);
    // Every setting that changes what perception writes (not how it shows progress).
    let settings = PerceiveConfig { show_progress: false, ..config.clone() };
    hash.update(format!("{settings:?}"));
    Ok(hash.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

fn recorded_key(obs_dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(obs_dir.join(META_FILE)).ok()?;
    let meta: serde_json::Value = serde_json::from_str(&text).ok()?;
    meta.get(INPUTS_KEY)?.as_str().map(str::to_owned)
}
