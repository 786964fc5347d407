//! A run's files — the result, the scene and the default exports — written as one set.

use std::path::{Path, PathBuf};

use super::PipelineError;
use crate::body::BodyModel;
use crate::fit::{FitError, Fitted};

/// The files a run writes beside its result: `result.json`, `scene.ply` and every export.
const RUN_OUTPUTS: [&str; 6] =
    ["result.json", "scene.ply", "motion.glb", "capture.npz", "topview.png", "overlay.mp4"];

/// Whether `name` in an output directory is something `mocap VIDEO` or `mocap fit` writes there
/// (the observation cache, the result, the scene, the exports, the energy log).
pub fn is_run_output(name: &str) -> bool {
    RUN_OUTPUTS.contains(&name)
        || name == "obs"
        || name == "energies.csv"
        || name
            .strip_prefix("person_")
            .and_then(|n| n.strip_suffix(".bvh"))
            .is_some_and(|id| id.parse::<usize>().is_ok())
}

/// Writes a fit's result, scene and default exports (the overlay when `video` is the result's and
/// someone is in it) into `out` as one set: all are written into a hidden directory first and
/// moved into place together, so a failure leaves the previous run's files as they were. Files of
/// an earlier run that this one does not make (a scene, an overlay, another person's BVH) are
/// removed, so nothing stale sits beside the new result.
pub fn write_run(
    out: &Path,
    fitted: &Fitted,
    model: &BodyModel,
    video: Option<&Path>,
) -> Result<Vec<PathBuf>, PipelineError> {
    use crate::export::{ExportSources, Format};
    // Nobody to draw: no overlay (the result has no frames to lay over the video).
    let video = video.filter(|_| !fitted.result.people.is_empty());
    let scene = fitted.scene_cloud();
    let sources = ExportSources { scene: scene.as_ref(), video };
    let formats = Format::defaults(video.is_some());
    crate::export::check_exports(&fitted.result, model, &formats, &sources)?;
    let write = |source| crate::export::ResultError::Write { path: out.to_owned(), source };
    let staging = crate::atomic::Staging::new(out).map_err(|e| FitError::from(write(e)))?;
    let mut names = crate::fit::write_outputs_into(&staging, fitted)?;
    names.extend(crate::export::write_exports_into(&staging, &fitted.result, model, &formats, &sources)?);
    let written = staging
        .publish(&names)
        .map_err(|(path, source)| FitError::from(crate::export::ResultError::Write { path, source }))?;
    for stale in RUN_OUTPUTS.iter().filter(|n| !names.iter().any(|m| m == *n)) {
        let _ = std::fs::remove_file(out.join(stale));
    }
    crate::export::remove_other_bvh(out, &[Format::Bvh], &names);
    Ok(written)
}

/// "DIR: a, b, c" when the files share a directory (as a run's outputs do), else the paths.
pub fn display_paths(paths: &[PathBuf]) -> String {
    let parent = paths.first().and_then(|p| p.parent());
    match parent.filter(|dir| paths.len() > 1 && paths.iter().all(|p| p.parent() == Some(*dir))) {
        Some(dir) => {
            let names: Vec<String> = paths
                .iter()
                .filter_map(|p| p.file_name())
                .map(|n| n.to_string_lossy().into_owned())
                .collect();
            format!("{}: {}", dir.display(), names.join(", "))
        }
        None => paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "),
    }
}
