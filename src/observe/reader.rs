//! Reading and validating a cache.

use std::cell::Cell;
use std::fs::{self, File};
use std::io::BufReader;
use std::path::{Path, PathBuf};

use ndarray::Array3;
use ndarray_npy::{ReadNpyError, ReadNpyExt};
use serde::de::{DeserializeSeed, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};
use serde_json::Value;

use super::frames::{Disparity, Frames};
use super::types::{FORMAT, FrameDetections, Meta, Observations, VERSION};
use super::{CacheError, DEPTH_FILE, DETECTIONS_FILE, MASKS_FILE, META_FILE, validate};

/// Reads the cache in `dir`, checking everything DESIGN.md §3.1 promises: format and version,
/// frame counts, array shapes and types, value ranges, NaN/Inf, keypoint counts, body parameter
/// lengths and cross references. The first problem found is returned. Depth and masks are
/// memory-mapped where the files allow it (see [`Frames`]).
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
            let depth = match Disparity::map(&path) {
                Some(mapped) => mapped,
                None => read_disparity(&path)?,
            };
            check_frames(&path, depth.dim().0, &meta)?;
            check_grid(&path, depth.dim())?;
            for t in 0..depth.dim().0 {
                validate::depth_frame(&path, t, depth.frame(t).view())?;
            }
            Ok::<_, CacheError>(depth)
        })
        .transpose()?;

    let masks = optional(dir.join(MASKS_FILE))
        .map(|path| {
            let masks = match Frames::<u8>::map(&path) {
                Some(mapped) => mapped,
                None => Frames::from(read_npy::<u8>(&path)?),
            };
            check_frames(&path, masks.dim().0, &meta)?;
            check_grid(&path, masks.dim())?;
            for (t, frame) in detections.iter().enumerate() {
                validate::mask_frame(&path, t, masks.frame(t), frame.instances.len())?;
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

/// detections.json, parsed as a stream: one frame's records at a time go straight into their
/// types, never the whole file as text or as a JSON tree (which for an hour of video would take
/// gigabytes for a moment, and the allocator keeps what it once held).
fn read_detections(path: &Path, meta: &Meta) -> Result<Vec<FrameDetections>, CacheError> {
    let file = File::open(path).map_err(|source| match source.kind() {
        std::io::ErrorKind::NotFound => CacheError::Missing { path: path.to_owned() },
        _ => CacheError::Read { path: path.to_owned(), source },
    })?;
    let failed_frame = Cell::new(None);
    let mut reader = serde_json::Deserializer::from_reader(BufReader::new(file));
    let parsed = DetectionsFile { failed_frame: &failed_frame }
        .deserialize(&mut reader)
        .and_then(|frames| reader.end().map(|()| frames));
    let frames = match parsed {
        Ok(Some(frames)) => frames,
        Ok(None) => {
            return Err(CacheError::Malformed {
                path: path.to_owned(),
                reason: "needs a \"frames\" array".into(),
            });
        }
        // A structural error inside a frame names the frame; broken JSON is broken JSON.
        Err(e) if e.is_data() && failed_frame.get().is_some() => {
            return Err(CacheError::MalformedFrame {
                path: path.to_owned(),
                frame: failed_frame.get().unwrap_or_default(),
                reason: e.to_string(),
            });
        }
        Err(e) if e.is_data() => {
            return Err(CacheError::Malformed { path: path.to_owned(), reason: e.to_string() });
        }
        // serde_json reports an array longer than its type (a keypoint [x, y, c, extra]) as
        // "trailing characters", a syntax error: if the file is well-formed JSON, it is the shape.
        Err(e) if failed_frame.get().is_some() && is_well_formed_json(path) => {
            return Err(CacheError::MalformedFrame {
                path: path.to_owned(),
                frame: failed_frame.get().unwrap_or_default(),
                reason: format!("a value has the wrong shape (e.g. a keypoint is [x, y, confidence]): {e}"),
            });
        }
        Err(source) => return Err(CacheError::Json { path: path.to_owned(), source }),
    };
    check_frames(path, frames.len(), meta)?;
    for (t, detections) in frames.iter().enumerate() {
        validate::frame_detections(path, t, detections)?;
    }
    Ok(frames)
}

fn is_well_formed_json(path: &Path) -> bool {
    File::open(path).is_ok_and(|file| {
        let mut reader = serde_json::Deserializer::from_reader(BufReader::new(file));
        <IgnoredAny as serde::Deserialize>::deserialize(&mut reader).is_ok() && reader.end().is_ok()
    })
}

/// The top level of detections.json: an object whose "frames" array is read frame by frame
/// (other keys are skipped); `None` when it has no "frames".
struct DetectionsFile<'a> {
    /// The frame being read when an error happened.
    failed_frame: &'a Cell<Option<usize>>,
}

impl<'de> DeserializeSeed<'de> for DetectionsFile<'_> {
    type Value = Option<Vec<FrameDetections>>;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        deserializer.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for DetectionsFile<'_> {
    type Value = Option<Vec<FrameDetections>>;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("an object with a \"frames\" array")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut frames = None;
        while let Some(key) = map.next_key::<String>()? {
            if key == "frames" && frames.is_none() {
                frames = map.next_value_seed(FrameList { failed_frame: self.failed_frame })?;
            } else {
                map.next_value::<IgnoredAny>()?;
            }
        }
        Ok(frames)
    }
}

