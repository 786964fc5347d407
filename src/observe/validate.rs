//! The checks shared by the writer (nothing invalid is written) and the reader (nothing invalid
//! is accepted). Each returns the first problem, naming the file and, for frame content, the frame.

use std::path::Path;

use ndarray::ArrayView2;

use super::CacheError;
use super::types::{
    APPEARANCE_BINS, BodyCamera, FORMAT, FrameDetections, KEYPOINTS, Meta, ModelRecord, NUM_BETAS,
    NUM_KEYPOINTS, NUM_POSE_PARAMS, VERSION,
};

pub fn meta(path: &Path, meta: &Meta) -> Result<(), CacheError> {
    let invalid = |field: &'static str, reason: String| CacheError::InvalidMeta {
        path: path.to_owned(),
        field,
        reason,
    };
    if meta.format != FORMAT {
        return Err(CacheError::NotObservations {
            path: path.to_owned(),
            found: format!("{:?}", meta.format),
        });
    }
    if meta.version != VERSION {
        return Err(CacheError::UnsupportedVersion {
            path: path.to_owned(),
            found: meta.version.to_string(),
        });
    }
    if meta.num_frames == 0 {
        return Err(invalid("num_frames", "must be at least 1".into()));
    }
    if meta.width == 0 || meta.height == 0 {
        return Err(invalid("width", format!("the video size {}x{} is empty", meta.width, meta.height)));
    }
    // The largest video mocap decodes (`video::MAX_WORKING_SIDE`); a 4e9-pixel side is a damaged
    // file, not a camera.
    let max = crate::video::MAX_WORKING_SIDE;
    if meta.width > max || meta.height > max {
        return Err(invalid(
            "width",
            format!("the video size {}x{} is larger than {max} px a side", meta.width, meta.height),
        ));
    }
    crate::limits::check_fps(meta.fps).map_err(|reason| invalid("fps", reason))?;
    if let Some(k) = &meta.intrinsics {
        k.validate().map_err(|reason| invalid("intrinsics", reason))?;
    }
    meta.pose_calibration().map_err(|reason| invalid("pose_calibration", reason))?;
    if meta.keypoints != KEYPOINTS {
        return Err(invalid(
            "keypoints",
            format!("{:?} is not supported (version 1 has \"coco17\")", meta.keypoints),
        ));
    }
    let models = [
        ("depth", &meta.models.depth),
        ("pose2d", &meta.models.pose2d),
        ("regressor", &meta.models.regressor),
        ("segment", &meta.models.segment),
    ];
    for (kind, record) in models {
        if let Some(record) = record {
            model_record(record).map_err(|reason| invalid("models", format!("{kind}: {reason}")))?;
        }
    }
    Ok(())
}

fn model_record(record: &ModelRecord) -> Result<(), String> {
    if record.id.trim().is_empty() {
        return Err("the model id is empty".into());
    }
    if let Some(sha) = &record.sha256
        && (sha.len() != 64 || !sha.bytes().all(|b| b.is_ascii_hexdigit()))
    {
        return Err(format!("sha256 {sha:?} is not 64 hex digits"));
    }
    if record.shape_space.as_ref().is_some_and(|space| space.trim().is_empty()) {
        return Err("the shape space is empty".into());
    }
    Ok(())
}

