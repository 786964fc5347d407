//! The static scene as one point cloud (DESIGN §1 "Scene"; research/reference-implementation.md
//! §4.2 and §2.9): each frame's background depth in metres, a per-pixel median over time, cleaned
//! of depth discontinuities and back-projected through the depth grid's camera. The contact and
//! slip terms pull feet onto it, and its floor plane gives gravity.
//!
//! Per frame t and depth-grid pixel (u, v), eq. 3 turns the normalised disparity d ∈ [0, 1]
//! (1 = nearest) into metric depth D along the optical axis:
//!
//! ```text
//! 1/D = d · (1/z_near,t − 1/z_far,t) + 1/z_far,t
//! ```
//!
//! [`SceneCloud::build`] runs these steps:
//! 1. **Background samples** ([`Background`]): (t, u, v) counts when no person covers the pixel
//!    after every person of frame t is dilated by [`SceneConfig::person_dilation_px`] mask pixels
//!    (mask edges and the blur of the depth network at a person's outline stay out); masks on
//!    another grid are sampled at depth-pixel centres. This depends on the masks only, so a fit
//!    that rebuilds the cloud as its depth ranges change makes it once ([`SceneCloud::from_background`]).
//! 2. **Temporal median** of D over a pixel's background samples. Pixels never seen as
//!    background are holes (`seen = false`). The median, not the mean, because the per-frame
//!    ranges disagree while the fit runs and the depth network is wrong now and then.
//! 3. **Edge cleanup**: pixels on depth discontinuities are dropped (see [`SceneConfig`]): a
//!    pixel whose depth differs from a 4-neighbour's by a large ratio, or whose inverse depth no
//!    plane through either pair of its neighbours explains, then a dilation of those by
//!    [`SceneConfig::edge_erosion_px`]. Such "flying pixels" mix the depths of a near and a far
//!    surface and would put points in mid-air, where a foot would be pulled onto them.
//! 4. **Hole filling** of the map only (`depth_m`): every pixel not kept gets the median of the
//!    kept (or already filled) pixels in a [`SceneConfig::fill_window_px`] window, repeated until
//!    the map is full. The cloud gets only pixels really seen, as the reference's.
//! 5. **Back-projection** of the kept pixels: X = D · K⁻¹ [u + 0.5, v + 0.5, 1]ᵀ (pixel centres),
//!    camera frame, metres.
//! 6. A **k-d tree** over the points for the contact term's nearest-neighbour queries, and the
//!    **floor plane** by RANSAC ([`FloorConfig`]).
//!
//! Differences to the reference: it back-projects edge pixels too, with their depth replaced by
//! the hole filler's (which puts them on whichever surface dominates the 7×7 window); here they
//! are left out. Its edge test is a Sobel magnitude against 3× the image's mean, a threshold that
//! moves with the image's content and that large gradients on a plane seen at a grazing angle (a
//! far floor) pass as readily as an outline; here the residual test spares planes at any angle
//! and the step test has a fixed meaning (a depth ratio between neighbours). It searches the
//! cloud by brute force; a k-d tree here.

use std::num::NonZero;

use glam::DVec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

use crate::observe::Observations;
use crate::video::Intrinsics;

/// How the cloud is made. Pixel sizes are in pixels of the grid named.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneConfig {
    /// Radius of the square dilation of every person's mask before the rest counts as background,
    /// mask pixels: 2 = a 5 × 5 window, the paper's and the reference's (which erodes the
    /// background mask by as much).
    pub person_dilation_px: usize,
    /// Remove pixels on depth discontinuities (step 3). Off only to see what it removes.
    pub clean_edges: bool,
    /// A pixel is on a discontinuity when |ln D − ln D'| > this for one of its 4-neighbours D'
    /// (0.15: depths more than 16 % apart). A floor seen at a grazing angle changes its log depth
    /// by about z / (h · f) per pixel (camera height h, focal f in grid pixels): 0.15 keeps it up
    /// to 19 m for a camera 1.6 m high on a 160 × 90 grid at 60° (f = 78 px).
    pub edge_step: f64,
    /// A pixel is on a discontinuity when, along x or along y, neither pair of neighbours on one
    /// side extrapolates linearly to its inverse depth within this fraction of it. Inverse depth
    /// is exactly linear in (u, v) over any plane, so planes at any angle and the creases where
    /// two planes meet pass, while a pixel that mixes a near and a far surface fails even when
    /// the step is small. 0.03 catches a half-mixed pixel between depths 6 % apart.
    pub edge_residual: f64,
    /// Radius of the square dilation of the discontinuity pixels before they are removed, depth
    /// pixels (1 = 3 × 3: the neighbours of a mixed pixel often carry some of the other surface).
    pub edge_erosion_px: usize,
    /// Side of the window whose kept pixels fill a hole (odd; the reference: 7).
    pub fill_window_px: usize,
    /// The per-pixel temporal median reads at most this many frames, evenly spread over the
    /// video: a static background needs no more, and the samples (8 bytes per pixel-frame) are
    /// the largest thing the scene holds, so without a cap they would grow with the video.
    pub background_frames: usize,
    /// Number of nearest scene points the contact term averages (the reference: 32); see
    /// [`SceneCloud::nearest_mean`].
    pub k_nearest: usize,
    pub floor: FloorConfig,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            person_dilation_px: 2,
            clean_edges: true,
            edge_step: 0.15,
            edge_residual: 0.03,
            edge_erosion_px: 1,
            fill_window_px: 7,
            background_frames: 128,
            k_nearest: 32,
            floor: FloorConfig::default(),
        }
    }
}

