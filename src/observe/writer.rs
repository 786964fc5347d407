//! Writing a cache: frames are streamed into a hidden sibling directory, which replaces the
//! target only once it is complete, so an interrupted or failed run leaves the previous cache (if
//! any) untouched and no half-written one behind.

use std::fs;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use ndarray::ArrayView2;

use super::npy::NpyFrameWriter;
use super::types::{FrameDetections, Meta, ModelSet, Observations};
use super::{CacheError, DEPTH_FILE, DETECTIONS_FILE, MASKS_FILE, META_FILE, validate};
use crate::video::Intrinsics;

/// How disparity is stored in `depth.npy`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DepthEncoding {
    /// float32, exact.
    #[default]
    F32,
    /// uint16 = round(value · 65535): half the size, 1.5e-5 resolution.
    U16,
}

/// What a cache will hold, fixed before its first frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CacheSpec {
    /// Original video size in pixels.
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    pub intrinsics: Option<Intrinsics>,
    pub models: ModelSet,
    /// Extra top-level entries for meta.json (e.g. perception timings).
    pub extra: serde_json::Map<String, serde_json::Value>,
    /// `(rows, cols, encoding)` of the disparity grid, when depth is observed.
    pub depth: Option<(usize, usize, DepthEncoding)>,
    /// `(rows, cols)` of the instance label grid, when masks are observed.
    pub masks: Option<(usize, usize)>,
}

/// One frame's observations, in frame order.
#[derive(Debug, Clone, Default)]
pub struct FrameObservation<'a> {
    pub detections: FrameDetections,
    /// [Hd, Wd] normalised disparity; required exactly when the spec has depth.
    pub depth: Option<ArrayView2<'a, f32>>,
    /// [Hm, Wm] instance labels; required exactly when the spec has masks.
    pub masks: Option<ArrayView2<'a, u8>>,
}

pub struct CacheWriter {
    target: PathBuf,
    partial: PathBuf,
    meta: Meta,
    depth: Option<(NpyFrameWriter, DepthEncoding)>,
    masks: Option<NpyFrameWriter>,
    detections: Option<DetectionsWriter>,
    num_frames: usize,
    published: bool,
}

/// detections.json written a frame at a time (`{"frames":[F0,F1,…]}`), so the writer holds no
/// frame once it is pushed: perceiving or synthesising a long video takes the memory of one.
struct DetectionsWriter {
    path: PathBuf,
    out: BufWriter<fs::File>,
    frames: usize,
}

impl DetectionsWriter {
    fn create(path: PathBuf) -> Result<Self, CacheError> {
        let file =
            fs::File::create(&path).map_err(|source| CacheError::Write { path: path.clone(), source })?;
        let mut writer = Self { path, out: BufWriter::new(file), frames: 0 };
        writer.write(b"{\"frames\":[")?;
        Ok(writer)
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), CacheError> {
        self.out.write_all(bytes).map_err(|source| CacheError::Write { path: self.path.clone(), source })
    }

    fn push(&mut self, frame: &FrameDetections) -> Result<(), CacheError> {
        if self.frames > 0 {
            self.write(b",")?;
        }
        serde_json::to_writer(&mut self.out, frame)
            .map_err(|e| CacheError::Write { path: self.path.clone(), source: e.into() })?;
        self.frames += 1;
        Ok(())
    }

    fn finish(mut self) -> Result<(), CacheError> {
        self.write(b"]}\n")?;
        let write_error = |source| CacheError::Write { path: self.path.clone(), source };
        let file = self.out.into_inner().map_err(|e| write_error(e.into_error()))?;
        file.sync_all().map_err(write_error)
    }
}

impl CacheWriter {
    /// Starts a cache that will appear at `dir` when [`finish`](Self::finish) succeeds. An
    /// existing cache there is replaced then; any other non-empty directory or file is refused.
    pub fn create(dir: &Path, spec: CacheSpec) -> Result<Self, CacheError> {
        let mut meta = Meta::new(1, spec.width, spec.height, spec.fps);
        meta.intrinsics = spec.intrinsics;
        meta.models = spec.models;
        meta.extra = spec.extra;
        validate::meta(&dir.join(META_FILE), &meta)?;
        check_replaceable(dir)?;

        let partial = sibling(dir, "partial")?;
        // What killed earlier runs left beside the cache (their processes are gone).
        if let Some(parent) = partial.parent() {
            crate::atomic::remove_stale_temporaries(parent);
        }
        // Errors name the cache asked for, not the hidden directory it is written in.
        if partial.exists() {
            fs::remove_dir_all(&partial)
                .map_err(|source| CacheError::Write { path: dir.to_owned(), source })?;
        }
        fs::create_dir_all(&partial).map_err(|source| CacheError::Write { path: dir.to_owned(), source })?;
        // Removed on SIGINT/SIGTERM too (`atomic::remove_registered_temporaries`).
        crate::atomic::register_temporary(&partial);
        let mut writer = Self {
            target: dir.to_owned(),
            partial,
            meta,
            depth: None,
            masks: None,
            detections: None,
            num_frames: 0,
            published: false,
        };
        // From here on, Drop removes the partial directory if anything fails.
        writer.create_files(spec.depth, spec.masks).map_err(|e| writer.as_published(e))?;
        Ok(writer)
    }

