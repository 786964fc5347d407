//! Wavefront OBJ export of a posed body, for looking at it in any 3D viewer.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use glam::DVec3;

use super::BodyError;

/// Writes vertices and triangles (1-based indices) to `path`, through a temporary file renamed
/// into place, so an existing file is never left half-written.
pub fn write_obj(path: &Path, vertices: &[DVec3], faces: &[[u32; 3]]) -> Result<(), BodyError> {
    let write_error = |source| BodyError::Write { path: path.to_owned(), source };
    let partial = path.with_extension(format!("obj.partial-{}", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let mut out = BufWriter::new(File::create(&partial)?);
        writeln!(out, "# mocap posed body: {} vertices, {} triangles, metres", vertices.len(), faces.len())?;
        for v in vertices {
            writeln!(out, "v {:.6} {:.6} {:.6}", v.x, v.y, v.z)?;
        }
        for f in faces {
            writeln!(out, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1)?;
        }
        out.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        std::fs::rename(&partial, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    result.map_err(write_error)
}
