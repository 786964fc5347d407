//! Every threshold of the association stage. `Default` gives the reference implementation's
//! values where it has one (research/reference-implementation.md §1.3, §1.5, §2.10, §5, trap 16);
//! the others are ours and say so.

use serde::{Deserialize, Serialize};

use crate::filter::OneEuroParams;
use crate::observe::RegressorBetas;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AssociateConfig {
    // ---- Which 2D poses count (reference loader, §1.3) ----
    /// A keypoint is "confident" above this confidence: it is tracked, matched, votes for masks
    /// and is smoothed. Reference: 0.5.
    pub joint_confidence: f32,
    /// Poses with fewer confident keypoints are ignored. Reference: 2.
    pub min_confident_joints: usize,
    /// Poses whose confident keypoints span less than this fraction of min(W, H) (the larger of
    /// the extent's width and height) are ignored. Reference: 0.15, which drops a toddler of
    /// 75 px beside adults in a 960x540 picture (hard `captured` seeds 5, 6 and 9 lost one each);
    /// ours: 0.04, as for every pose family perception calibrates (a pedestrian of a street
    /// scene is 5–15 % of it).
    pub min_pose_extent: f32,

    // ---- The tracker ----
    /// Least keypoint similarity (OKS-like, in [0, 1]) for a pose to continue a track. Ours: 0.2.
    pub min_similarity: f64,
    /// Per frame a track has gone unseen, its keypoint tolerance grows by this fraction of
    /// itself, because the constant-velocity prediction drifts. The wider tolerance only gates:
    /// a match is weighted by its similarity divided by the tolerance factor squared, so that an
    /// unseen track never outbids a fresh one for the same pose. Ours: 0.2.
    pub gap_tolerance_growth: f64,
    /// A track unseen for more frames than this ends; within it, a pose can re-join it (an
    /// occlusion). Ours: 30 (about a second).
    pub max_gap_frames: usize,
    /// A person last seen at most this many seconds before the clip's end (first seen at most
    /// this long after its start) is carried on to it by their velocity while they would still
    /// be in the picture, in frames flagged unobserved (`coast`): the detector missed them, they
    /// did not leave. 0 turns it off. Ours: 0.5 (a burst of misses of the hard synthetic scenes
    /// lasts 4–15 frames at 30 fps).
    pub coast_seconds: f64,
    /// Weight of the old velocity when a track's velocity (pixels per frame) is updated.
    /// Reference: 0.5.
    pub velocity_momentum: f64,
    /// A pose left over after matching that is at least this similar (keypoint similarity at
    /// the matched pose's scale) to a pose already matched or started in the same frame is a
    /// duplicate detection of that person: it starts no track and counts as rejected. Ours: 0.7.
    pub duplicate_similarity: f64,
    /// Tracks that end and tracks that start later are stitched (a second, offline pass with
    /// Hungarian assignment) when at most this many frames lie between them and the end,
    /// carried on by its velocity, is similar enough (`min_similarity`) to the start, or the
    /// start carried back by its velocity to the end. Ours: 60 (2 s at 30 fps).
    pub max_stitch_gap_frames: usize,
    /// The keypoint tolerance of a stitch grows by this fraction of itself per frame between
    /// the two tracks: smaller than `gap_tolerance_growth`, as both sides' velocities are known
    /// from several frames. Ours: 0.1.
    pub stitch_tolerance_growth: f64,
    /// A track whose end shows a pose cut short (a person walking behind a post or a sign) is
    /// also stitched to a track starting at most this many frames later on the line of its
    /// feet, at its speed and height (`walk_through`); 0 turns the rule off. Ours: 15 (half a
    /// second at 30 fps; a walker is behind a thin post for about 0.4 s).
    pub walk_through_max_gap_frames: usize,
    /// A track whose colours (`appearance`: the medians of `appearance_window_seconds` of
    /// descriptors on either side) change by more than this distance is split there — the
    /// online pass went on with someone else — and two tracks whose ends' colours differ by more
    /// are not stitched. Used only where perception described the poses. Ours: 0.25 (on the
    /// street clip one person's medians lie 0.01–0.1 apart, people in other clothes 0.2–0.6).
    pub appearance_change: f64,
    /// The window of those medians, in seconds. Ours: 0.8.
    pub appearance_window_seconds: f64,
    /// Poses matched to a track left/right mirrored (the detector swapped the sides: the mirrored
    /// pose is clearly more like the track's prediction than the pose as detected) are given to
    /// the person mirrored back, so left is left throughout. Ours: true.
    pub unswap_left_right: bool,
    /// Tracks observed in fewer than this fraction of the video's frames are dropped (false
    /// detections, passers-by). Reference: 1/8.
    pub min_track_fraction: f64,
    /// ... or in fewer than this many seconds' worth of frames, whichever is fewer: in a long
    /// video 1/8 of it is far more than the few seconds a pedestrian takes to walk through (a
    /// minute at 30 fps would drop everyone seen for under 7.5 s). Ours: 2 s.
    pub min_track_seconds: f64,
    /// ... and a track must be observed in at least this fraction of the frames from its first
    /// pose to its last: the fit fills the frames between, and a track seen less than that is a
    /// chain of fragments the stitch joined across seconds, most of it invented (on the street
    /// clip 22 poses over 108 frames: a walker's first second, a pose spanning two overlapping
    /// men and the walker's exit). The hard synthetic scenes' people, through their bursts of
    /// misses and occlusions, are seen in at least 0.47 of theirs. Ours: 1/3.
    pub min_track_density: f64,

    // ---- Regressor bodies ↔ people ----
    /// A body matches a person only if the mean distance between the body's projected COCO
    /// keypoints and the person's confident keypoints is below this fraction of the diagonal
    /// of the person's keypoint extent. Ours: 0.3 (the reference accepts every assignment).
    pub max_body_distance: f64,
    /// Bodies matched closer than this fraction of the extent diagonal count as confident and
    /// enter β̂. Ours: 0.15.
    pub betas_max_distance: f64,
    /// Least number of keypoints valid in both the pose and the projected body for a distance
    /// to mean anything. Ours: 4.
    pub min_shared_joints: usize,
    /// Whether the regressor's β shape the body that is projected: `Auto` when the cache's
    /// regressor speaks the body model's shape space ([`crate::observe::Meta::regressor_betas_usable`],
    /// the decision the fit takes too), or as the user says (`--regressor-betas`). Otherwise the
    /// model's mean shape (β = 0) is posed: the regressor's β mean nothing to another model.
    pub regressor_betas: RegressorBetas,
    /// Keypoint-regressor weights below this (absolute) are left out when projecting bodies,
    /// and each row is rescaled to its original sum; 0 = the exact regressor. The open model's
    /// dense regressor reads 8089 vertices; above 1e-3 it reads about 700, moving keypoints by
    /// millimetres. Ours: 1e-3.
    pub projection_min_weight: f64,

    // ---- Masks ----
    /// Background mask erosion in mask pixels (a 3×3 kernel applied this often), i.e. people
    /// grow by this much before the scene is taken from the rest. Reference: 5 iterations at
    /// its 1/8 working resolution.
    pub background_erode_px: u8,

    // ---- 2D keypoint smoothing (reference §2.10) ----
    /// 1€ filter on keypoint coordinates normalised by (W, H), forward and backward, averaged,
    /// with a constant step 1/fps; only confident keypoints are filtered. Reference: min cutoff
    /// 0.01 Hz, β 25, derivative cutoff 1 Hz. `None` = no smoothing.
    pub keypoint_filter: Option<OneEuroParams>,
}