    fn create_files(
        &mut self,
        depth: Option<(usize, usize, DepthEncoding)>,
        masks: Option<(usize, usize)>,
    ) -> Result<(), CacheError> {
        let writer = self;
        writer.detections = Some(DetectionsWriter::create(writer.partial.join(DETECTIONS_FILE))?);
        if let Some((rows, cols, encoding)) = depth {
            let path = writer.partial.join(DEPTH_FILE);
            let file = match encoding {
                DepthEncoding::F32 => NpyFrameWriter::create::<f32>(&path, rows, cols)?,
                DepthEncoding::U16 => NpyFrameWriter::create::<u16>(&path, rows, cols)?,
            };
            writer.depth = Some((file, encoding));
        }
        if let Some((rows, cols)) = masks {
            writer.masks = Some(NpyFrameWriter::create::<u8>(&writer.partial.join(MASKS_FILE), rows, cols)?);
        }
        Ok(())
    }

    /// A write error inside the partial directory, named by the file it is to become.
    fn as_published(&self, error: CacheError) -> CacheError {
        match error {
            CacheError::Write { path, source } => {
                let path =
                    path.strip_prefix(&self.partial).map_or(path.clone(), |rest| self.target.join(rest));
                CacheError::Write { path, source }
            }
            other => other,
        }
    }

    /// Frames written so far.
    pub fn num_frames(&self) -> usize {
        self.num_frames
    }

    /// Validates and appends the next frame.
    pub fn push(&mut self, frame: FrameObservation<'_>) -> Result<(), CacheError> {
        self.append(frame).map_err(|e| self.as_published(e))
    }

    fn append(&mut self, frame: FrameObservation<'_>) -> Result<(), CacheError> {
        let t = self.num_frames;
        validate::frame_detections(&self.target.join(DETECTIONS_FILE), t, &frame.detections)?;

        match (&mut self.depth, frame.depth) {
            (Some((file, encoding)), Some(disparity)) => {
                let path = self.target.join(DEPTH_FILE);
                check_frame_shape(&path, t, file.frame_shape(), disparity.dim())?;
                validate::depth_frame(&path, t, disparity)?;
                match encoding {
                    DepthEncoding::F32 => file.append(disparity.iter().copied())?,
                    DepthEncoding::U16 => {
                        file.append(disparity.iter().map(|&d| (d * 65535.0).round() as u16))?
                    }
                }
            }
            (None, None) => {}
            (spec, _) => {
                return Err(presence_mismatch(&self.target.join(DEPTH_FILE), t, spec.is_some()));
            }
        }
        match (&mut self.masks, frame.masks) {
            (Some(file), Some(labels)) => {
                let path = self.target.join(MASKS_FILE);
                check_frame_shape(&path, t, file.frame_shape(), labels.dim())?;
                validate::mask_frame(&path, t, labels, frame.detections.instances.len())?;
                file.append(labels.iter().copied())?;
            }
            (None, None) => {}
            (spec, _) => {
                return Err(presence_mismatch(&self.target.join(MASKS_FILE), t, spec.is_some()));
            }
        }
        self.detections.as_mut().expect("created with the writer").push(&frame.detections)?;
        self.num_frames += 1;
        Ok(())
    }

    /// Completes the files and publishes the directory; returns its path.
    pub fn finish(mut self) -> Result<PathBuf, CacheError> {
        if self.num_frames == 0 {
            return Err(CacheError::Refused {
                path: self.target.clone(),
                reason: "no frames were written; an observation cache needs at least one".into(),
            });
        }
        self.meta.num_frames = self.num_frames;
        self.complete_files().map_err(|e| self.as_published(e))?;
        publish(&self.partial, &self.target)?;
        self.published = true;
        Ok(self.target.clone())
    }

    fn complete_files(&mut self) -> Result<(), CacheError> {
        if let Some((file, _)) = self.depth.take() {
            file.finish()?;
        }
        if let Some(file) = self.masks.take() {
            file.finish()?;
        }
        if let Some(detections) = self.detections.take() {
            detections.finish()?;
        }
        // meta.json last: a directory with it is complete.
        write_json(&self.partial.join(META_FILE), &self.meta)
    }
}