/// Checks one frame's detections: counts, finiteness, ranges and cross references.
pub fn frame_detections(path: &Path, frame: usize, detections: &FrameDetections) -> Result<(), CacheError> {
    let check = Checker { path, frame };
    for (i, pose) in detections.poses.iter().enumerate() {
        if pose.keypoints.len() != NUM_KEYPOINTS {
            return Err(CacheError::KeypointCount {
                path: path.to_owned(),
                frame,
                pose: i,
                found: pose.keypoints.len(),
            });
        }
        for (j, [x, y, c]) in pose.keypoints.iter().enumerate() {
            check.finite(*x, || format!("pose {i} keypoint {j} x"))?;
            check.finite(*y, || format!("pose {i} keypoint {j} y"))?;
            check.unit(*c, || format!("pose {i} keypoint {j} confidence"))?;
        }
        check.bbox(&pose.bbox, || format!("pose {i} bbox"))?;
        check.unit(pose.score, || format!("pose {i} score"))?;
        if let Some(appearance) = &pose.appearance {
            if appearance.len() != APPEARANCE_BINS {
                return Err(CacheError::MalformedFrame {
                    path: path.to_owned(),
                    frame,
                    reason: format!(
                        "pose {i} appearance has {} values, expected {APPEARANCE_BINS}",
                        appearance.len()
                    ),
                });
            }
            for (k, &v) in appearance.iter().enumerate() {
                check.unit(v, || format!("pose {i} appearance bin {k}"))?;
            }
        }
    }
    for (i, body) in detections.bodies.iter().enumerate() {
        let length = |param: &'static str, found: usize, expected: usize| {
            if found == expected {
                Ok(())
            } else {
                Err(CacheError::BodyParamLength {
                    path: path.to_owned(),
                    frame,
                    body: i,
                    param,
                    found,
                    expected,
                })
            }
        };
        length("pose", body.pose.len(), NUM_POSE_PARAMS)?;
        length("betas", body.betas.len(), NUM_BETAS)?;
        for (j, v) in body.pose.iter().enumerate() {
            check.finite(*v, || format!("body {i} pose[{j}]"))?;
        }
        for (j, v) in body.betas.iter().enumerate() {
            check.finite(*v, || format!("body {i} betas[{j}]"))?;
        }
        match &body.camera {
            BodyCamera::WeakPerspective { s, tx, ty, .. } => {
                check.positive(*s, || format!("body {i} camera s"))?;
                check.finite(*tx, || format!("body {i} camera tx"))?;
                check.finite(*ty, || format!("body {i} camera ty"))?;
            }
            BodyCamera::Crop { s, tx, ty, bbox } => {
                check.positive(*s, || format!("body {i} camera s"))?;
                check.finite(*tx, || format!("body {i} camera tx"))?;
                check.finite(*ty, || format!("body {i} camera ty"))?;
                check.bbox(bbox, || format!("body {i} camera bbox"))?;
            }
            BodyCamera::Translation { t } => {
                for (j, v) in t.iter().enumerate() {
                    check.finite(*v, || format!("body {i} camera t[{j}]"))?;
                }
            }
        }
        check.bbox(&body.bbox, || format!("body {i} bbox"))?;
        check.unit(body.score, || format!("body {i} score"))?;
        if let Some(index) = body.pose_index
            && index >= detections.poses.len()
        {
            return Err(CacheError::PoseIndex {
                path: path.to_owned(),
                frame,
                body: i,
                index,
                poses: detections.poses.len(),
            });
        }
    }
    for (i, instance) in detections.instances.iter().enumerate() {
        check.bbox(&instance.bbox, || format!("instance {i} bbox"))?;
        check.unit(instance.score, || format!("instance {i} score"))?;
    }
    Ok(())
}

/// Disparity must be finite and in [0, 1].
pub fn depth_frame(path: &Path, frame: usize, disparity: ArrayView2<'_, f32>) -> Result<(), CacheError> {
    let check = Checker { path, frame };
    for ((y, x), &d) in disparity.indexed_iter() {
        check.unit(d, || format!("disparity at pixel ({x}, {y})"))?;
    }
    Ok(())
}

/// Labels must name one of the frame's instances (1-based) or be 0 (background).
pub fn mask_frame(
    path: &Path,
    frame: usize,
    labels: ArrayView2<'_, u8>,
    instances: usize,
) -> Result<(), CacheError> {
    match labels.iter().copied().max() {
        Some(label) if usize::from(label) > instances => {
            Err(CacheError::MaskLabel { path: path.to_owned(), frame, label, instances })
        }
        _ => Ok(()),
    }
}

struct Checker<'a> {
    path: &'a Path,
    frame: usize,
}

impl Checker<'_> {
    fn finite(&self, v: f32, what: impl FnOnce() -> String) -> Result<(), CacheError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(CacheError::NonFinite { path: self.path.to_owned(), frame: self.frame, what: what() })
        }
    }

    fn in_range(
        &self,
        v: f32,
        ok: bool,
        range: &'static str,
        what: impl FnOnce() -> String,
    ) -> Result<(), CacheError> {
        if ok {
            Ok(())
        } else {
            Err(CacheError::OutOfRange {
                path: self.path.to_owned(),
                frame: self.frame,
                what: what(),
                value: f64::from(v),
                range,
            })
        }
    }

    fn unit(&self, v: f32, what: impl Fn() -> String) -> Result<(), CacheError> {
        self.finite(v, &what)?;
        self.in_range(v, (0.0..=1.0).contains(&v), "[0, 1]", what)
    }

    fn positive(&self, v: f32, what: impl Fn() -> String) -> Result<(), CacheError> {
        self.finite(v, &what)?;
        self.in_range(v, v > 0.0, "(0, inf)", what)
    }

    fn bbox(&self, b: &[f32; 4], what: impl Fn() -> String) -> Result<(), CacheError> {
        for v in b {
            self.finite(*v, &what)?;
        }
        let width = b[2] - b[0];
        let height = b[3] - b[1];
        self.in_range(width, width >= 0.0, "[0, inf) (x1 < x0)", || format!("{} width", what()))?;
        self.in_range(height, height >= 0.0, "[0, inf) (y1 < y0)", || format!("{} height", what()))
    }
}