/// The floor by RANSAC: planes through three random points of the cloud, kept when the plane
/// lies below the camera and its upward normal is within `max_tilt_deg` of the camera's up
/// (0, −1, 0); the one with the most points within `inlier_m` wins, refined by least squares on
/// its inliers. Deterministic: a fixed seed and no threads.
#[derive(Debug, Clone, PartialEq)]
pub struct FloorConfig {
    /// Largest angle between the floor's normal and the camera's up, degrees (a camera is rarely
    /// rolled or pitched more than this against the floor).
    pub max_tilt_deg: f64,
    /// Distance from the plane within which a point supports it, metres.
    pub inlier_m: f64,
    /// Number of three-point hypotheses.
    pub hypotheses: usize,
    /// Hypotheses are scored on at most this many points (evenly strided over the cloud); the
    /// winner's inliers are then taken from all points.
    pub score_points: usize,
    /// Fewer inliers than this fraction of the cloud: no floor.
    pub min_inlier_fraction: f64,
    pub seed: u64,
}

impl Default for FloorConfig {
    fn default() -> Self {
        Self {
            max_tilt_deg: 35.0,
            inlier_m: 0.03,
            hypotheses: 256,
            score_points: 4096,
            min_inlier_fraction: 0.05,
            seed: 0x5CE7E,
        }
    }
}

/// A plane n · x + offset = 0 in the camera frame, n unit; as `gt.json`'s floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal pointing up (against gravity), camera frame: about (0, −1, 0) for a level camera.
    pub normal: DVec3,
    /// Metres: the camera's height above the plane when the normal points up.
    pub offset: f64,
}

impl Plane {
    /// Signed distance of `p` above the plane (along the normal), metres.
    pub fn height(&self, p: DVec3) -> f64 {
        self.normal.dot(p) + self.offset
    }

    /// The least-squares plane (total least squares: the centroid and the direction of least
    /// variance), its normal towards camera up; `None` for fewer than three points.
    pub fn fit(points: &[DVec3]) -> Option<Plane> {
        if points.len() < 3 {
            return None;
        }
        let centroid = points.iter().sum::<DVec3>() / points.len() as f64;
        let mut c = [[0.0; 3]; 3];
        for p in points {
            let d = (*p - centroid).to_array();
            for (i, row) in c.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v += d[i] * d[j];
                }
            }
        }
        let mut normal = smallest_eigenvector(c);
        if normal.dot(DVec3::NEG_Y) < 0.0 {
            normal = -normal;
        }
        Some(Plane { normal, offset: -normal.dot(centroid) })
    }
}

/// `count` frame numbers evenly spread over `0..frames` (all of them when there are fewer),
/// ascending, the first and the last included.
fn spread_frames(frames: usize, count: usize) -> Vec<usize> {
    if frames <= count {
        return (0..frames).collect();
    }
    match count {
        0 => Vec::new(),
        1 => vec![0],
        _ => (0..count).map(|i| (i * (frames - 1) + (count - 1) / 2) / (count - 1)).collect(),
    }
}

/// Each pixel's background samples over the video: which frames saw the background there, and
/// the normalised disparity they saw. Pixel-major, so that a median per pixel reads contiguous
/// memory; 8 bytes a sample (about 35 MB for 300 frames of 160 × 90).
#[derive(Debug, Clone, PartialEq)]
pub struct Background {
    width: usize,
    height: usize,
    num_frames: usize,
    /// [H·W + 1]: pixel i's samples are `offsets[i]..offsets[i + 1]`.
    offsets: Vec<usize>,
    /// Frame index of each sample.
    frame: Vec<u32>,
    /// Normalised disparity of each sample.
    disparity: Vec<f32>,
}

impl Background {
    /// The background samples of an observation cache (step 1), or `None` without depth (or
    /// with an empty depth grid). With no masks every pixel of every frame is background. At most
    /// [`SceneConfig::background_frames`] frames, evenly spread, give samples.
    pub fn from_observations(obs: &Observations, config: &SceneConfig) -> Option<Self> {
        let depth = obs.depth.as_ref()?;
        let (frames, hd, wd) = depth.dim();
        if hd == 0 || wd == 0 {
            return None;
        }
        let masks = match &obs.masks {
            Some(masks) if masks.dim().0 == frames && masks.dim().1 > 0 && masks.dim().2 > 0 => Some(masks),
            Some(masks) => {
                log::warn!(
                    "the masks are {:?} and the depth has {frames} frames: the scene ignores the masks",
                    masks.dim()
                );
                None
            }
            None => None,
        };
        let chosen = spread_frames(frames, config.background_frames);
        // Only the chosen frames are read (and, from a mapped cache, paged in).
        let mut disparity = vec![0f32; chosen.len() * hd * wd];
        disparity.par_chunks_mut(hd * wd).zip(&chosen).for_each(|(out, &t)| {
            for (o, d) in out.iter_mut().zip(depth.frame(t).iter()) {
                *o = *d;
            }
        });
        let background = masks.map(|masks| {
            let (_, hm, wm) = masks.dim();
            let mut background = vec![false; chosen.len() * hd * wd];
            background.par_chunks_mut(hd * wd).zip(&chosen).for_each(|(out, &t)| {
                let labels = masks.frame(t);
                let labels = labels.as_standard_layout();
                let labels = labels.as_slice().expect("standard layout");
                background_on_grid(labels, wm, hm, config.person_dilation_px, wd, hd, out)
            });
            background
        });
        let mut samples = Self::from_frames(wd, hd, &disparity, background.as_deref());
        // Positions among the chosen frames back to the video's frame numbers.
        for f in &mut samples.frame {
            *f = chosen[*f as usize] as u32;
        }
        samples.num_frames = frames;
        Some(samples)
    }

