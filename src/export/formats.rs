//! `mocap export`: which files a result becomes, written as a set. Every file is made in a hidden
//! directory beside the outputs (`atomic::Staging`) and moved into place only once all of them are
//! written, so a failure leaves the earlier exports as they were and nothing half-written.

use std::path::{Path, PathBuf};

use super::ply::PlyCloud;
use super::{CaptureResult, ExportError};
use crate::atomic::Staging;
use crate::body::BodyModel;

/// One export format (DESIGN §3.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `motion.glb`: skinned, animated bodies, the camera and the scene (`export::glb`).
    Glb,
    /// `person_<id>.bvh`: one skeleton and its motion per person (`export::bvh`).
    Bvh,
    /// `capture.npz`: SMPL-style arrays for Python (`export::npz`).
    Npz,
    /// `topview.png`: everyone's path on the floor from above (`export::topview`).
    Topview,
    /// `overlay.mp4`: the bodies drawn over the video (`export::overlay`); needs the video.
    Overlay,
}

/// What the exports draw on besides the result.
#[derive(Debug, Clone, Copy, Default)]
pub struct ExportSources<'a> {
    /// The static scene (scene.ply) for motion.glb's points; `None` leaves them out.
    pub scene: Option<&'a PlyCloud>,
    /// The video the result was made from, for overlay.mp4.
    pub video: Option<&'a Path>,
}

impl Format {
    /// Every format, in the order they are written.
    pub const ALL: [Format; 5] = [Format::Glb, Format::Bvh, Format::Npz, Format::Topview, Format::Overlay];

    /// What `mocap VIDEO`, `mocap fit` and the demo write: everything, the overlay only when the
    /// video is at hand.
    pub fn defaults(video_known: bool) -> Vec<Format> {
        Self::ALL.into_iter().filter(|f| video_known || *f != Format::Overlay).collect()
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Glb => "glb",
            Self::Bvh => "bvh",
            Self::Npz => "npz",
            Self::Topview => "topview",
            Self::Overlay => "overlay",
        }
    }

    pub fn parse(name: &str) -> Result<Self, String> {
        let available = Self::ALL.map(Self::name).join(", ");
        Self::ALL
            .into_iter()
            .find(|f| f.name() == name)
            .ok_or_else(|| format!("unknown export format {name:?}; available: {available}"))
    }

    /// The files this format makes of `result`.
    pub fn file_names(self, result: &CaptureResult) -> Vec<String> {
        match self {
            Self::Glb => vec!["motion.glb".into()],
            Self::Bvh => result.people.iter().map(|p| super::bvh::bvh_file_name(p.id)).collect(),
            Self::Npz => vec!["capture.npz".into()],
            Self::Topview => vec!["topview.png".into()],
            Self::Overlay => vec!["overlay.mp4".into()],
        }
    }
}

/// Refuses, before anything is written, a result made with another body model than `model`
/// (sha256) and an overlay without its video or on another video (size, frame count, rate).
pub fn check_exports(
    result: &CaptureResult,
    model: &BodyModel,
    formats: &[Format],
    sources: &ExportSources<'_>,
) -> Result<(), ExportError> {
    if result.body_model.sha256 != model.sha256 {
        return Err(ExportError::BodyModel {
            result: result.body_model.name.clone(),
            given: model.name.clone(),
        });
    }
    if formats.contains(&Format::Overlay) {
        super::overlay::check_video(result, sources.video.ok_or(ExportError::NoVideo)?)?;
    }
    Ok(())
}

/// Writes `formats` of `result` into `out` (created when missing) as one set and returns the
/// paths; BVH files of people this result does not have (an earlier run's) are removed. The
/// result must have been made with `model` (same sha256) and the overlay's video must be the
/// result's (size, frame count, frame rate): both are checked before anything is written.
pub fn write_exports(
    result: &CaptureResult,
    model: &BodyModel,
    formats: &[Format],
    sources: &ExportSources<'_>,
    out: &Path,
) -> Result<Vec<PathBuf>, ExportError> {
    check_exports(result, model, formats, sources)?;
    let staging = Staging::new(out).map_err(|source| ExportError::Write { path: out.to_owned(), source })?;
    let names = write_exports_into(&staging, result, model, formats, sources)?;
    let written = staging.publish(&names).map_err(|(path, source)| ExportError::Write { path, source })?;
    remove_other_bvh(out, formats, &names);
    Ok(written)
}

/// Writes the exports into `staging` (after [`check_exports`]) and returns the names to publish.
pub fn write_exports_into(
    staging: &Staging,
    result: &CaptureResult,
    model: &BodyModel,
    formats: &[Format],
    sources: &ExportSources<'_>,
) -> Result<Vec<String>, ExportError> {
    let mut names = Vec::new();
    for &format in formats {
        match format {
            Format::Glb => super::glb::write_glb(&staging.path("motion.glb"), result, model, sources.scene)?,
            Format::Bvh => {
                for person in &result.people {
                    let path = staging.path(&super::bvh::bvh_file_name(person.id));
                    super::bvh::write_bvh(&path, result, person, model)?;
                }
            }
            Format::Npz => super::npz::write_npz(&staging.path("capture.npz"), result, model)?,
            Format::Topview => super::topview::write_topview(&staging.path("topview.png"), result, model)?,
            Format::Overlay => {
                let video = sources.video.ok_or(ExportError::NoVideo)?;
                super::overlay::write_overlay(&staging.path("overlay.mp4"), result, model, video)?
            }
        }
        names.extend(format.file_names(result));
    }
    Ok(names)
}

/// After a set with BVH files is published: the `person_<id>.bvh` in `out` that are not in it
/// belong to an earlier run's people and would be taken for this run's.
pub fn remove_other_bvh(out: &Path, formats: &[Format], names: &[String]) {
    if !formats.contains(&Format::Bvh) {
        return;
    }
    let Ok(entries) = std::fs::read_dir(out) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let ours = name
            .strip_prefix("person_")
            .and_then(|n| n.strip_suffix(".bvh"))
            .is_some_and(|id| id.parse::<usize>().is_ok());
        if ours && !names.contains(&name) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}
