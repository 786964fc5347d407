#![allow(dead_code)] // each test binary uses its own part of these helpers
//! What several integration tests build on: the open body model and a short fitted capture.

use std::path::{Path, PathBuf};

use mocap::associate::{AssociateConfig, associate};
use mocap::body::BodyModel;
use mocap::export::CaptureResult;
use mocap::fit::{FitConfig, fit};
use mocap::observe::read_cache;
use mocap::synth::{SynthConfig, synthesize};

pub fn model() -> BodyModel {
    BodyModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/body/open-body.npz")).unwrap()
}

/// A short fit of the family scene (with depth, so it has a floor from the scene cloud).
pub fn fitted_result(model: &BodyModel) -> CaptureResult {
    let dir = tempfile::tempdir().unwrap();
    fitted_in(dir.path(), model, false)
}

/// The same fit with the scene's video, which stays in `dir` (video.mp4).
pub fn fitted_with_video(dir: &Path, model: &BodyModel) -> CaptureResult {
    fitted_in(dir, model, true)
}

fn fitted_in(dir: &Path, model: &BodyModel, video: bool) -> CaptureResult {
    let config = SynthConfig { frames: 24, video, ..SynthConfig::default() };
    synthesize(dir, &config, model).unwrap();
    let obs = read_cache(&dir.join("obs")).unwrap();
    let tracks = associate(&obs, model, &AssociateConfig::for_cache(&obs.meta)).unwrap();
    let mut config = FitConfig::default();
    config.optimize.iterations = 20;
    fit(&obs, &tracks, model, &config).unwrap().result
}

/// The same capture with person `index` gone from `gap` (they leave and come back).
pub fn with_gap(mut result: CaptureResult, index: usize, gap: std::ops::Range<usize>) -> CaptureResult {
    let p = &mut result.people[index];
    let keep: Vec<usize> = (0..p.frames.len()).filter(|&i| !gap.contains(&p.frames[i])).collect();
    p.frames = keep.iter().map(|&i| p.frames[i]).collect();
    p.pose = keep.iter().map(|&i| p.pose[i].clone()).collect();
    p.transl = keep.iter().map(|&i| p.transl[i]).collect();
    p.joints = keep.iter().map(|&i| p.joints[i].clone()).collect();
    p.scores.clear();
    if !p.observed.is_empty() {
        p.observed = keep.iter().map(|&i| p.observed[i]).collect();
    }
    result
}

/// `tests/fixtures/<relative>`: the real frames and golden tensors the real-model tests read
/// (copied from ../shared into the repository, so the tests can never pass by their absence).
pub fn fixture(relative: &str) -> PathBuf {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(relative);
    assert!(path.exists(), "{} is missing from the repository", path.display());
    path
}

/// The names in `dir`, sorted.
pub fn file_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}