    /// The samples from plain arrays: `disparity` is [T, H, W] row-major normalised disparity,
    /// `background` (same shape) says where the background was seen; `None` = everywhere.
    /// Non-finite disparities are left out.
    ///
    /// # Panics
    /// If the grid is empty or the arrays' lengths are not T · H · W (a caller's invariant).
    pub fn from_frames(width: usize, height: usize, disparity: &[f32], background: Option<&[bool]>) -> Self {
        let n = width * height;
        assert!(n > 0 && disparity.len().is_multiple_of(n), "disparity is not [T, {height}, {width}]");
        assert!(
            background.is_none_or(|b| b.len() == disparity.len()),
            "background and disparity differ in size"
        );
        let num_frames = disparity.len() / n;
        let keep = |i: usize| background.is_none_or(|b| b[i]) && disparity[i].is_finite();
        // Per row: count, then fill. Both passes read each frame's row contiguously.
        let rows: Vec<(Vec<usize>, Vec<u32>, Vec<f32>)> = (0..height)
            .into_par_iter()
            .map(|v| {
                let mut counts = vec![0usize; width];
                for t in 0..num_frames {
                    let row = t * n + v * width;
                    for (u, c) in counts.iter_mut().enumerate() {
                        *c += usize::from(keep(row + u));
                    }
                }
                let mut cursor: Vec<usize> = counts
                    .iter()
                    .scan(0, |acc, &c| {
                        let start = *acc;
                        *acc += c;
                        Some(start)
                    })
                    .collect();
                let total: usize = counts.iter().sum();
                let (mut frame, mut values) = (vec![0u32; total], vec![0f32; total]);
                for t in 0..num_frames {
                    let row = t * n + v * width;
                    for (u, at) in cursor.iter_mut().enumerate() {
                        if keep(row + u) {
                            frame[*at] = t as u32;
                            values[*at] = disparity[row + u];
                            *at += 1;
                        }
                    }
                }
                (counts, frame, values)
            })
            .collect();
        let total: usize = rows.iter().map(|r| r.1.len()).sum();
        let mut offsets = Vec::with_capacity(n + 1);
        offsets.push(0);
        let (mut frame, mut values) = (Vec::with_capacity(total), Vec::with_capacity(total));
        for (counts, f, d) in rows {
            for c in counts {
                offsets.push(offsets.last().copied().unwrap_or(0) + c);
            }
            frame.extend_from_slice(&f);
            values.extend_from_slice(&d);
        }
        Self { width, height, num_frames, offsets, frame, disparity: values }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn num_frames(&self) -> usize {
        self.num_frames
    }

    /// How many frames saw the background at pixel `i` (row-major).
    pub fn samples(&self, i: usize) -> usize {
        self.offsets[i + 1] - self.offsets[i]
    }

    /// Step 2: per pixel the median metric depth over its samples, metres; NaN where none.
    /// For an even count the mean of the two middle depths. The median of D is taken on
    /// 1/D = d·a_t + b_t, which is monotone in D, so no division per sample.
    fn median_depth(&self, ranges: &[(f64, f64)]) -> Vec<f32> {
        // Per frame (a_t, b_t); NaN for a range that is not 0 < z_near < z_far: left out.
        let inverse: Vec<(f32, f32)> = ranges
            .iter()
            .map(|&(near, far)| {
                if near > 0.0 && far > near && far.is_finite() {
                    ((1.0 / near - 1.0 / far) as f32, (1.0 / far) as f32)
                } else {
                    (f32::NAN, f32::NAN)
                }
            })
            .collect();
        let mut depth = vec![f32::NAN; self.width * self.height];
        depth.par_chunks_mut(self.width).enumerate().for_each(|(v, row)| {
            let mut q: Vec<f32> = Vec::with_capacity(self.num_frames);
            for (u, out) in row.iter_mut().enumerate() {
                let i = v * self.width + u;
                let range = self.offsets[i]..self.offsets[i + 1];
                q.clear();
                q.extend(self.frame[range.clone()].iter().zip(&self.disparity[range]).filter_map(
                    |(&t, &d)| {
                        let (a, b) = inverse[t as usize];
                        // Not `mul_add`: without FMA in the target it is a library call.
                        let x = d * a + b;
                        (x > 0.0).then_some(x)
                    },
                ));
                *out = median_of_inverse(&mut q);
            }
        });
        depth
    }
}

/// The median of 1/x over `q` (all > 0 and finite), reordering `q`; NaN when empty.
fn median_of_inverse(q: &mut [f32]) -> f32 {
    let n = q.len();
    if n == 0 {
        return f32::NAN;
    }
    // Positive floats order as their bit patterns: integer comparisons are the fastest.
    let (lower, mid, _) = q.select_nth_unstable_by_key(n / 2, |x| x.to_bits());
    let hi = 1.0 / *mid;
    if n % 2 == 1 {
        return hi;
    }
    // The other middle element is the largest of the lower part.
    let lo = lower.iter().copied().fold(f32::MIN, f32::max);
    0.5 * (hi + 1.0 / lo)
}

/// Step 1 for one frame: `out` [hd·wd] is true where no person covers the depth pixel's centre
/// after dilating the persons of `labels` [hm·wm] by `radius` mask pixels.
fn background_on_grid(
    labels: &[u8],
    wm: usize,
    hm: usize,
    radius: usize,
    wd: usize,
    hd: usize,
    out: &mut [bool],
) {
    let person: Vec<bool> = labels.iter().map(|&l| l != 0).collect();
    let covered = dilate(&person, wm, hm, radius);
    // Depth pixel centre (u + 0.5) · wm / wd in mask pixels.
    let to_mask = |i: usize, from: usize, to: usize| (((2 * i + 1) * to) / (2 * from)).min(to - 1);
    let cols: Vec<usize> = (0..wd).map(|u| to_mask(u, wd, wm)).collect();
    for v in 0..hd {
        let row = to_mask(v, hd, hm) * wm;
        for (u, &c) in cols.iter().enumerate() {
            out[v * wd + u] = !covered[row + c];
        }
    }
}

/// Square binary dilation with a (2r + 1)² window, by running counts along rows then columns.
fn dilate(set: &[bool], width: usize, height: usize, radius: usize) -> Vec<bool> {
    if radius == 0 || !set.contains(&true) {
        return set.to_vec();
    }
    // Along rows: the count of set pixels in [u − r, u + r], kept as the window slides.
    let mut rows = vec![false; set.len()];
    for (src, dst) in set.chunks_exact(width).zip(rows.chunks_exact_mut(width)) {
        let mut count: usize = src[..radius.min(width)].iter().map(|&b| usize::from(b)).sum();
        for (u, out) in dst.iter_mut().enumerate() {
            if u + radius < width {
                count += usize::from(src[u + radius]);
            }
            if u > radius {
                count -= usize::from(src[u - radius - 1]);
            }
            *out = count > 0;
        }
    }
    // Along columns: one count per column, updated a whole row at a time (contiguous memory).
    fn add(counts: &mut [u32], row: &[bool], sign: i32) {
        for (c, &b) in counts.iter_mut().zip(row) {
            *c = c.wrapping_add_signed(sign * i32::from(b));
        }
    }
    let row = |v: usize| &rows[v * width..(v + 1) * width];
    let mut counts = vec![0u32; width];
    let mut out = vec![false; set.len()];
    for v in 0..radius.min(height) {
        add(&mut counts, row(v), 1);
    }
    for v in 0..height {
        if v + radius < height {
            add(&mut counts, row(v + radius), 1);
        }
        if v > radius {
            add(&mut counts, row(v - radius - 1), -1);
        }
        for (o, &c) in out[v * width..(v + 1) * width].iter_mut().zip(&counts) {
            *o = c > 0;
        }
    }
    out
}

/// Step 3: true where a seen pixel is on a depth discontinuity (see [`SceneConfig::edge_step`]
/// and [`SceneConfig::edge_residual`]).
fn discontinuities(
    depth: &[f32],
    seen: &[bool],
    width: usize,
    height: usize,
    config: &SceneConfig,
) -> Vec<bool> {
    let at = |u: isize, v: isize| -> Option<f32> {
        let inside = u >= 0 && v >= 0 && (u as usize) < width && (v as usize) < height;
        let i = if inside { v as usize * width + u as usize } else { 0 };
        (inside && seen[i]).then(|| depth[i])
    };
    let (step, residual) = (config.edge_step as f32, config.edge_residual as f32);
    (0..width * height)
        .into_par_iter()
        .map(|i| {
            if !seen[i] {
                return false;
            }
            let (u, v) = ((i % width) as isize, (i / width) as isize);
            let d = depth[i];
            let q = 1.0 / d;
            [(1, 0), (0, 1)].into_iter().any(|(du, dv)| {
                let side = |s: isize| (at(u + s * du, v + s * dv), at(u + 2 * s * du, v + 2 * s * dv));
                let (a, b) = (side(-1), side(1));
                // A large depth ratio to a neighbour.
                let jump = [a.0, b.0].into_iter().flatten().any(|n| (n / d).ln().abs() > step);
                // No one-sided linear extrapolation of inverse depth reaches this pixel; with only
                // one neighbour on a side, that neighbour's value stands in for the line.
                let predictions = [a, b].map(|s| match s {
                    (Some(n1), Some(n2)) => Some(2.0 / n1 - 1.0 / n2),
                    (Some(n1), None) => Some(1.0 / n1),
                    _ => None,
                });
                // A pixel with no neighbour along this axis has no evidence against it.
                let unexplained = predictions.iter().any(Option::is_some)
                    && !predictions.iter().flatten().any(|p| (p - q).abs() <= residual * q);
                jump || unexplained
            })
        })
        .collect()
}

/// Step 4: fills every pixel of `depth` where `keep` is false with the median of the kept or
/// already-filled pixels in a `window` × `window` window, pass after pass (each pass reads
/// the previous one's result, so the order of pixels does not matter) until nothing changes.
fn fill_holes(depth: &mut [f32], keep: &[bool], width: usize, height: usize, window: usize) {
    let r = (window / 2).max(1) as isize;
    let mut known = keep.to_vec();
    let mut todo: Vec<usize> = (0..width * height).filter(|&i| !known[i]).collect();
    if todo.len() == width * height {
        return;
    }
    while !todo.is_empty() {
        let filled: Vec<Option<f32>> = todo
            .par_iter()
            .map_init(Vec::new, |values: &mut Vec<f32>, &i| {
                let (u, v) = ((i % width) as isize, (i / width) as isize);
                values.clear();
                for y in (v - r).max(0)..(v + r + 1).min(height as isize) {
                    for x in (u - r).max(0)..(u + r + 1).min(width as isize) {
                        let j = y as usize * width + x as usize;
                        if known[j] {
                            values.push(depth[j]);
                        }
                    }
                }
                if values.is_empty() {
                    return None;
                }
                let n = values.len();
                let (lower, mid, _) = values.select_nth_unstable_by(n / 2, f32::total_cmp);
                let hi = *mid;
                Some(if n % 2 == 1 {
                    hi
                } else {
                    0.5 * (hi + lower.iter().copied().fold(f32::MIN, f32::max))
                })
            })
            .collect();
        let mut rest = Vec::with_capacity(todo.len());
        for (&i, value) in todo.iter().zip(&filled) {
            match value {
                Some(d) => depth[i] = *d,
                None => rest.push(i),
            }
        }
        if rest.len() == todo.len() {
            break;
        }
        for (&i, value) in todo.iter().zip(&filled) {
            known[i] |= value.is_some();
        }
        todo = rest;
    }
}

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
    tree: Option<ImmutableKdTree<f64, 3>>,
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

