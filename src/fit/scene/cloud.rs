//! The static scene's cloud (steps 2 to 6 of [`super`] put together): the median depth map, the
//! points back-projected from its kept pixels, their k-d tree (`nearest`) and the floor.

use glam::DVec3;
use kiddo::ImmutableKdTree;

use super::SceneConfig;
use super::background::Background;
use super::depth_cleanup::{discontinuities, fill_holes};
use super::dilate::dilate;
use super::floor_plane::{Plane, fit_floor};
use crate::observe::Observations;
use crate::video::Intrinsics;

/// The static scene: the median depth map and its point cloud, with nearest-neighbour queries
/// and the floor.
pub struct SceneCloud {
    /// The depth grid's size, pixels.
    pub width: usize,
    pub height: usize,
    /// The depth grid's camera.
    pub intrinsics: Intrinsics,
    /// [H·W] row-major median background depth, metres, with holes and discontinuities filled
    /// (NaN everywhere only when no pixel was ever seen).
    pub depth_m: Vec<f32>,
    /// [H·W] the background was seen here in at least one frame.
    pub seen: Vec<bool>,
    /// [H·W] seen and not on a discontinuity: these pixels are the points.
    pub kept: Vec<bool>,
    /// The points, camera frame, metres, in row-major pixel order.
    pub points: Vec<DVec3>,
    /// Row-major pixel index of each point.
    pub pixels: Vec<u32>,
    floor: Option<Plane>,
    /// `None` only when the tree could not be built (then queries search all points).
    pub(super) tree: Option<ImmutableKdTree<f64, 3>>,
}

impl std::fmt::Debug for SceneCloud {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SceneCloud")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("points", &self.points.len())
            .field("seen", &self.seen.iter().filter(|s| **s).count())
            .field("floor", &self.floor)
            .finish_non_exhaustive()
    }
}

impl SceneCloud {
    /// The scene of an observation cache under per-frame depth ranges `ranges` (T pairs of
    /// (z_near, z_far), metres) and the depth grid's camera `k_grid` (pixel centres at
    /// (u + 0.5, v + 0.5)); `None` when the cache has no depth.
    ///
    /// # Panics
    /// If `ranges` does not have one entry per frame.
    pub fn build(
        obs: &Observations,
        ranges: &[(f64, f64)],
        k_grid: &Intrinsics,
        config: &SceneConfig,
    ) -> Option<SceneCloud> {
        let background = Background::from_observations(obs, config)?;
        Some(Self::from_background(&background, ranges, k_grid, config))
    }

