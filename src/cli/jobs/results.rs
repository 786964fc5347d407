//! Jobs on a written result: `export` (files other tools open) and `eval` (against a synthetic
//! scene's truth).

use std::path::Path;

use anyhow::{Result, bail};

use mocap::body::BodyModel;
use mocap::export::{CaptureResult, ExportSources, Format};
use mocap::pipeline::display_paths;

pub fn export(
    result: &Path,
    formats: &[Format],
    out: &Path,
    body_model: &Path,
    no_scene: bool,
    video: Option<&Path>,
) -> Result<()> {
    let model = BodyModel::load(body_model)?;
    let scene_path = result.with_file_name("scene.ply");
    let result = CaptureResult::read(result)?;
    // motion.glb carries the scene beside the result unless told not to.
    let scene = match no_scene || !formats.contains(&Format::Glb) || !scene_path.is_file() {
        true => None,
        false => Some(mocap::export::ply::read_ply(&scene_path)?),
    };
    let sources = ExportSources { scene: scene.as_ref(), video };
    let written = mocap::export::write_exports(&result, &model, formats, &sources, out)?;
    println!("wrote {}", display_paths(&written));
    Ok(())
}

pub fn eval(result: &Path, gt: &Path, json: bool, body_model: &Path) -> Result<()> {
    let model = BodyModel::load(body_model)?;
    let result = CaptureResult::read(result)?;
    let truth = mocap::synth::Truth::read(gt)?;
    // A result of another scene or length would be scored against frames it never saw.
    let last = result.people.iter().filter_map(|p| p.frames.last()).max();
    if let Some(&last) = last.filter(|&&t| t >= truth.frames.len()) {
        bail!(
            "{}: the result has frame {last}, the truth {} only {} frames: not this scene's result",
            gt.display(),
            truth.scene,
            truth.frames.len()
        );
    }
    let metrics = mocap::eval::evaluate(&result, &truth, &model);
    if json {
        println!("{}", serde_json::to_string_pretty(&metrics)?);
    } else {
        print!("{metrics}");
    }
    Ok(())
}
