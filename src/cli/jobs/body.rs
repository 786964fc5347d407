//! `mocap body info` and `mocap body obj`: a body model file checked and described, or posed.

use std::io::Write;
use std::path::Path;

use anyhow::{Result, bail};

use mocap::body::{self, BodyModel, BodyParams, JointSet, Vertices};

use crate::cli::UsageError;
use crate::cli::config::{ShapeChoice, Verbosity};

pub fn info(file: &Path, json: bool) -> Result<()> {
    let model = BodyModel::load(file)?;
    let zero = vec![0.0; model.num_betas()];
    let keypoints = match (model.keypoint_regressor(), JointSet::coco17(&model)) {
        (Some(r), _) => format!("own regressor, {} keypoints (COCO-17 first)", r.num_rows()),
        (None, Ok(_)) => "COCO-17 from SMPL joints and named face vertices".to_owned(),
        (None, Err(_)) => "none: COCO-17 unavailable for this model".to_owned(),
    };
    let presets: Vec<_> = model
        .presets
        .iter()
        .map(|p| (p.name.clone(), model.height_m(&p.betas), p.height_m, p.years))
        .collect();
    let mut out = std::io::stdout().lock();
    if json {
        let value = serde_json::json!({
            "file": file,
            "name": model.name,
            "sha256": model.sha256,
            "vertices": model.num_vertices(),
            "triangles": model.faces.len(),
            "joints": body::NUM_JOINTS,
            "betas": model.num_betas(),
            "pose_correctives": model.has_pose_correctives(),
            "skinning_influences": model.skinning().nnz(),
            "keypoints": keypoints,
            "mean_shape_height_m": model.height_m(&zero),
            "presets": presets.iter().map(|(name, h, stored, years)| serde_json::json!({
                "name": name, "height_m": h, "stored_height_m": stored, "years": years,
            })).collect::<Vec<_>>(),
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&value)?)?;
        return Ok(());
    }
    let row = |out: &mut dyn Write, key: &str, value: String| writeln!(out, "{key:<12}{value}");
    row(&mut out, "model", format!("{} ({})", model.name, file.display()))?;
    row(&mut out, "sha256", model.sha256.clone())?;
    row(&mut out, "mesh", format!("{} vertices, {} triangles", model.num_vertices(), model.faces.len()))?;
    row(
        &mut out,
        "skeleton",
        format!(
            "{} joints (SMPL tree), {:.2} skinning influences per vertex",
            body::NUM_JOINTS,
            model.skinning().nnz() as f64 / model.num_vertices() as f64
        ),
    )?;
    row(&mut out, "shape", format!("{} coefficients", model.num_betas()))?;
    let correctives = if model.has_pose_correctives() { "207 pose correctives" } else { "none (plain LBS)" };
    row(&mut out, "correctives", correctives.to_owned())?;
    row(&mut out, "keypoints", keypoints)?;
    row(&mut out, "height", format!("{:.3} m (mean shape, rest pose)", model.height_m(&zero)))?;
    for (name, height, _, years) in &presets {
        let years = years.map(|y| format!(", {y:.0} y")).unwrap_or_default();
        row(&mut out, "preset", format!("{name:<14} {height:.3} m{years}"))?;
    }
    row(&mut out, "valid", "yes".to_owned())?;
    Ok(())
}

pub fn obj(
    file: &Path,
    out: &Path,
    shape: &ShapeChoice,
    pose: &[f64],
    decimate: Option<f64>,
    verbosity: Verbosity,
) -> Result<()> {
    let model = BodyModel::load(file)?;
    let betas = match shape {
        ShapeChoice::Preset(name) => match model.preset(name) {
            Some(p) => p.betas.clone(),
            None => {
                let names: Vec<_> = model.presets.iter().map(|p| p.name.as_str()).collect();
                bail!(UsageError(format!(
                    "{}: no preset {name:?}; it has {}",
                    file.display(),
                    if names.is_empty() { "none".to_owned() } else { names.join(", ") }
                )));
            }
        },
        ShapeChoice::Betas(b) if b.len() > model.num_betas() => {
            bail!(UsageError(format!("{} betas given, the model has {}", b.len(), model.num_betas())))
        }
        ShapeChoice::Betas(b) => b.clone(),
    };
    let params = BodyParams { betas: &betas, pose, scale: 1.0, transl: glam::DVec3::ZERO };
    let mesh =
        decimate.map_or_else(|| body::RenderMesh::full(&model), |cell_m| body::decimate(&model, cell_m));
    let posed = model.forward(&params, Vertices::Subset(&mesh.vertices));
    body::write_obj(out, &posed.vertices, &mesh.faces)?;
    if verbosity != Verbosity::Quiet {
        eprintln!(
            "mocap: wrote {} ({} vertices, {} triangles)",
            out.display(),
            posed.vertices.len(),
            mesh.faces.len()
        );
    }
    Ok(())
}