    /// Steps 2 to 6 from background samples made once (the masks do not change during a fit).
    ///
    /// # Panics
    /// If `ranges` does not have one entry per frame.
    pub fn from_background(
        background: &Background,
        ranges: &[(f64, f64)],
        k_grid: &Intrinsics,
        config: &SceneConfig,
    ) -> SceneCloud {
        assert_eq!(ranges.len(), background.num_frames, "one depth range per frame");
        let (width, height) = (background.width, background.height);
        let mut depth_m = background.median_depth(ranges);
        let seen: Vec<bool> = depth_m.iter().map(|d| d.is_finite()).collect();
        let kept: Vec<bool> = if config.clean_edges {
            let edges = discontinuities(&depth_m, &seen, width, height, config);
            let edges = dilate(&edges, width, height, config.edge_erosion_px);
            seen.iter().zip(&edges).map(|(s, e)| *s && !*e).collect()
        } else {
            seen.clone()
        };
        let (points, pixels): (Vec<DVec3>, Vec<u32>) = (0..width * height)
            .filter(|&i| kept[i])
            .map(|i| {
                let (u, v) = ((i % width) as f64 + 0.5, (i / width) as f64 + 0.5);
                let d = f64::from(depth_m[i]);
                (DVec3::new(d * (u - k_grid.cx) / k_grid.fx, d * (v - k_grid.cy) / k_grid.fy, d), i as u32)
            })
            .unzip();
        fill_holes(&mut depth_m, &kept, width, height, config.fill_window_px);
        let floor = fit_floor(&points, &config.floor);
        let coordinates: Vec<[f64; 3]> = points.iter().map(|p| p.to_array()).collect();
        let tree = if points.is_empty() {
            None
        } else {
            ImmutableKdTree::new_from_slice(&coordinates)
                .inspect_err(|e| log::warn!("scene cloud: no k-d tree ({e}); nearest points by brute force"))
                .ok()
        };
        SceneCloud { width, height, intrinsics: *k_grid, depth_m, seen, kept, points, pixels, floor, tree }
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The floor plane found by RANSAC when the cloud was built ([`FloorConfig`]), if any.
    pub fn floor_plane(&self) -> Option<Plane> {
        self.floor
    }

    /// Unit gravity, camera frame: down the floor's normal, or the camera's +y (down in the
    /// image) when no floor was found.
    pub fn gravity(&self) -> DVec3 {
        self.floor.map_or(DVec3::Y, |f| -f.normal)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::scene::test_room::{H, T, W, fit_ranges, raw, synthetic};
    use crate::observe::Frames;

    #[test]
    fn the_median_is_the_background_depth_and_always_hidden_pixels_are_holes() {
        let s = synthetic();
        let cloud = SceneCloud::build(&s.obs, &fit_ranges(&s), &s.k, &raw()).unwrap();
        // Seen = some frame had no person within the 5 × 5 window.
        let masks = s.obs.masks.as_ref().unwrap().view();
        let expected: Vec<bool> = (0..H * W)
            .map(|i| {
                let (u, v) = ((i % W) as isize, (i / W) as isize);
                (0..T).any(|t| {
                    (-2..=2).all(|dv: isize| {
                        (-2..=2).all(|du: isize| {
                            let (x, y) = (u + du, v + dv);
                            x < 0
                                || y < 0
                                || x >= W as isize
                                || y >= H as isize
                                || masks[[t, y as usize, x as usize]] == 0
                        })
                    })
                })
            })
            .collect();
        assert_eq!(cloud.seen, expected);
        let holes = expected.iter().filter(|s| !**s).count();
        assert!(holes > 100, "the ball always hides {holes} pixels");
        let mut worst = 0.0f64;
        for i in (0..H * W).filter(|&i| cloud.seen[i]) {
            worst = worst.max((f64::from(cloud.depth_m[i]) - s.room_m[i]).abs() / s.room_m[i]);
        }
        assert!(worst < 0.01, "median depth off by {:.2} %", 100.0 * worst);
        // Holes are filled in the map, with depths of the room around them; no points there.
        assert!(cloud.depth_m.iter().all(|d| d.is_finite() && (1.5..12.0).contains(d)));
        assert_eq!(cloud.points.len(), H * W - holes);
        assert!(cloud.pixels.iter().all(|&i| cloud.seen[i as usize]));
    }

    #[test]
    fn no_depth_no_scene_no_masks_all_background_no_background_no_points() {
        let mut s = synthetic();
        let k = s.k;
        let config = SceneConfig::default();
        let depth = s.obs.depth.take();
        assert!(SceneCloud::build(&s.obs, &s.ranges, &k, &config).is_none());
        s.obs.depth = depth;
        let masks = s.obs.masks.take();
        let cloud = SceneCloud::build(&s.obs, &s.ranges, &k, &config).unwrap();
        assert!(cloud.seen.iter().all(|s| *s));
        // Everything a person: nothing seen, an empty cloud, gravity down the camera's y.
        s.obs.masks = masks.map(|m| Frames::from(m.view().mapv(|_| 1)));
        let cloud = SceneCloud::build(&s.obs, &s.ranges, &k, &config).unwrap();
        assert!(cloud.is_empty() && cloud.seen.iter().all(|s| !*s));
        assert!(cloud.nearest(DVec3::ZERO).is_none() && cloud.nearest_mean(DVec3::ZERO, 32).is_none());
        assert_eq!((cloud.floor_plane(), cloud.gravity()), (None, DVec3::Y));
        assert!(cloud.depth_m.iter().all(|d| d.is_nan()));
    }
}
