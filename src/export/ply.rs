//! `scene.ply`: a point cloud as binary little-endian PLY, the format every point-cloud viewer
//! (MeshLab, CloudCompare, Blender, Open3D) reads.
//!
//! ```text
//! ply
//! format binary_little_endian 1.0
//! comment mocap scene point cloud, camera frame (OpenCV axes: x right, y down, z forward), metres
//! element vertex N
//! property float x          \
//! property float y           | 12 bytes, f32 little-endian
//! property float z          /
//! property uchar red        \
//! property uchar green       | 3 bytes, only when colours are given
//! property uchar blue       /
//! end_header
//! ```
//! followed by N records of 12 (or 15) bytes. Coordinates are stored as f32: a millimetre at
//! 100 m is well within its 24-bit mantissa.
//!
//! The observation cache keeps no RGB, so the scene has no colours of its own; [`height_colors`]
//! gives each point a colour by its height along gravity instead, which shows the floor, the
//! furniture and the walls apart at a glance.

use std::io::Read;
use std::path::{Path, PathBuf};

use glam::DVec3;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum PlyError {
    #[error("{}: cannot write", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {points} points but {colors} colours", path.display())]
    ColorCount { path: PathBuf, points: usize, colors: usize },
    #[error("{}: cannot read", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not a point cloud as mocap writes it: {reason}", path.display())]
    Format { path: PathBuf, reason: String },
}

const COMMENT: &str =
    "comment mocap scene point cloud, camera frame (OpenCV axes: x right, y down, z forward), metres";

/// Writes `points` (metres) with optional per-point `colors` to `path`, atomically (a failed
/// write leaves any previous file untouched and nothing half-written behind).
pub fn write_ply(path: &Path, points: &[DVec3], colors: Option<&[[u8; 3]]>) -> Result<(), PlyError> {
    if let Some(c) = colors
        && c.len() != points.len()
    {
        return Err(PlyError::ColorCount { path: path.to_owned(), points: points.len(), colors: c.len() });
    }
    crate::atomic::write_with(path, |out| {
        let mut header =
            format!("ply\nformat binary_little_endian 1.0\n{COMMENT}\nelement vertex {}\n", points.len());
        header.push_str("property float x\nproperty float y\nproperty float z\n");
        if colors.is_some() {
            header.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
        }
        header.push_str("end_header\n");
        out.write_all(header.as_bytes())?;
        // One record at a time into a reused buffer; `out` is buffered by `write_with`.
        let mut record = [0u8; 15];
        let size = if colors.is_some() { 15 } else { 12 };
        for (i, p) in points.iter().enumerate() {
            for (a, v) in [p.x, p.y, p.z].into_iter().enumerate() {
                record[4 * a..4 * a + 4].copy_from_slice(&(v as f32).to_le_bytes());
            }
            if let Some(c) = colors {
                record[12..15].copy_from_slice(&c[i]);
            }
            out.write_all(&record[..size])?;
        }
        Ok(())
    })
    .map_err(|source| PlyError::Write { path: path.to_owned(), source })
}

/// A point cloud read back from a file in exactly the layout [`write_ply`] writes (binary
/// little-endian, float x y z, optionally uchar red green blue); anything else is refused.
#[derive(Debug, Clone, PartialEq)]
pub struct PlyCloud {
    pub points: Vec<DVec3>,
    pub colors: Option<Vec<[u8; 3]>>,
}

/// Reads a file written by [`write_ply`].
pub fn read_ply(path: &Path) -> Result<PlyCloud, PlyError> {
    let bytes = std::fs::read(path).map_err(|source| PlyError::Read { path: path.to_owned(), source })?;
    let bad = |reason: String| PlyError::Format { path: path.to_owned(), reason };
    const END: &[u8] = b"end_header\n";
    let end =
        bytes.windows(END.len()).position(|w| w == END).ok_or_else(|| bad("no end_header line".into()))?
            + END.len();
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| bad("the header is not text".into()))?;
    let mut lines = header.lines().filter(|l| !l.starts_with("comment"));
    if lines.next() != Some("ply") || lines.next() != Some("format binary_little_endian 1.0") {
        return Err(bad("expected a binary little-endian PLY".into()));
    }
    let count: usize = lines
        .next()
        .and_then(|l| l.strip_prefix("element vertex "))
        .and_then(|n| n.parse().ok())
        .ok_or_else(|| bad("expected `element vertex N`".into()))?;
    let properties: Vec<&str> = lines.take_while(|l| *l != "end_header").collect();
    let xyz = ["property float x", "property float y", "property float z"];
    let rgb = ["property uchar red", "property uchar green", "property uchar blue"];
    let with_colors = if properties == xyz {
        false
    } else if properties.len() == 6 && properties[..3] == xyz && properties[3..] == rgb {
        true
    } else {
        return Err(bad(format!("unexpected vertex properties {properties:?}")));
    };
    let size = if with_colors { 15 } else { 12 };
    let mut body = &bytes[end..];
    if body.len() != count * size {
        return Err(bad(format!(
            "{count} vertices need {} bytes, the file has {}",
            count * size,
            body.len()
        )));
    }
    let mut points = Vec::with_capacity(count);
    let mut colors = with_colors.then(|| Vec::with_capacity(count));
    let mut record = [0u8; 15];
    for _ in 0..count {
        body.read_exact(&mut record[..size])
            .map_err(|source| PlyError::Read { path: path.to_owned(), source })?;
        let f = |a: usize| {
            f64::from(f32::from_le_bytes([record[a], record[a + 1], record[a + 2], record[a + 3]]))
        };
        points.push(DVec3::new(f(0), f(4), f(8)));
        if let Some(c) = colors.as_mut() {
            c.push([record[12], record[13], record[14]]);
        }
    }
    Ok(PlyCloud { points, colors })
}