impl AssociateConfig {
    /// The defaults with the cache's pose calibration applied (what perception recorded for the
    /// 2D pose model that wrote it: README "Association"); caches without one keep the defaults.
    pub fn for_cache(meta: &crate::observe::Meta) -> Self {
        let mut config = Self::default();
        // A malformed calibration never gets this far: the cache reader refuses it.
        if let Ok(Some(calibration)) = meta.pose_calibration() {
            config.joint_confidence = calibration.joint_confidence;
            config.min_pose_extent = calibration.min_pose_extent;
        }
        config
    }

    /// [`Self::for_cache`] with the fit's choice of the regressor's β (`--regressor-betas`): the
    /// bodies association matches are posed with the shape the fit will start from.
    pub fn for_fit(meta: &crate::observe::Meta, regressor_betas: crate::observe::RegressorBetas) -> Self {
        Self { regressor_betas, ..Self::for_cache(meta) }
    }
}

impl Default for AssociateConfig {
    fn default() -> Self {
        Self {
            joint_confidence: 0.5,
            min_confident_joints: 2,
            min_pose_extent: 0.04,
            min_similarity: 0.2,
            gap_tolerance_growth: 0.2,
            max_gap_frames: 30,
            coast_seconds: 0.5,
            velocity_momentum: 0.5,
            duplicate_similarity: 0.7,
            max_stitch_gap_frames: 60,
            stitch_tolerance_growth: 0.1,
            walk_through_max_gap_frames: 15,
            appearance_change: 0.25,
            appearance_window_seconds: 0.8,
            unswap_left_right: true,
            min_track_fraction: 1.0 / 8.0,
            min_track_seconds: 2.0,
            min_track_density: 1.0 / 3.0,
            max_body_distance: 0.3,
            betas_max_distance: 0.15,
            min_shared_joints: 4,
            regressor_betas: RegressorBetas::Auto,
            projection_min_weight: 1e-3,
            background_erode_px: 5,
            keypoint_filter: Some(OneEuroParams::KEYPOINTS_2D),
        }
    }
}
