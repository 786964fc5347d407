//! What one person brings to the problem: their frames, the regressor's start, the keypoints,
//! the masks on the working grid, and where their feet are planted.

use glam::DVec3;

use super::OptimizeConfig;
use super::mask::{BitMask, resample};
use crate::associate::Tracks;
use crate::fit::init::FittedPerson;
use crate::observe::Observations;
use crate::render::outline::RimHints;
use crate::video::Intrinsics;

pub struct PersonData {
    pub id: usize,
    /// Video frames with a body, and per such frame: the regressor pose, whether it was matched
    /// there (not filled), the keypoints, the eroded mask (depth term, only with depth) and the
    /// whole mask (silhouette term) on the working grid.
    pub frames: Vec<usize>,
    pub pose_hat: Vec<Vec<f64>>,
    pub matched: Vec<bool>,
    pub keypoints: Vec<[[f32; 3]; 17]>,
    /// Per frame: the person's size in the image, pixels (`energy::joints::person_sizes`), the
    /// scale of E_joints' robust loss.
    pub sizes_px: Vec<f64>,
    pub masks: Vec<Option<BitMask>>,
    pub silhouettes: Vec<Option<BitMask>>,
    /// Per frame: what covered the body's outline's rim edges at its last iteration (the
    /// silhouette term's; see `RimHints`).
    pub outline_hints: Vec<RimHints>,
    pub betas_hat: Vec<f64>,
    /// Per frame: a foot is planted (from the 2D ankles' speed), for the floor without depth.
    pub planted: Vec<bool>,
    /// The planes through the camera that hold the person's upright 2D axis in planted frames
    /// (`floor::axis_planes`): the image's verticals for the floor's normal.
    pub axis_planes: Vec<DVec3>,
}

impl PersonData {
    /// Person `n` of `tracks`, started at `fitted`; masks resampled onto `grid` (columns, rows).
    pub fn new(
        obs: &Observations,
        tracks: &Tracks,
        n: usize,
        fitted: &FittedPerson,
        grid: Option<(usize, usize)>,
        k: &Intrinsics,
        config: &OptimizeConfig,
    ) -> Self {
        let person = &tracks.people[n];
        let frames: Vec<usize> = fitted.frames.iter().map(|f| f.index).collect();
        let mask_at = |t: usize, erode: i32| {
            let grid = grid?;
            let frame = &person.frames[t];
            if !frame.valid || frame.instances.is_empty() {
                return None;
            }
            Some(BitMask::from_bools(&resample(&tracks.person_mask(obs, n, t, erode)?, grid), grid.0))
        };
        let keypoints: Vec<[[f32; 3]; 17]> = frames
            .iter()
            .map(|&t| if person.frames[t].valid { person.frames[t].keypoints } else { [[0.0; 3]; 17] })
            .collect();
        let planted =
            crate::fit::floor::planted_frames(&keypoints, &frames, obs.meta.fps, config.min_confidence);
        log::debug!(
            "person {}: planted {:?}",
            person.id,
            planted.iter().map(|&b| if b { '#' } else { '.' }).collect::<String>()
        );
        let axis_planes = crate::fit::floor::axis_planes(&keypoints, &planted, k, config.min_confidence);
        let sizes_px = crate::fit::energy::joints::person_sizes(&keypoints, config.min_confidence);
        // The eroded masks feed only the depth term.
        let depth = obs.depth.is_some();
        Self {
            id: person.id,
            pose_hat: fitted.frames.iter().map(|f| f.pose.clone()).collect(),
            matched: frames
                .iter()
                .map(|&t| person.frames[t].valid && !person.frames[t].body_filled)
                .collect(),
            keypoints,
            sizes_px,
            masks: frames
                .iter()
                .map(|&t| if depth { mask_at(t, config.mask_erode_px) } else { None })
                .collect(),
            silhouettes: frames.iter().map(|&t| mask_at(t, 0)).collect(),
            outline_hints: frames.iter().map(|_| RimHints::default()).collect(),
            betas_hat: fitted.betas.clone(),
            planted,
            axis_planes,
            frames,
        }
    }
}