    /// The point nearest to `p` and its Euclidean distance from `p`, metres; `None` for an empty
    /// cloud.
    pub fn nearest(&self, p: DVec3) -> Option<(DVec3, f64)> {
        let i = *self.nearest_indices(p, 1).first()?;
        let q = self.points[i];
        Some((q, q.distance(p)))
    }

    /// The mean p̄ of the `k` points nearest to `p` (all of them when the cloud has fewer) and
    /// the distance ‖p − p̄‖ from `p` to that **mean**, metres; `None` for an empty cloud or
    /// k = 0. The contact term pulls a body's lowest vertex to p̄ and gates on this distance
    /// (ζ = 20 cm), so the gate measures the same gap the pull closes: over a floor p̄ lies on
    /// the floor below `p` and the distance is the height above it.
    pub fn nearest_mean(&self, p: DVec3, k: usize) -> Option<(DVec3, f64)> {
        let indices = self.nearest_indices(p, k);
        if indices.is_empty() {
            return None;
        }
        let mean = indices.iter().map(|&i| self.points[i]).sum::<DVec3>() / indices.len() as f64;
        Some((mean, mean.distance(p)))
    }

    /// Indices of the `k` nearest points, nearest first.
    fn nearest_indices(&self, p: DVec3, k: usize) -> Vec<usize> {
        let Some(k) = NonZero::new(k.min(self.points.len())) else {
            return Vec::new();
        };
        match &self.tree {
            Some(tree) => tree
                .query(&p.to_array())
                .nearest_n::<SquaredEuclidean<f64>>(k)
                .execute()
                .into_iter()
                .map(|r| r.item as usize)
                .collect(),
            None => brute_force_nearest(&self.points, p, k.get()),
        }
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

/// The `k` points nearest to `p` by sorting all of them.
fn brute_force_nearest(points: &[DVec3], p: DVec3, k: usize) -> Vec<usize> {
    let mut order: Vec<(f64, usize)> =
        points.iter().enumerate().map(|(i, q)| (q.distance_squared(p), i)).collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    order.into_iter().take(k).map(|(_, i)| i).collect()
}

/// SplitMix64: a tiny deterministic generator for RANSAC's samples.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in 0..n (n > 0), by the multiply-shift method.
    fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next()) * n as u128) >> 64) as usize
    }
}

