//! The association result: a fixed set of people, each with one record per video frame.

use std::path::Path;

use image::GrayImage;
use serde::{Deserialize, Serialize};

use crate::observe::{BodyEstimate, Observations};

use super::AssociateError;
use super::masks::{binary_mask, erode_by};
use super::poses::Keypoints;

/// `tracks.json`'s format name and version.
pub const TRACKS_FORMAT: &str = "mocap-tracks";
pub const TRACKS_VERSION: u32 = 1;

/// People × frames. Every pixel coordinate is in original video pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Tracks {
    /// T: frames of the video; every person has exactly T records.
    pub num_frames: usize,
    pub fps: f64,
    /// Video size, pixels.
    pub width: u32,
    pub height: u32,
    /// Erosion of the background mask, mask pixels (from the config; see
    /// [`Tracks::background_mask`]).
    pub background_erode_px: u8,
    /// Whether the regressor's β shaped the bodies projected for matching (see the config).
    pub regressor_betas_used: bool,
    /// Ordered by first appearance; `people[n].id == n`.
    pub people: Vec<Person>,
    pub counts: Counts,
}

/// One tracked person.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Person {
    /// Index in [`Tracks::people`].
    pub id: usize,
    /// The pose model's tracker ids this person was seen with (none when it gave none).
    pub source_tracks: Vec<u64>,
    /// β̂, `[10]`: the geometric median of the regressor's β over the frames where a body matched
    /// confidently (over all matched frames if none did), in the regressor's shape space (meta.json's
    /// `models.regressor.shape_space`: SMPL's for SMPL regressors);
    /// `None` when no body ever matched.
    pub betas: Option<Vec<f32>>,
    /// `[T]`: one record per frame.
    pub frames: Vec<PersonFrame>,
    pub counts: PersonCounts,
}

/// A person in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PersonFrame {
    /// A 2D pose of this person was observed in this frame.
    pub valid: bool,
    /// Index of that pose in the frame's `poses`.
    pub detection: Option<usize>,
    /// `[17]` COCO-17 `[x, y, confidence]`, pixels. Observed frames: confident keypoints smoothed
    /// (1€ forward-backward), confidences as observed (0 for keypoints outside the image).
    /// Other frames: positions interpolated from the nearest observed frames, confidence 0.
    pub keypoints: Keypoints,
    /// `[x0, y0, x1, y1]` pixels: the pose's box when observed, else the extent of the
    /// interpolated keypoints.
    pub bbox: [f32; 4],
    /// The regressor's estimate: matched in this frame, or copied from the nearest frame with a
    /// match when `body_filled`; `None` when the person never matched a body.
    pub body: Option<BodyEstimate>,
    pub body_filled: bool,
    /// The frame the body comes from (this one unless filled).
    pub body_frame: Option<usize>,
    /// Mean distance between the body's projected and the observed keypoints, pixels (matched
    /// frames only, when enough keypoints were comparable).
    pub body_distance_px: Option<f32>,
    /// Mask instance labels (1-based, as in masks.npy) of this person in this frame.
    pub instances: Vec<u8>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PersonCounts {
    pub frames_observed: usize,
    /// Times the track was re-joined after one or more frames unseen (occlusions bridged).
    pub gaps_bridged: usize,
    pub bodies_matched: usize,
    /// Matched bodies close enough to enter β̂.
    pub bodies_confident: usize,
    pub bodies_filled: usize,
    pub frames_with_mask: usize,
}

/// Video-wide counts: what came in and what was set aside.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Counts {
    pub poses: usize,
    /// Poses with too few confident keypoints or too small, and second detections of a person
    /// in one frame (duplicates).
    pub poses_rejected: usize,
    pub tracks: usize,
    /// Tracks observed in too few frames, or in too few of those from their first pose to their
    /// last (`min_track_density`).
    pub tracks_dropped: usize,
    /// Poses that belonged to the dropped tracks.
    pub poses_in_dropped_tracks: usize,
    pub bodies: usize,
    pub bodies_dropped: usize,
    pub instances: usize,
    /// Instances no kept person's keypoints fell into.
    pub instances_dropped: usize,
    /// Where a track was split because its colours changed for good (`associate::appearance`).
    #[serde(default)]
    pub colour_splits: usize,
}

