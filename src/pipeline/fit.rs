//! `mocap fit`: an observation cache → associate → fit → the run's files.

use std::path::{Path, PathBuf};
use std::time::Instant;

use super::{PipelineError, write_run};
use crate::associate::{AssociateConfig, Tracks, associate};
use crate::body::BodyModel;
use crate::fit::{FitConfig, Fitted, check_outputs, fit_with_progress, optimize::Progress};
use crate::observe::read_cache;

/// What a fit of a cache made.
pub struct FitRun {
    pub tracks: Tracks,
    pub fitted: Fitted,
    pub written: Vec<PathBuf>,
    /// From the association's start to the files written.
    pub seconds: f64,
}

/// Fits the cache in `observations` and writes the result, the scene and the default exports into
/// `out` ([`write_run`]; no overlay: the cache does not name its video). The result's timings
/// gain `total_s`, association and fit together. `progress` sees the fit's iterations.
pub fn fit_cache(
    observations: &Path,
    out: &Path,
    model: &BodyModel,
    config: &FitConfig,
    progress: Option<Progress<'_>>,
) -> Result<FitRun, PipelineError> {
    let obs = read_cache(observations)?;
    // An output that cannot be written fails now, not after the fit.
    check_outputs(out, config)?;
    let started = Instant::now();
    let tracks = associate(&obs, model, &AssociateConfig::for_fit(&obs.meta, config.regressor_betas))?;
    let mut fitted = fit_with_progress(&obs, &tracks, model, config, progress)?;
    fitted.result.timings.insert("total_s".into(), serde_json::json!(started.elapsed().as_secs_f64()));
    let written = write_run(out, &fitted, model, None)?;
    Ok(FitRun { tracks, fitted, written, seconds: started.elapsed().as_secs_f64() })
}