/// Step 6: the floor by RANSAC (see [`FloorConfig`]).
fn fit_floor(points: &[DVec3], config: &FloorConfig) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let min_cos = config.max_tilt_deg.to_radians().cos();
    let stride = points.len().div_ceil(config.score_points.max(1));
    let scored: Vec<DVec3> = points.iter().step_by(stride).copied().collect();
    let count = |plane: &Plane, among: &[DVec3]| {
        among.iter().filter(|p| plane.height(**p).abs() < config.inlier_m).count()
    };
    let mut rng = SplitMix(config.seed);
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..config.hypotheses {
        let [a, b, c] = [0; 3].map(|_| points[rng.below(points.len())]);
        let cross = (b - a).cross(c - a);
        let Some(mut normal) = cross.try_normalize() else { continue };
        if normal.dot(DVec3::NEG_Y) < 0.0 {
            normal = -normal;
        }
        let plane = Plane { normal, offset: -normal.dot(a) };
        // The floor is below the camera: the camera (the origin) is above it.
        if normal.dot(DVec3::NEG_Y) < min_cos || plane.offset <= 0.0 {
            continue;
        }
        let n = count(&plane, &scored);
        if best.is_none_or(|(m, _)| n > m) {
            best = Some((n, plane));
        }
    }
    let (_, mut plane) = best?;
    // Least squares on the inliers, twice: the second pass takes the inliers of the refined plane.
    for _ in 0..2 {
        let inliers: Vec<DVec3> =
            points.iter().filter(|p| plane.height(**p).abs() < config.inlier_m).copied().collect();
        plane = Plane::fit(&inliers)?;
    }
    let support = count(&plane, points) as f64 / points.len() as f64;
    let level = plane.normal.dot(DVec3::NEG_Y) >= min_cos && plane.offset > 0.0;
    (level && support >= config.min_inlier_fraction).then_some(plane)
}

/// The eigenvector of the smallest eigenvalue of a symmetric 3 × 3 matrix, by cyclic Jacobi
/// rotations (exact to rounding in a few sweeps for 3 × 3; robust when eigenvalues coincide or
/// the matrix is singular, as for points exactly on a plane).
pub(crate) fn smallest_eigenvector(a: [[f64; 3]; 3]) -> DVec3 {
    let (values, vectors) = symmetric_eigen(a);
    let i = (0..3).min_by(|&i, &j| values[i].total_cmp(&values[j])).unwrap_or(0);
    vectors[i]
}

/// The eigenvalues of a symmetric 3 × 3 matrix in increasing order.
pub(crate) fn symmetric_eigenvalues(a: [[f64; 3]; 3]) -> [f64; 3] {
    let (mut values, _) = symmetric_eigen(a);
    values.sort_by(f64::total_cmp);
    values
}

/// Eigenvalues and unit eigenvectors of a symmetric 3 × 3 matrix (unordered), by cyclic Jacobi.
fn symmetric_eigen(mut a: [[f64; 3]; 3]) -> ([f64; 3], [DVec3; 3]) {
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let scale: f64 = a.iter().flatten().map(|x| x * x).sum();
    for _ in 0..50 {
        let off = a[0][1] * a[0][1] + a[0][2] * a[0][2] + a[1][2] * a[1][2];
        if off <= 1e-30 * scale || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            // The rotation that zeroes a[p][q] (Numerical Recipes' stable form).
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for row in a.iter_mut() {
                let (x, y) = (row[p], row[q]);
                row[p] = c * x - s * y;
                row[q] = s * x + c * y;
            }
            let (x, y) = (a[p], a[q]);
            a[p] = [0, 1, 2].map(|k| c * x[k] - s * y[k]);
            a[q] = [0, 1, 2].map(|k| s * x[k] + c * y[k]);
            for row in v.iter_mut() {
                let (x, y) = (row[p], row[q]);
                row[p] = c * x - s * y;
                row[q] = s * x + c * y;
            }
        }
    }
    let vector = |i: usize| DVec3::new(v[0][i], v[1][i], v[2][i]).normalize();
    ([a[0][0], a[1][1], a[2][2]], [vector(0), vector(1), vector(2)])
}

