//! The pipeline's stages as jobs: `mocap VIDEO` (every stage), `perceive`, `associate`, `fit` and
//! `models check`.

use std::path::Path;
use std::time::Instant;

use anyhow::{Result, bail};

use mocap::body::BodyModel;
use mocap::fit::{FitConfig, FloorFrom, Method};
use mocap::perceive::{Kind, Manifest, PerceiveConfig, RuntimeOptions};
use mocap::pipeline::{CaptureConfig, display_paths};
use mocap::video::{self, IntrinsicsSpec};

use crate::cli::config::Verbosity;
use crate::cli::progress::fit_progress_bar;

/// The camera the user gave, in the video's own pixels (`None`: perception assumes one).
fn given_intrinsics(video: &Path, camera: IntrinsicsSpec) -> Result<Option<video::Intrinsics>> {
    if camera == IntrinsicsSpec::Default {
        return Ok(None);
    }
    let info = video::probe(video)?;
    Ok(Some(camera.resolve(info.width, info.height).0))
}

pub fn associate(observations: &Path, tracks_json: Option<&Path>, body_model: &Path) -> Result<()> {
    let model = BodyModel::load(body_model)?;
    let obs = mocap::observe::read_cache(observations)?;
    let started = Instant::now();
    let tracks =
        mocap::associate::associate(&obs, &model, &mocap::associate::AssociateConfig::for_cache(&obs.meta))?;
    println!("{} ({:.2} s)", tracks.summary(), started.elapsed().as_secs_f64());
    if let Some(path) = tracks_json {
        tracks.write_json(path)?;
    }
    Ok(())
}

pub fn perceive(
    video: &Path,
    manifest: &Path,
    out: &Path,
    camera: IntrinsicsSpec,
    mut config: PerceiveConfig,
    verbosity: Verbosity,
) -> Result<()> {
    let manifest = Manifest::load(manifest)?;
    config.intrinsics = given_intrinsics(video, camera)?;
    let summary = mocap::perceive::perceive(video, &manifest, out, &config)?;
    if verbosity != Verbosity::Quiet {
        eprintln!("{summary}");
    }
    Ok(())
}

/// `mocap VIDEO`.
#[allow(clippy::too_many_arguments)] // one per resolved setting of the job
pub fn capture(
    video: &Path,
    manifest: &Path,
    out: &Path,
    camera: IntrinsicsSpec,
    mut config: PerceiveConfig,
    fit: FitConfig,
    body_model: &Path,
    verbosity: Verbosity,
) -> Result<()> {
    let manifest = Manifest::load(manifest)?;
    // Refused before perception runs rather than after it.
    let has_depth = manifest.models.iter().any(|m| m.kind == Kind::Depth);
    if fit.optimize.floor_from == FloorFrom::Scene && !has_depth {
        bail!(
            "--floor-from scene needs a depth model, and {} has none (the floor then comes from the people)",
            manifest.path.display()
        );
    }
    config.intrinsics = given_intrinsics(video, camera)?;
    config.body_model = Some(body_model.to_owned());
    let bar = fit_progress_bar(&fit, verbosity);
    let report = |i: usize, _: &[(&'static str, f64)]| bar.set_position(i as u64 + 1);
    let capture = CaptureConfig { perceive: config, fit, force_perceive: false };
    let done = mocap::pipeline::capture(video, &manifest, body_model, out, &capture, Some(&report))?;
    bar.finish_and_clear();
    if verbosity != Verbosity::Quiet {
        if let Some(summary) = &done.perceived {
            eprintln!("{summary}");
        }
        if let Some(tracks) = &done.tracks {
            eprintln!("mocap: {}", tracks.summary());
        }
        eprintln!("{done}");
    }
    println!("wrote {} ({} people)", display_paths(&done.written), done.people.len());
    Ok(())
}

pub fn models_check(manifest: &Path, runtime: &RuntimeOptions) -> Result<()> {
    let manifest = Manifest::load(manifest)?;
    let reports = mocap::perceive::check_models(&manifest, runtime)?;
    for report in &reports {
        println!("{report}");
    }
    let failed = reports.iter().filter(|r| !r.ok).count();
    if failed > 0 {
        bail!("{failed} of {} model(s) do not fit the manifest", reports.len());
    }
    Ok(())
}

pub fn fit(
    observations: &Path,
    out: &Path,
    body_model: &Path,
    config: &FitConfig,
    verbosity: Verbosity,
) -> Result<()> {
    let model = BodyModel::load(body_model)?;
    let bar = fit_progress_bar(config, verbosity);
    let report = |i: usize, terms: &[(&'static str, f64)]| {
        bar.set_position(i as u64 + 1);
        let text: Vec<String> = terms.iter().map(|(n, v)| format!("{n} {v:.3e}")).collect();
        bar.set_message(text.join("  "));
    };
    let done = mocap::pipeline::fit_cache(observations, out, &model, config, Some(&report))?;
    bar.finish_and_clear();
    if verbosity != Verbosity::Quiet {
        eprintln!(
            "mocap: {}; {} fit of {} people in {:.2} s{}; wrote {}",
            done.tracks.summary(),
            if config.method == Method::Baseline { "baseline" } else { "full" },
            done.fitted.result.people.len(),
            done.seconds,
            on_device(&done.fitted),
            display_paths(&done.written)
        );
        match done.fitted.camera_pose() {
            Some(pose) => match done.fitted.feet_above_floor() {
                Some(feet) => eprintln!("mocap: floor: {pose}; {feet}"),
                None => eprintln!("mocap: floor: {pose}"),
            },
            None => eprintln!("mocap: floor: not found"),
        }
    }
    Ok(())
}

/// " on GPU <adapter>" when the full method ran on a GPU (result.json's provenance), else "".
fn on_device(fitted: &mocap::fit::Fitted) -> String {
    match fitted.result.provenance.get("device").and_then(|d| d.as_str()) {
        Some(device) if device != "cpu" => format!(" on GPU {device}"),
        _ => String::new(),
    }
}
