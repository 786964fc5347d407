//! `mocap demo`: the built-in synthetic family scene (no downloads), associated once and fitted
//! by the baseline and the full method, each scored against the scene's truth.
//!
//! ```text
//! OUT/obs/, OUT/gt.json, OUT/video.mp4   the synthetic scene
//! OUT/baseline/                          the baseline's result.json and scene.ply
//! OUT/full/                              the full method's result with every export
//! ```

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::{PipelineError, display_paths, write_run};
use crate::associate::{AssociateConfig, associate};
use crate::body::BodyModel;
use crate::eval::{Metrics, PersonMetrics, evaluate};
use crate::fit::{FitConfig, Method, fit, write_outputs};
use crate::gpu::DeviceChoice;
use crate::observe::read_cache;
use crate::synth::{SynthConfig, SynthSummary, Truth, synthesize};
use crate::video::{VideoInfo, probe};

/// What the demo made and how each method scored.
pub struct DemoReport {
    pub synth: SynthSummary,
    pub video: PathBuf,
    pub video_info: VideoInfo,
    pub observations: PathBuf,
    pub frames: usize,
    pub poses: usize,
    pub bodies: usize,
    /// `[T, H, W]` of the depth and the masks, when the cache has them.
    pub depth_dim: Option<[usize; 3]>,
    pub masks_dim: Option<[usize; 3]>,
    pub truth: PathBuf,
    pub association: String,
    /// The baseline's fit, then the full method's.
    pub fits: [DemoFit; 2],
}

/// One method's fit in the demo.
pub struct DemoFit {
    pub name: &'static str,
    pub written: Vec<PathBuf>,
    pub seconds: f64,
    pub metrics: Metrics,
    /// Where the fit ran (result.json's `provenance.device`; none for the baseline).
    pub device: Option<String>,
}

/// Runs the demo into `out`; `synthesized` sees the scene as soon as it is written (the fits
/// take longer). The scene always has its video: the full fit's overlay is drawn on it.
pub fn run(
    out: &Path,
    config: &SynthConfig,
    model: &BodyModel,
    device: DeviceChoice,
    synthesized: &mut dyn FnMut(&SynthSummary),
) -> Result<DemoReport, PipelineError> {
    let config = SynthConfig { video: true, ..config.clone() };
    let synth = synthesize(out, &config, model)?;
    synthesized(&synth);
    let video = synth.video.clone().ok_or_else(|| PipelineError::Input {
        path: out.to_owned(),
        reason: "the demo writes a video".into(),
    })?;
    let video_info = probe(&video)?;
    let observations = out.join("obs");
    let obs = read_cache(&observations)?;
    let tracks = associate(&obs, model, &AssociateConfig::for_cache(&obs.meta))?;
    let truth_path = out.join("gt.json");
    let truth = Truth::read(&truth_path)?;
    let fit_with = |name: &'static str, method: Method| -> Result<DemoFit, PipelineError> {
        let started = Instant::now();
        let fitted = fit(&obs, &tracks, model, &FitConfig { method, device, ..Default::default() })?;
        // The full fit with every export, the overlay drawn on the demo's own video.
        let written = match method {
            Method::Full => write_run(&out.join(name), &fitted, model, Some(&video))?,
            Method::Baseline => write_outputs(&out.join(name), &fitted)?,
        };
        let seconds = started.elapsed().as_secs_f64();
        let device = fitted.result.provenance.get("device").and_then(|d| d.as_str()).map(str::to_owned);
        Ok(DemoFit { name, written, seconds, metrics: evaluate(&fitted.result, &truth, model), device })
    };
    let fits = [fit_with("baseline", Method::Baseline)?, fit_with("full", Method::Full)?];
    Ok(DemoReport {
        video,
        video_info,
        frames: obs.meta.num_frames,
        poses: obs.detections.iter().map(|f| f.poses.len()).sum(),
        bodies: obs.detections.iter().map(|f| f.bodies.len()).sum(),
        depth_dim: obs.depth.as_ref().map(|d| <[usize; 3]>::from(d.dim())),
        masks_dim: obs.masks.as_ref().map(|m| <[usize; 3]>::from(m.dim())),
        observations,
        truth: truth_path,
        association: tracks.summary(),
        synth,
        fits,
    })
}

/// One person of the truth under both methods: (preset, baseline's value, full method's value).
/// People are matched by their truth id, not by their place in each list, so a metrics list in
/// another order (or missing someone) cannot pair one person's baseline with another's full fit;
/// someone missing from the full method's list reads NaN.
pub fn compare_people(
    baseline: &[PersonMetrics],
    full: &[PersonMetrics],
    value: impl Fn(&PersonMetrics) -> f64,
) -> Vec<(String, f64, f64)> {
    baseline
        .iter()
        .map(|b| {
            let f = full.iter().find(|f| f.truth_id == b.truth_id).map_or(f64::NAN, &value);
            (b.preset.clone(), value(b), f)
        })
        .collect()
}

impl fmt::Display for DemoReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let info = &self.video_info;
        writeln!(
            f,
            "demo video {}: {}x{}, {:.0} fps, {} frames",
            self.video.display(),
            info.width,
            info.height,
            info.fps,
            info.frame_count
        )?;
        writeln!(
            f,
            "observations {}: {} frames, {} 2D poses, {} regressor bodies, depth {:?}, masks {:?}",
            self.observations.display(),
            self.frames,
            self.poses,
            self.bodies,
            self.depth_dim,
            self.masks_dim,
        )?;
        writeln!(f, "truth {}", self.truth.display())?;
        writeln!(f, "association: {}", self.association)?;
        for fit in &self.fits {
            writeln!(
                f,
                "{} fit written to {} in {:.1} s{}",
                fit.name,
                display_paths(&fit.written),
                fit.seconds,
                fit.device.as_ref().map_or_else(String::new, |d| format!(" on {d}"))
            )?;
        }
        let [baseline, full] = [&self.fits[0].metrics, &self.fits[1].metrics];
        writeln!(f, "\n{:<30}{:>11}{:>11}", "against the truth", "baseline", "full")?;
        let mut line = |label: &str, b: f64, v: f64| writeln!(f, "{label:<30}{b:>11.1}{v:>11.1}");
        let both = |value: &dyn Fn(&Metrics) -> f64| (value(baseline), value(full));
        for (label, (b, v)) in [
            ("MRPE (mm)", both(&|m| m.mrpe_mm)),
            ("MPJPE rel. (mm)", both(&|m| m.mpjpe_rel_mm)),
            ("PCK rel. @150 (%)", both(&|m| 100.0 * m.pck_rel_150)),
            ("root recall @25 (%)", both(&|m| 100.0 * m.root_recall_25)),
            ("root AP @25 (%)", both(&|m| 100.0 * m.root_ap_25)),
            ("e_smooth (mm)", both(&|m| m.e_smooth_mm)),
        ] {
            line(label, b, v)?;
        }
        for (preset, b, v) in compare_people(&baseline.people, &full.people, |p| p.height_error_pct) {
            line(&format!("height error {preset} (%)"), b, v)?;
        }
        write!(f, "(`mocap bench fit` compares over scenes, seeds and ablations)")
    }
}