#[cfg(test)]
mod tests {
    use ndarray::Array3;

    use super::*;
    use crate::observe::{FrameDetections, Frames, Meta};
    use crate::synth::Rig;

    const W: usize = 160;
    const H: usize = 90;
    const T: usize = 30;
    /// Sub-samples per pixel side: pixels average the inverse depth of 4 × 4 rays, so a pixel on
    /// an object's outline mixes two depths, as a depth network's pixels do.
    const SUB: usize = 4;
    /// The room (world frame: y up, floor y = 0, camera at (0, 1.6, 0) tilted down 12°): the
    /// floor, a wall at z = 9 m and a box on the floor, in front of the wall.
    const WALL_Z: f64 = 9.0;
    const BOX_MIN: DVec3 = DVec3::new(-1.6, 0.0, 4.0);
    const BOX_MAX: DVec3 = DVec3::new(-0.6, 0.9, 4.8);
    /// A "person": a ball drifting 30 cm sideways over the video, always hiding a core of pixels.
    const PERSON_RADIUS: f64 = 0.45;

    fn person_centre(t: usize) -> DVec3 {
        DVec3::new(-0.15 + 0.3 * t as f64 / (T - 1) as f64, 1.0, 3.0)
    }

    fn box_hit(c: DVec3, d: DVec3) -> Option<f64> {
        let (mut near, mut far) = (f64::NEG_INFINITY, f64::INFINITY);
        for a in 0..3 {
            if d[a].abs() < 1e-12 {
                if c[a] < BOX_MIN[a] || c[a] > BOX_MAX[a] {
                    return None;
                }
                continue;
            }
            let (t1, t2) = ((BOX_MIN[a] - c[a]) / d[a], (BOX_MAX[a] - c[a]) / d[a]);
            near = near.max(t1.min(t2));
            far = far.min(t1.max(t2));
        }
        (far >= near && near > 0.0).then_some(near)
    }

    fn sphere_hit(c: DVec3, d: DVec3, centre: DVec3, r: f64) -> Option<f64> {
        let oc = c - centre;
        let (a, b, k) = (d.length_squared(), oc.dot(d), oc.length_squared() - r * r);
        let disc = b * b - a * k;
        (disc >= 0.0).then(|| (-b - disc.sqrt()) / a).filter(|s| *s > 0.0)
    }

    /// Depth along the camera's z of the room along the world ray `d` from `c` (the camera ray
    /// has z = 1 in the camera frame, so the ray parameter is the depth).
    fn room_depth(c: DVec3, d: DVec3) -> f64 {
        let mut s = f64::INFINITY;
        if d.y < 0.0 {
            s = s.min(-c.y / d.y);
        }
        if d.z > 0.0 {
            s = s.min((WALL_Z - c.z) / d.z);
        }
        box_hit(c, d).map_or(s, |b| s.min(b))
    }

    /// Distance of a world point from the room's surfaces, metres.
    fn off_surface(p: DVec3) -> f64 {
        let outside = (BOX_MIN - p).max(p - BOX_MAX).max(DVec3::ZERO).length();
        let inside = (p - BOX_MIN).min(BOX_MAX - p).min_element();
        let to_box = if outside > 0.0 { outside } else { inside };
        p.y.abs().min((p.z - WALL_Z).abs()).min(to_box)
    }

    struct Synthetic {
        rig: Rig,
        k: Intrinsics,
        obs: Observations,
        /// The per-frame ranges the disparity was made with.
        ranges: Vec<(f64, f64)>,
        /// [H·W] the room's depth per pixel as a pixel sees it (1 / mean of the rays' 1/z).
        room_m: Vec<f64>,
    }

