//! Wavefront OBJ export of a posed body, for looking at it in any 3D viewer.

use std::path::Path;

use glam::DVec3;

use super::BodyError;

/// Writes vertices and triangles (1-based indices) to `path`, atomically (`crate::atomic`).
pub fn write_obj(path: &Path, vertices: &[DVec3], faces: &[[u32; 3]]) -> Result<(), BodyError> {
    crate::atomic::write_with(path, |out| {
        writeln!(out, "# mocap posed body: {} vertices, {} triangles, metres", vertices.len(), faces.len())?;
        for v in vertices {
            writeln!(out, "v {:.6} {:.6} {:.6}", v.x, v.y, v.z)?;
        }
        for f in faces {
            writeln!(out, "f {} {} {}", f[0] + 1, f[1] + 1, f[2] + 1)?;
        }
        Ok(())
    })
    .map_err(|source| BodyError::Write { path: path.to_owned(), source })
}
