//! Background samples and their temporal median (steps 1 and 2 of [`super`]): per depth pixel
//! the frames in which no person covered it and the disparity they saw, and the median metric
//! depth over them under the current depth ranges.

use rayon::prelude::*;

use super::SceneConfig;
use super::dilate::dilate;
use crate::observe::Observations;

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
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) num_frames: usize,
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
    pub(super) fn median_depth(&self, ranges: &[(f64, f64)]) -> Vec<f32> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::scene::cloud::SceneCloud;
    use crate::fit::scene::test_room::{H, T, W, raw, synthetic};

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
    fn medians_of_inverse_depths() {
        // Depths 1, 2, 4, 5 as inverse depths: the median depth is (2 + 4) / 2.
        assert_eq!(median_of_inverse(&mut [0.25, 1.0, 0.2, 0.5]), 3.0);
        assert_eq!(median_of_inverse(&mut [0.25, 1.0, 0.5]), 2.0);
        assert!(median_of_inverse(&mut []).is_nan());
    }
}