/// A colour per point by its height along gravity (`gravity` points down, any length): the
/// lowest 2 % of the points are dark blue, the highest 2 % yellow, through teal and green (a
/// viridis-like ramp, readable also in grey and by most colour-blind viewers). The 2nd and 98th
/// percentiles bound the ramp so that a few stray points do not flatten it.
pub fn height_colors(points: &[DVec3], gravity: DVec3) -> Vec<[u8; 3]> {
    let up = -gravity.normalize_or(DVec3::Y);
    let heights: Vec<f64> = points.iter().map(|p| up.dot(*p)).collect();
    if heights.is_empty() {
        return Vec::new();
    }
    let mut sorted = heights.clone();
    let n = sorted.len();
    let lo = *sorted.select_nth_unstable_by(n / 50, f64::total_cmp).1;
    let hi = *sorted.select_nth_unstable_by(n - 1 - n / 50, f64::total_cmp).1;
    let span = (hi - lo).max(1e-9);
    heights.iter().map(|h| ramp(((h - lo) / span).clamp(0.0, 1.0))).collect()
}

/// Viridis-like stops, linearly interpolated; `t` in [0, 1].
fn ramp(t: f64) -> [u8; 3] {
    const STOPS: [[f64; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = t * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [0, 1, 2].map(|k| (a[k] + (b[k] - a[k]) * f).round() as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud() -> Vec<DVec3> {
        (0..100)
            .map(|i| DVec3::new(0.01 * i as f64, 1.6 - 0.02 * i as f64, 2.0 + 0.5 * (i % 7) as f64))
            .collect()
    }

    #[test]
    fn points_and_colours_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.ply");
        let points = cloud();
        let colors = height_colors(&points, DVec3::Y);
        write_ply(&path, &points, Some(&colors)).unwrap();
        let back = read_ply(&path).unwrap();
        assert_eq!(back.colors.as_deref(), Some(&colors[..]));
        assert_eq!(back.points.len(), points.len());
        for (a, b) in back.points.iter().zip(&points) {
            assert!((*a - *b).abs().max_element() < 1e-6, "{a} vs {b}");
        }
        // Without colours: 12 bytes a point after the header.
        write_ply(&path, &points, None).unwrap();
        let back = read_ply(&path).unwrap();
        assert!(back.colors.is_none() && back.points.len() == 100);
        let bytes = std::fs::read(&path).unwrap();
        let header = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        assert_eq!(bytes.len() - header, 100 * 12);
        // Nothing but the file in the directory: the partial file was renamed.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_colour_count_mismatch_is_an_error_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scene.ply");
        let error = write_ply(&path, &cloud(), Some(&[[0, 0, 0]; 3])).unwrap_err();
        assert!(matches!(error, PlyError::ColorCount { points: 100, colors: 3, .. }), "{error}");
        assert!(error.to_string().contains("scene.ply"));
        assert!(!path.exists());
        std::fs::write(&path, b"ply\nformat ascii 1.0\nend_header\n").unwrap();
        assert!(matches!(read_ply(&path), Err(PlyError::Format { .. })));
    }

    #[test]
    fn height_colours_run_from_low_to_high_along_gravity() {
        let points = cloud();
        // y down: the last point is the highest.
        let colors = height_colors(&points, DVec3::Y * 9.81);
        assert_eq!(colors[0], ramp(0.0));
        assert_eq!(colors[99], ramp(1.0));
        let brightness = |c: [u8; 3]| c.iter().map(|&v| u32::from(v)).sum::<u32>();
        assert!(
            brightness(colors[99]) > brightness(colors[50]) && brightness(colors[50]) > brightness(colors[0])
        );
        assert!(height_colors(&[], DVec3::Y).is_empty());
    }
}