/// The "frames" value: an array of frames, each read into its type as it comes.
struct FrameList<'a> {
    failed_frame: &'a Cell<Option<usize>>,
}

impl<'de> DeserializeSeed<'de> for FrameList<'_> {
    type Value = Option<Vec<FrameDetections>>;

    fn deserialize<D: Deserializer<'de>>(self, deserializer: D) -> Result<Self::Value, D::Error> {
        deserializer.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for FrameList<'_> {
    type Value = Option<Vec<FrameDetections>>;

    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("an array of frames")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut frames = Vec::with_capacity(seq.size_hint().unwrap_or(0));
        loop {
            self.failed_frame.set(Some(frames.len()));
            match seq.next_element::<FrameDetections>()? {
                Some(frame) => frames.push(frame),
                None => break,
            }
        }
        self.failed_frame.set(None);
        Ok(Some(frames))
    }
}

/// A per-frame grid needs pixels: a [20, 0, 160] depth holds none (and was once taken silently).
fn check_grid(path: &Path, (_, rows, cols): (usize, usize, usize)) -> Result<(), CacheError> {
    match rows == 0 || cols == 0 {
        true => Err(CacheError::BadArray {
            path: path.to_owned(),
            reason: format!("its frames are {rows}x{cols}: empty"),
        }),
        false => Ok(()),
    }
}

fn check_frames(path: &Path, found: usize, meta: &Meta) -> Result<(), CacheError> {
    if found == meta.num_frames {
        Ok(())
    } else {
        Err(CacheError::FrameCount { path: path.to_owned(), found, expected: meta.num_frames })
    }
}

/// float32, or uint16 scaled by 1/65535, read into memory (for files that cannot be mapped).
fn read_disparity(path: &Path) -> Result<Disparity, CacheError> {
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
            Ok(Disparity::from_u16(Frames::from(depth)))
        }
        other => other.map(Disparity::from),
    }
}

const WRONG_TYPE: &str = "wrong element type";

fn read_npy<T: ndarray_npy::ReadableElement>(path: &Path) -> Result<Array3<T>, CacheError> {
    let mut file = File::open(path).map_err(|source| CacheError::Read { path: path.to_owned(), source })?;
    // The header's promise against the file's real length, before anything is allocated for it.
    let length = file.metadata().map_err(|source| CacheError::Read { path: path.to_owned(), source })?.len();
    let mut start = vec![0u8; 4096.min(length as usize)];
    std::io::Read::read_exact(&mut file, &mut start)
        .map_err(|source| CacheError::Read { path: path.to_owned(), source })?;
    let bad = |reason: String| CacheError::BadArray { path: path.to_owned(), reason };
    let (header, data) =
        super::npy::promised_bytes(&start).map_err(|r| bad(format!("not a readable .npy file: {r}")))?;
    let held = u128::from(length.saturating_sub(header as u64));
    if data > held {
        return Err(bad(format!(
            "is truncated: the data is shorter than its header says ({data} bytes promised, {held} held)"
        )));
    }
    if data < held {
        return Err(bad(format!("has {} bytes after the data its header describes", held - data)));
    }
    std::io::Seek::seek(&mut file, std::io::SeekFrom::Start(0))
        .map_err(|source| CacheError::Read { path: path.to_owned(), source })?;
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