    fn uniform(seed: u64) -> f64 {
        (SplitMix(seed).next() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn synthetic() -> Synthetic {
        let rig = Rig::DEFAULT;
        let k = Intrinsics::default_for(W as u32, H as u32);
        let c = rig.position();
        let to_world = rig.world_to_camera().transpose();
        let rays: Vec<DVec3> = (0..H * W * SUB * SUB)
            .map(|j| {
                let (i, s) = (j / (SUB * SUB), j % (SUB * SUB));
                let x = (i % W) as f64 + ((s % SUB) as f64 + 0.5) / SUB as f64;
                let y = (i / W) as f64 + ((s / SUB) as f64 + 0.5) / SUB as f64;
                to_world * DVec3::new((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0)
            })
            .collect();
        let room: Vec<f64> = rays.iter().map(|d| room_depth(c, *d)).collect();
        let room_m: Vec<f64> = room
            .chunks(SUB * SUB)
            .map(|z| (SUB * SUB) as f64 / z.iter().map(|z| 1.0 / z).sum::<f64>())
            .collect();
        let ranges: Vec<(f64, f64)> = (0..T)
            .map(|t| (1.5 + 0.3 * (0.7 * t as f64).sin(), 11.0 + 1.5 * (0.3 * t as f64).cos()))
            .collect();
        let mut disparity = Array3::<f32>::zeros((T, H, W));
        let mut masks = Array3::<u8>::zeros((T, H, W));
        for t in 0..T {
            let (near, far) = ranges[t];
            for i in 0..H * W {
                let sub = i * SUB * SUB..(i + 1) * SUB * SUB;
                let person = |d: DVec3| sphere_hit(c, d, person_centre(t), PERSON_RADIUS);
                let q = rays[sub.clone()]
                    .iter()
                    .zip(&room[sub])
                    .map(|(d, z)| 1.0 / person(*d).map_or(*z, |p| p.min(*z)))
                    .sum::<f64>()
                    / (SUB * SUB) as f64;
                // ±0.2 % noise on the inverse depth, different in every frame.
                let q = q * (1.0 + 0.004 * (uniform((t * H * W + i) as u64) - 0.5));
                let d = (q - 1.0 / far) / (1.0 / near - 1.0 / far);
                assert!((0.0..=1.0).contains(&d), "frame {t} pixel {i}: disparity {d} out of range");
                disparity[[t, i / W, i % W]] = d as f32;
                let centre =
                    to_world * DVec3::new((i % W) as f64 + 0.5 - k.cx, (i / W) as f64 + 0.5 - k.cy, k.fx);
                masks[[t, i / W, i % W]] = u8::from(person(centre / k.fx).is_some());
            }
        }
        let obs = Observations {
            meta: Meta::new(T, 4 * W as u32, 4 * H as u32, 30.0),
            detections: vec![FrameDetections::default(); T],
            depth: Some(disparity.into()),
            masks: Some(masks.into()),
        };
        Synthetic { rig, k, obs, ranges, room_m }
    }

    /// The true ranges, except two frames 15 % off (the median ignores them).
    fn fit_ranges(s: &Synthetic) -> Vec<(f64, f64)> {
        let mut ranges = s.ranges.clone();
        for t in [5, 17] {
            ranges[t] = (ranges[t].0 * 1.15, ranges[t].1 * 1.15);
        }
        ranges
    }

    fn raw() -> SceneConfig {
        SceneConfig { clean_edges: false, ..SceneConfig::default() }
    }

    #[test]
    fn spread_frames_are_even_and_keep_both_ends() {
        assert_eq!(spread_frames(10, 4), vec![0, 3, 6, 9]);
        assert_eq!(spread_frames(5, 8), vec![0, 1, 2, 3, 4]);
        assert_eq!(spread_frames(7, 1), vec![0]);
        assert!(spread_frames(7, 0).is_empty());
        let many = spread_frames(108_000, 128);
        assert_eq!((many.len(), many[0], many[127]), (128, 0, 107_999));
        assert!(many.windows(2).all(|w| w[1] - w[0] >= 850 && w[1] - w[0] <= 851));
    }

    #[test]
    fn the_background_reads_at_most_its_frame_budget_and_keeps_their_numbers() {
        let s = synthetic();
        let config = SceneConfig { background_frames: 4, ..SceneConfig::default() };
        let capped = Background::from_observations(&s.obs, &config).unwrap();
        assert_eq!(capped.num_frames(), T);
        assert!((0..H * W).all(|i| capped.samples(i) <= 4));
        // Each sample is the one the uncapped background holds for the same frame.
        let all = Background::from_observations(&s.obs, &SceneConfig::default()).unwrap();
        let chosen = spread_frames(T, 4);
        for i in (0..H * W).step_by(37) {
            let of = |b: &Background| -> Vec<(u32, f32)> {
                let r = b.offsets[i]..b.offsets[i + 1];
                b.frame[r.clone()].iter().copied().zip(b.disparity[r].iter().copied()).collect()
            };
            let expected: Vec<(u32, f32)> =
                of(&all).into_iter().filter(|(t, _)| chosen.contains(&(*t as usize))).collect();
            assert_eq!(of(&capped), expected, "pixel {i}");
        }
        // The capped median still gives the room: the scene is static.
        let cloud = SceneCloud::from_background(&capped, &s.ranges, &s.k, &raw());
        assert!(!cloud.is_empty());
    }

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
    fn edge_cleanup_removes_flying_pixels_and_keeps_the_planes() {
        let s = synthetic();
        let to_world = |p: DVec3| s.rig.world_to_camera().transpose() * p + s.rig.position();
        let worst =
            |cloud: &SceneCloud| cloud.points.iter().map(|p| off_surface(to_world(*p))).fold(0.0, f64::max);
        let clean = SceneCloud::build(&s.obs, &fit_ranges(&s), &s.k, &SceneConfig::default()).unwrap();
        let raw = SceneCloud::build(&s.obs, &fit_ranges(&s), &s.k, &raw()).unwrap();
        let (clean_worst, raw_worst) = (worst(&clean), worst(&raw));
        assert!(raw_worst > 0.3, "without cleanup pixels mixing the box and the wall float: {raw_worst} m");
        assert!(clean_worst < 0.03, "a point {clean_worst} m off the room's surfaces");
        // Only the outline of the box goes: the floor up to the wall, the wall and the creases stay.
        let (kept, seen) = (clean.points.len(), raw.points.len());
        assert!(kept as f64 > 0.96 * seen as f64, "kept {kept} of {seen} pixels");
        assert!(clean.kept.iter().zip(&clean.seen).all(|(k, s)| !*k || *s));
    }

    #[test]
    fn the_floor_is_found_within_a_degree_and_a_centimetre() {
        let s = synthetic();
        let cloud = SceneCloud::build(&s.obs, &fit_ranges(&s), &s.k, &SceneConfig::default()).unwrap();
        let floor = cloud.floor_plane().expect("a floor");
        let up = s.rig.world_to_camera() * DVec3::Y;
        let angle = floor.normal.angle_between(up).to_degrees();
        assert!(angle < 1.0, "normal {} vs {up}: {angle}°", floor.normal);
        assert!((floor.offset - s.rig.height_m).abs() < 0.01, "offset {}", floor.offset);
        assert!((cloud.gravity() + floor.normal).length() < 1e-12);
        // The same points give the same plane (fixed seed, no threads).
        let again = SceneCloud::build(&s.obs, &fit_ranges(&s), &s.k, &SceneConfig::default()).unwrap();
        assert_eq!(again.floor_plane(), Some(floor));
    }

    #[test]
    fn nearest_queries_match_brute_force() {
        let s = synthetic();
        let cloud = SceneCloud::build(&s.obs, &s.ranges, &s.k, &SceneConfig::default()).unwrap();
        let mut rng = SplitMix(7);
        let mut r = |lo: f64, hi: f64| lo + (hi - lo) * uniform(rng.next());
        for _ in 0..200 {
            let p = DVec3::new(r(-4.0, 4.0), r(-2.0, 2.0), r(1.0, 10.0));
            let brute = brute_force_nearest(&cloud.points, p, cloud.len());
            let (q, d) = cloud.nearest(p).unwrap();
            assert!(
                (d - cloud.points[brute[0]].distance(p)).abs() < 1e-12 && (q.distance(p) - d).abs() < 1e-12
            );
            for k in [1, 32, cloud.len() + 5] {
                let n = k.min(cloud.len());
                let mean = brute[..n].iter().map(|&i| cloud.points[i]).sum::<DVec3>() / n as f64;
                let (m, d) = cloud.nearest_mean(p, k).unwrap();
                assert!((m - mean).length() < 1e-9, "k {k}: {m} vs {mean}");
                assert!((d - mean.distance(p)).abs() < 1e-9);
            }
        }
        assert!(cloud.nearest_mean(DVec3::ZERO, 0).is_none());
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

    #[test]
    fn a_wall_alone_is_no_floor() {
        let wall: Vec<DVec3> = (0..400)
            .map(|i| DVec3::new((i % 20) as f64 * 0.1 - 1.0, (i / 20) as f64 * 0.1 - 1.0, 5.0))
            .collect();
        assert_eq!(fit_floor(&wall, &FloorConfig::default()), None);
        // The same points as a level floor 1.2 m below the camera.
        let floor: Vec<DVec3> = wall.iter().map(|p| DVec3::new(p.x, 1.2, p.y + 4.0)).collect();
        let plane = fit_floor(&floor, &FloorConfig::default()).unwrap();
        assert!((plane.normal - DVec3::NEG_Y).length() < 1e-9 && (plane.offset - 1.2).abs() < 1e-9);
        // A ceiling (above the camera) is not a floor either.
        let ceiling: Vec<DVec3> = floor.iter().map(|p| DVec3::new(p.x, -1.2, p.z)).collect();
        assert_eq!(fit_floor(&ceiling, &FloorConfig::default()), None);
    }

    #[test]
    fn masks_on_a_finer_grid_are_sampled_at_depth_pixel_centres() {
        // An 8 × 8 mask over a 4 × 4 depth grid; a person on mask columns 4..6, rows 0..2.
        let mut labels = vec![0u8; 64];
        for (y, x) in [(0, 4), (0, 5), (1, 4), (1, 5)] {
            labels[y * 8 + x] = 1;
        }
        let mut out = vec![false; 16];
        background_on_grid(&labels, 8, 8, 0, 4, 4, &mut out);
        // Depth pixel (u, v) samples mask pixel (2u + 1, 2v + 1).
        let covered: Vec<usize> = (0..16).filter(|&i| !out[i]).collect();
        assert_eq!(covered, vec![2]);
        // Dilated by 1: mask columns 3..=6, rows 0..=2.
        background_on_grid(&labels, 8, 8, 1, 4, 4, &mut out);
        let covered: Vec<usize> = (0..16).filter(|&i| !out[i]).collect();
        assert_eq!(covered, vec![1, 2]);
        // By 2: columns 2..=7, rows 0..=3.
        background_on_grid(&labels, 8, 8, 2, 4, 4, &mut out);
        let covered: Vec<usize> = (0..16).filter(|&i| !out[i]).collect();
        assert_eq!(covered, vec![1, 2, 3, 5, 6, 7]);
    }

    #[test]
    fn dilation_matches_a_window_search() {
        let (w, h) = (13, 7);
        let set: Vec<bool> = (0..w * h).map(|i| SplitMix(i as u64).next().is_multiple_of(11)).collect();
        for r in 0..4 {
            let fast = dilate(&set, w, h, r);
            for (i, &fast) in fast.iter().enumerate() {
                let (u, v) = ((i % w) as isize, (i / w) as isize);
                let r = r as isize;
                let slow = (-r..=r).any(|dv| {
                    (-r..=r).any(|du| {
                        let (x, y) = (u + du, v + dv);
                        x >= 0
                            && y >= 0
                            && x < w as isize
                            && y < h as isize
                            && set[y as usize * w + x as usize]
                    })
                });
                assert_eq!(fast, slow, "r {r} pixel {i}");
            }
        }
    }

    #[test]
    fn medians_and_eigenvectors() {
        // Depths 1, 2, 4, 5 as inverse depths: the median depth is (2 + 4) / 2.
        assert_eq!(median_of_inverse(&mut [0.25, 1.0, 0.2, 0.5]), 3.0);
        assert_eq!(median_of_inverse(&mut [0.25, 1.0, 0.5]), 2.0);
        assert!(median_of_inverse(&mut []).is_nan());
        // A rotated diag(3, 2, 0.5): the smallest eigenvector is the rotated z axis.
        let r = glam::DMat3::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 1.1);
        let m = r * glam::DMat3::from_diagonal(DVec3::new(3.0, 2.0, 0.5)) * r.transpose();
        let a = [0, 1, 2].map(|i| [0, 1, 2].map(|j| m.col(j)[i]));
        let e = smallest_eigenvector(a);
        assert!(e.dot(r * DVec3::Z).abs() > 1.0 - 1e-12, "{e}");
    }
}