impl Drop for CacheWriter {
    fn drop(&mut self) {
        if !self.published {
            let _ = fs::remove_dir_all(&self.partial);
        }
        crate::atomic::unregister_temporary(&self.partial);
    }
}

/// Writes a whole in-memory cache (tests, synthetic scenes, other tools).
pub fn write_cache(
    dir: &Path,
    observations: &Observations,
    encoding: DepthEncoding,
) -> Result<PathBuf, CacheError> {
    let Observations { meta, detections, depth, masks } = observations;
    let frame_count = |name: &str, found: usize| {
        if found == detections.len() {
            Ok(())
        } else {
            Err(CacheError::FrameCount { path: dir.join(name), found, expected: detections.len() })
        }
    };
    if let Some(d) = depth {
        frame_count(DEPTH_FILE, d.dim().0)?;
    }
    if let Some(m) = masks {
        frame_count(MASKS_FILE, m.dim().0)?;
    }
    validate::meta(&dir.join(META_FILE), meta)?;
    let spec = CacheSpec {
        width: meta.width,
        height: meta.height,
        fps: meta.fps,
        intrinsics: meta.intrinsics,
        models: meta.models.clone(),
        extra: meta.extra.clone(),
        depth: depth.as_ref().map(|d| (d.dim().1, d.dim().2, encoding)),
        masks: masks.as_ref().map(|m| (m.dim().1, m.dim().2)),
    };
    let mut writer = CacheWriter::create(dir, spec)?;
    for (t, frame) in detections.iter().enumerate() {
        let disparity = depth.as_ref().map(|d| d.frame(t));
        writer.push(FrameObservation {
            detections: frame.clone(),
            depth: disparity.as_ref().map(|d| d.view()),
            masks: masks.as_ref().map(|m| m.frame(t)),
        })?;
    }
    writer.finish()
}

fn check_frame_shape(
    path: &Path,
    t: usize,
    expected: (usize, usize),
    found: (usize, usize),
) -> Result<(), CacheError> {
    if expected == found {
        Ok(())
    } else {
        Err(CacheError::MalformedFrame {
            path: path.to_owned(),
            frame: t,
            reason: format!(
                "grid is {}x{} (rows x cols), the cache's is {}x{}",
                found.0, found.1, expected.0, expected.1
            ),
        })
    }
}

fn presence_mismatch(path: &Path, t: usize, expected: bool) -> CacheError {
    let reason = if expected {
        "missing: the cache was created with this modality, every frame needs it"
    } else {
        "given, but the cache was created without this modality"
    };
    CacheError::MalformedFrame { path: path.to_owned(), frame: t, reason: reason.into() }
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), CacheError> {
    let write_error = |source| CacheError::Write { path: path.to_owned(), source };
    let file = fs::File::create(path).map_err(write_error)?;
    let mut out = BufWriter::new(file);
    serde_json::to_writer(&mut out, value).map_err(|e| write_error(e.into()))?;
    out.write_all(b"\n").map_err(write_error)?;
    let file = out.into_inner().map_err(|e| write_error(e.into_error()))?;
    file.sync_all().map_err(write_error)
}

/// `<parent>/.<name>.<what>-<pid>`: on the same file system as `dir`, so renames are atomic.
fn sibling(dir: &Path, what: &str) -> Result<PathBuf, CacheError> {
    let name = dir.file_name().ok_or_else(|| CacheError::Refused {
        path: dir.to_owned(),
        reason: "the cache directory needs a name (not `/` or `..`)".into(),
    })?;
    let parent = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    Ok(parent.join(format!(".{}.{what}-{}", name.to_string_lossy(), std::process::id())))
}

/// Only an observation cache or an empty directory may be replaced (checked by the writer, and
/// by whoever writes a cache somewhere else first to publish it over `dir`).
pub fn check_replaceable(dir: &Path) -> Result<(), CacheError> {
    if !dir.exists() {
        return Ok(());
    }
    let refuse = |reason: &str| Err(CacheError::Refused { path: dir.to_owned(), reason: reason.into() });
    if !dir.is_dir() {
        return refuse("exists and is not a directory; refusing to replace it");
    }
    let is_empty = fs::read_dir(dir)
        .map_err(|source| CacheError::Read { path: dir.to_owned(), source })?
        .next()
        .is_none();
    let is_cache = fs::read_to_string(dir.join(META_FILE))
        .ok()
        .and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok())
        .is_some_and(|meta| meta.get("format").and_then(|f| f.as_str()) == Some(super::FORMAT));
    if is_empty || is_cache {
        Ok(())
    } else {
        refuse("is a non-empty directory that is not an observation cache; refusing to replace it")
    }
}

fn publish(partial: &Path, target: &Path) -> Result<(), CacheError> {
    crate::atomic::replace_dir(partial, target)
        .map_err(|source| CacheError::Write { path: target.to_owned(), source })
}
