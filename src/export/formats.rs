//! `mocap export`: which files a result becomes, written as a set. Every file is made in a hidden
//! directory beside the outputs and moved into place only once all of them are written, so a
//! failure leaves the earlier exports as they were and nothing half-written.

use std::path::{Path, PathBuf};

use super::{CaptureResult, ExportError};
use crate::body::BodyModel;

/// One export format (DESIGN §3.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `capture.npz`: SMPL-style arrays for Python (`export::npz`).
    Npz,
}

impl Format {
    pub const ALL: [Format; 1] = [Format::Npz];

    pub fn parse(name: &str) -> Result<Self, String> {
        match name {
            "npz" => Ok(Self::Npz),
            "glb" | "bvh" | "overlay" | "topview" => {
                Err(format!("export format {name:?} is not implemented yet; available: npz"))
            }
            _ => Err(format!("unknown export format {name:?}; available: npz")),
        }
    }

    pub fn file_name(self) -> &'static str {
        match self {
            Self::Npz => "capture.npz",
        }
    }
}

/// Writes `formats` of `result` into `out` (created when missing) and returns the paths. The
/// result must have been made with `model` (same sha256).
pub fn write_exports(
    result: &CaptureResult,
    model: &BodyModel,
    formats: &[Format],
    out: &Path,
) -> Result<Vec<PathBuf>, ExportError> {
    if result.body_model.sha256 != model.sha256 {
        return Err(ExportError::BodyModel {
            result: result.body_model.name.clone(),
            given: model.name.clone(),
        });
    }
    std::fs::create_dir_all(out).map_err(|source| ExportError::Write { path: out.to_owned(), source })?;
    let staging = out.join(format!(".mocap-export.{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&staging);
    std::fs::create_dir(&staging).map_err(|source| ExportError::Write { path: out.to_owned(), source })?;
    let written = (|| {
        for format in formats {
            let path = staging.join(format.file_name());
            match format {
                Format::Npz => super::npz::write_npz(&path, result, model)?,
            }
        }
        formats
            .iter()
            .map(|format| {
                let target = out.join(format.file_name());
                std::fs::rename(staging.join(format.file_name()), &target)
                    .map(|()| target.clone())
                    .map_err(|source| ExportError::Write { path: target, source })
            })
            .collect::<Result<Vec<_>, _>>()
    })();
    let _ = std::fs::remove_dir_all(&staging);
    written
}
