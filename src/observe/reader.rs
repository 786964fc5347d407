//! Reading and validating a cache.

use std::fs::{self, File};
use std::io::BufReader;
use std::path::{Path, PathBuf};

use ndarray::{Array3, Axis};
use ndarray_npy::{ReadNpyError, ReadNpyExt};
use serde_json::Value;

use super::types::{FORMAT, FrameDetections, Meta, Observations, VERSION};
use super::{CacheError, DEPTH_FILE, DETECTIONS_FILE, MASKS_FILE, META_FILE, validate};

/// Reads the cache in `dir`, checking everything DESIGN.md §3.1 promises: format and version,
/// frame counts, array shapes and types, value ranges, NaN/Inf, keypoint counts, body parameter
/// lengths and cross references. The first problem found is returned.
pub fn read_cache(dir: &Path) -> Result<Observations, CacheError> {
    if !dir.is_dir() {
        return Err(if dir.exists() {
            CacheError::Malformed { path: dir.to_owned(), reason: "is not a directory".into() }
        } else {
            CacheError::Missing { path: dir.to_owned() }
        });
    }
    let meta = read_meta(&dir.join(META_FILE))?;
    let detections = read_detections(&dir.join(DETECTIONS_FILE), &meta)?;

    let depth = optional(dir.join(DEPTH_FILE))
        .map(|path| {
            let depth = read_disparity(&path)?;
            check_frames(&path, depth.shape()[0], &meta)?;
            for (t, frame) in depth.axis_iter(Axis(0)).enumerate() {
                validate::depth_frame(&path, t, frame)?;
            }
            Ok::<_, CacheError>(depth)
        })
        .transpose()?;

    let masks = optional(dir.join(MASKS_FILE))
        .map(|path| {
            let masks: Array3<u8> = read_npy(&path)?;
            check_frames(&path, masks.shape()[0], &meta)?;
            for (t, frame) in masks.axis_iter(Axis(0)).enumerate() {
                validate::mask_frame(&path, t, frame, detections[t].instances.len())?;
            }
            Ok::<_, CacheError>(masks)
        })
        .transpose()?;

    Ok(Observations { meta, detections, depth, masks })
}

fn optional(path: PathBuf) -> Option<PathBuf> {
    path.exists().then_some(path)
}

fn read_json(path: &Path) -> Result<Value, CacheError> {
    let text = fs::read_to_string(path).map_err(|source| match source.kind() {
        std::io::ErrorKind::NotFound => CacheError::Missing { path: path.to_owned() },
        _ => CacheError::Read { path: path.to_owned(), source },
    })?;
    serde_json::from_str(&text).map_err(|source| CacheError::Json { path: path.to_owned(), source })
}

fn read_meta(path: &Path) -> Result<Meta, CacheError> {
    let value = read_json(path)?;
    // Format and version first, so that a file of another kind or version gets that message and
    // not a complaint about some field.
    match value.get("format") {
        Some(Value::String(s)) if s == FORMAT => {}
        other => {
            return Err(CacheError::NotObservations {
                path: path.to_owned(),
                found: other.map_or_else(|| "missing".to_owned(), Value::to_string),
            });
        }
    }
    match value.get("version") {
        Some(v) if v.as_u64() == Some(u64::from(VERSION)) => {}
        other => {
            return Err(CacheError::UnsupportedVersion {
                path: path.to_owned(),
                found: other.map_or_else(|| "missing".to_owned(), Value::to_string),
            });
        }
    }
    let meta: Meta =
        serde_json::from_value(value).map_err(|source| CacheError::Json { path: path.to_owned(), source })?;
    validate::meta(path, &meta)?;
    Ok(meta)
}

fn read_detections(path: &Path, meta: &Meta) -> Result<Vec<FrameDetections>, CacheError> {
    let value = read_json(path)?;
    let Some(Value::Array(frames)) = value.get("frames") else {
        return Err(CacheError::Malformed {
            path: path.to_owned(),
            reason: "needs a \"frames\" array".into(),
        });
    };
    check_frames(path, frames.len(), meta)?;
    frames
        .iter()
        .enumerate()
        .map(|(t, frame)| {
            // One frame at a time, so that a structural error names its frame.
            let detections = FrameDetections::deserialize_frame(frame).map_err(|e| {
                CacheError::MalformedFrame { path: path.to_owned(), frame: t, reason: e.to_string() }
            })?;
            validate::frame_detections(path, t, &detections)?;
            Ok(detections)
        })
        .collect()
}

fn check_frames(path: &Path, found: usize, meta: &Meta) -> Result<(), CacheError> {
    if found == meta.num_frames {
        Ok(())
    } else {
        Err(CacheError::FrameCount { path: path.to_owned(), found, expected: meta.num_frames })
    }
}

/// float32, or uint16 scaled by 1/65535.
fn read_disparity(path: &Path) -> Result<Array3<f32>, CacheError> {
    match read_npy::<f32>(path) {
        Err(CacheError::BadArray { reason, .. }) if reason.starts_with(WRONG_TYPE) => {
            let depth: Array3<u16> = read_npy(path).map_err(|e| match e {
                CacheError::BadArray { path, reason } if reason.starts_with(WRONG_TYPE) => {
                    CacheError::BadArray {
                        path,
                        reason: format!("{reason}; depth must be float32 or uint16"),
                    }
                }
                other => other,
            })?;
            Ok(depth.mapv(|v| f32::from(v) / 65535.0))
        }
        other => other,
    }
}

const WRONG_TYPE: &str = "wrong element type";

fn read_npy<T: ndarray_npy::ReadableElement>(path: &Path) -> Result<Array3<T>, CacheError> {
    let file = File::open(path).map_err(|source| CacheError::Read { path: path.to_owned(), source })?;
    Array3::<T>::read_npy(BufReader::new(file)).map_err(|e| {
        let reason = match e {
            ReadNpyError::WrongDescriptor(descr) => format!("{WRONG_TYPE} {descr}"),
            ReadNpyError::WrongNdim(_, found) => {
                format!("has {found} dimensions, expected 3 ([frames, rows, cols])")
            }
            ReadNpyError::MissingData => "is truncated: the data is shorter than its header says".into(),
            ReadNpyError::ExtraBytes(n) => {
                format!("has {n} bytes after the data its header describes")
            }
            other => format!("not a readable .npy file: {other}"),
        };
        CacheError::BadArray { path: path.to_owned(), reason }
    })
}

impl FrameDetections {
    fn deserialize_frame(value: &Value) -> Result<Self, serde_json::Error> {
        serde::Deserialize::deserialize(value)
    }
}
