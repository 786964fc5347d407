//! The 2D poses that take part in tracking, cleaned up the way the reference's loader does:
//! keypoints that are not finite or lie outside the image lose their confidence, and poses with
//! too few confident keypoints or too small an extent are set aside.

use crate::observe::{NUM_KEYPOINTS, Observations};

use super::appearance::Appearance;
use super::{AssociateConfig, AssociateError};

/// COCO-17 keypoints `[x, y, confidence]`, original video pixels.
pub type Keypoints = [[f32; 3]; NUM_KEYPOINTS];

/// A pose that passed the filters.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Candidate {
    /// Index into the frame's `poses`.
    pub index: usize,
    pub keypoints: Keypoints,
    /// The pose model's tracker id, when it gave one.
    pub source_track: Option<u64>,
    /// The pose's colours, when perception described them.
    pub appearance: Option<Appearance>,
}

/// Per frame, the poses worth tracking; also the number set aside.
pub(crate) fn candidates(
    obs: &Observations,
    config: &AssociateConfig,
) -> Result<(Vec<Vec<Candidate>>, usize), AssociateError> {
    let (width, height) = (obs.meta.width as f32, obs.meta.height as f32);
    let min_extent = config.min_pose_extent * width.min(height);
    let mut rejected = 0;
    let mut frames = Vec::with_capacity(obs.detections.len());
    for (frame, detections) in obs.detections.iter().enumerate() {
        let mut kept = Vec::new();
        for (index, pose) in detections.poses.iter().enumerate() {
            let keypoints: Keypoints = pose.keypoints.as_slice().try_into().map_err(|_| {
                AssociateError::KeypointCount { frame, pose: index, found: pose.keypoints.len() }
            })?;
            let keypoints = keypoints.map(|[x, y, c]| {
                let inside =
                    x.is_finite() && y.is_finite() && (0.0..width).contains(&x) && (0.0..height).contains(&y);
                [x, y, if inside && c.is_finite() { c } else { 0.0 }]
            });
            let confident = keypoints.iter().filter(|k| k[2] > config.joint_confidence).count();
            let big_enough = extent(&keypoints, config.joint_confidence)
                .is_some_and(|[x0, y0, x1, y1]| (x1 - x0).max(y1 - y0) >= min_extent);
            if confident >= config.min_confident_joints.max(1) && big_enough {
                let appearance = pose.appearance.as_deref().and_then(|a| Appearance::try_from(a).ok());
                kept.push(Candidate { index, keypoints, source_track: pose.track, appearance });
            } else {
                rejected += 1;
            }
        }
        frames.push(kept);
    }
    Ok((frames, rejected))
}

/// `[x0, y0, x1, y1]` of the keypoints above `threshold`, `None` if there are none.
pub(crate) fn extent(keypoints: &Keypoints, threshold: f32) -> Option<[f32; 4]> {
    keypoints.iter().filter(|k| k[2] > threshold).fold(None, |acc, &[x, y, _]| {
        Some(match acc {
            None => [x, y, x, y],
            Some([x0, y0, x1, y1]) => [x0.min(x), y0.min(y), x1.max(x), y1.max(y)],
        })
    })
}

/// The area of the confident keypoints' extent (pixels²), the scale of the keypoint similarity.
/// A thin extent (a side view, a pose with two keypoints) is widened to a third of its long side,
/// so the tolerance stays in proportion to the person's size; never below 1.
pub(crate) fn extent_area(keypoints: &Keypoints, threshold: f32) -> f64 {
    extent(keypoints, threshold).map_or(1.0, |[x0, y0, x1, y1]| {
        let (w, h) = (f64::from(x1 - x0), f64::from(y1 - y0));
        let floor = w.max(h) / 3.0;
        (w.max(floor) * h.max(floor)).max(1.0)
    })
}

/// The diagonal of the confident keypoints' extent (pixels), the scale of body-matching gates.
pub(crate) fn extent_diagonal(keypoints: &Keypoints, threshold: f32) -> f64 {
    extent(keypoints, threshold).map_or(0.0, |[x0, y0, x1, y1]| f64::from(x1 - x0).hypot(f64::from(y1 - y0)))
}