impl Tracks {
    /// One line: people, frames observed each, fills, gaps bridged, tracker ids, drops.
    pub fn summary(&self) -> String {
        let each = |f: fn(&Person) -> String| self.people.iter().map(f).collect::<Vec<_>>().join("/");
        let c = &self.counts;
        let mut line =
            format!("{} people over {} frames at {} fps", self.people.len(), self.num_frames, self.fps);
        if !self.people.is_empty() {
            line += &format!(
                "; frames observed {}; bodies filled {}; gaps bridged {}; tracker ids {}",
                each(|p| p.counts.frames_observed.to_string()),
                each(|p| p.counts.bodies_filled.to_string()),
                each(|p| p.counts.gaps_bridged.to_string()),
                each(|p| p.source_tracks.len().to_string()),
            );
        }
        line += &format!(
            "; dropped {} short or sparse tracks (of {}, {} poses), {} of {} poses rejected, {} of {} bodies, {} of {} mask instances",
            c.tracks_dropped,
            c.tracks,
            c.poses_in_dropped_tracks,
            c.poses_rejected,
            c.poses,
            c.bodies_dropped,
            c.bodies,
            c.instances_dropped,
            c.instances,
        );
        if c.colour_splits > 0 {
            line += &format!("; {} tracks split where their colours changed", c.colour_splits);
        }
        line
    }

    /// Writes `tracks.json` (`{"format":"mocap-tracks","version":1, ...these fields}`) to a
    /// temporary file next to `path` and renames it into place.
    pub fn write_json(&self, path: &Path) -> Result<(), AssociateError> {
        #[derive(Serialize)]
        struct File<'a> {
            format: &'static str,
            version: u32,
            #[serde(flatten)]
            tracks: &'a Tracks,
        }
        let contents = File { format: TRACKS_FORMAT, version: TRACKS_VERSION, tracks: self };
        let text = serde_json::to_vec(&contents)
            .map_err(|source| AssociateError::Serialise { path: path.to_owned(), source })?;
        crate::atomic::write_with(path, |out| {
            out.write_all(&text)?;
            out.write_all(b"\n")
        })
        .map_err(|source| AssociateError::Write { path: path.to_owned(), source })
    }

    /// The person's mask in `frame` at mask resolution (255 = the person): the union of the
    /// instances given to them, eroded by `erode_px` pixels (negative: dilated). All zero when
    /// no instance went to them; `None` when the cache has no masks or an index is out of range.
    pub fn person_mask(
        &self,
        obs: &Observations,
        person: usize,
        frame: usize,
        erode_px: i32,
    ) -> Option<GrayImage> {
        let labels = obs.masks.as_ref()?;
        let record = self.people.get(person)?.frames.get(frame)?;
        if frame >= labels.dim().0 {
            return None;
        }
        let labels = labels.frame(frame);
        let mask = binary_mask(labels, |label| label > 0 && record.instances.contains(&label));
        Some(erode_by(mask, erode_px))
    }

    /// The frame's background at mask resolution (255 = no person): label 0, eroded by
    /// `background_erode_px` so that people's outlines do not count as scene. Every instance
    /// counts as a person here, also those no tracked person took (an untracked person is not
    /// static scene). `None` when the cache has no masks or the frame is out of range.
    pub fn background_mask(&self, obs: &Observations, frame: usize) -> Option<GrayImage> {
        let labels = obs.masks.as_ref()?;
        if frame >= labels.dim().0 {
            return None;
        }
        let mask = binary_mask(labels.frame(frame), |label| label == 0);
        Some(erode_by(mask, i32::from(self.background_erode_px)))
    }
}
