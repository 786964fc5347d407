//! A person's colours, so that association can tell apart people whom position and pose alone
//! confuse (two people crossing, a couple walking side by side, someone leaving the picture where
//! someone else enters it later).
//!
//! The descriptor is deliberately simple and cheap (under 900 pixel reads a pose; no network): the frame's
//! pixels are sampled in 3×3 patches along the body's segments between confident keypoints —
//! the torso's four sides and diagonals between shoulders and hips, and the thighs and shins —
//! and per part (torso, legs) the patches' pixels go into a histogram of 8 hue bins for the
//! coloured pixels (saturation ≥ 0.2, brightness ≥ 0.15) and 4 brightness bins for the grey
//! ones (black, grey and white clothes differ only there). Each part's histogram sums to 0.5.
//! Sampling on the segments, not the box, keeps most of the background out; where the frame has
//! instance masks, only patches on the person's own instance (the label most of their confident
//! keypoints fall on) count, which keeps out an occluder in front of them (a sign board hiding a
//! torso). What still spoils a frame now and then, association allows for by comparing medians
//! over many frames. Measured on the street clip: the same person a median 0.05 from their own
//! median, distinct clothes 0.2–0.6 apart; dark coats and jeans are alike to it (0.01–0.06).

use image::RgbImage;
use ndarray::Array2;

use crate::observe::{APPEARANCE_BINS, NUM_KEYPOINTS};

/// The segments sampled per part, as COCO-17 keypoint pairs.
const TORSO: [(usize, usize); 4] = [(5, 11), (6, 12), (5, 12), (6, 11)];
const LEGS: [(usize, usize); 4] = [(11, 13), (13, 15), (12, 14), (14, 16)];

/// Points sampled per segment, spread over its middle (its ends lie on joints, often at the
/// body's edge).
const SAMPLES_PER_SEGMENT: usize = 12;
const SEGMENT_SPAN: (f32, f32) = (0.15, 0.85);

/// A part needs this many patches inside the image to be described.
const MIN_PATCHES: usize = 6;

const HUE_BINS: usize = 8;
const GREY_BINS: usize = 4;
const MIN_SATURATION: f32 = 0.2;
const MIN_BRIGHTNESS: f32 = 0.15;

/// The cells of one mask instance: the label grid (`[rows, cols]` over the video frame) and the
/// label that is the person's.
pub struct OwnCells<'a> {
    labels: &'a Array2<u8>,
    label: u8,
    video_size: (u32, u32),
}

impl<'a> OwnCells<'a> {
    /// The instance most of the confident `keypoints` fall on, if any does.
    pub fn of(
        labels: &'a Array2<u8>,
        video_size: (u32, u32),
        keypoints: &[[f32; 3]],
        threshold: f32,
    ) -> Option<Self> {
        let mut votes = [0usize; 256];
        let mut cells = OwnCells { labels, label: 0, video_size };
        for k in keypoints.iter().filter(|k| k[2] > threshold) {
            if let Some(label) = cells.label_at(k[0], k[1]) {
                votes[usize::from(label)] += 1;
            }
        }
        let (label, &count) =
            votes.iter().enumerate().skip(1).max_by_key(|&(l, c)| (*c, std::cmp::Reverse(l)))?;
        (count > 0).then(|| {
            cells.label = label as u8;
            cells
        })
    }

    fn label_at(&self, x: f32, y: f32) -> Option<u8> {
        let (rows, cols) = self.labels.dim();
        let u = (f64::from(x) * cols as f64 / f64::from(self.video_size.0)).floor();
        let v = (f64::from(y) * rows as f64 / f64::from(self.video_size.1)).floor();
        (u >= 0.0 && v >= 0.0 && (u as usize) < cols && (v as usize) < rows)
            .then(|| self.labels[[v as usize, u as usize]])
    }

    /// Whether the video pixel (x, y) is on the person's instance.
    fn contains(&self, x: f32, y: f32) -> bool {
        self.label_at(x, y) == Some(self.label)
    }
}

/// The descriptor of the person whose COCO-17 `keypoints` (original video pixels; confident
/// above `threshold`) lie on `image`, which may be decoded at another size than the video's
/// (`video_size`), sampled only on `own` cells where the frame has masks. `None` when the torso
/// or the legs are too little seen.
pub fn describe(
    image: &RgbImage,
    video_size: (u32, u32),
    keypoints: &[[f32; 3]],
    threshold: f32,
    own: Option<&OwnCells<'_>>,
) -> Option<Vec<f32>> {
    if keypoints.len() != NUM_KEYPOINTS {
        return None;
    }
    let scale = (image.width() as f32 / video_size.0 as f32, image.height() as f32 / video_size.1 as f32);
    let mut descriptor = Vec::with_capacity(APPEARANCE_BINS);
    for segments in [&TORSO, &LEGS] {
        descriptor.extend(part_histogram(image, keypoints, segments, threshold, scale, own)?);
    }
    Some(descriptor)
}

/// One part's histogram (summing to 0.5), `None` with fewer than [`MIN_PATCHES`] patches.
fn part_histogram(
    image: &RgbImage,
    keypoints: &[[f32; 3]],
    segments: &[(usize, usize)],
    threshold: f32,
    scale: (f32, f32),
    own: Option<&OwnCells<'_>>,
) -> Option<[f32; HUE_BINS + GREY_BINS]> {
    let (width, height) = (image.width() as i64, image.height() as i64);
    let mut bins = [0.0f32; HUE_BINS + GREY_BINS];
    let mut patches = 0;
    for &(a, b) in segments {
        let (p, q) = (keypoints[a], keypoints[b]);
        if !(p[2] > threshold && q[2] > threshold) {
            continue;
        }
        for i in 0..SAMPLES_PER_SEGMENT {
            let f = SEGMENT_SPAN.0
                + (SEGMENT_SPAN.1 - SEGMENT_SPAN.0) * i as f32 / (SAMPLES_PER_SEGMENT - 1) as f32;
            let (vx, vy) = (p[0] + (q[0] - p[0]) * f, p[1] + (q[1] - p[1]) * f);
            if own.is_some_and(|cells| !cells.contains(vx, vy)) {
                continue;
            }
            let (x, y) = ((vx * scale.0) as i64, (vy * scale.1) as i64);
            if !(1..width - 1).contains(&x) || !(1..height - 1).contains(&y) {
                continue;
            }
            patches += 1;
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let pixel = image.get_pixel((x + dx) as u32, (y + dy) as u32).0;
                    bins[bin(pixel)] += 1.0;
                }
            }
        }
    }
    if patches < MIN_PATCHES {
        return None;
    }
    let total: f32 = bins.iter().sum();
    Some(bins.map(|v| 0.5 * v / total))
}

/// The bin of one pixel: its hue's if it is coloured, its brightness's if it is grey.
fn bin([r, g, b]: [u8; 3]) -> usize {
    let (r, g, b) = (f32::from(r) / 255.0, f32::from(g) / 255.0, f32::from(b) / 255.0);
    let (max, min) = (r.max(g).max(b), r.min(g).min(b));
    let saturation = if max > 0.0 { (max - min) / max } else { 0.0 };
    if saturation < MIN_SATURATION || max < MIN_BRIGHTNESS {
        return HUE_BINS + ((max * GREY_BINS as f32) as usize).min(GREY_BINS - 1);
    }
    let delta = max - min;
    // The hue in sixths of the circle.
    let sextant = if max == r {
        ((g - b) / delta).rem_euclid(6.0)
    } else if max == g {
        (b - r) / delta + 2.0
    } else {
        (r - g) / delta + 4.0
    };
    ((sextant / 6.0 * HUE_BINS as f32) as usize).min(HUE_BINS - 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::Rgb;

    /// A person standing at x = 50: shoulders at y 20, hips at 60, knees 80, ankles 100.
    fn standing() -> Vec<[f32; 3]> {
        let mut k = vec![[0.0, 0.0, 0.0]; NUM_KEYPOINTS];
        for (j, x, y) in [(5, 40.0, 20.0), (6, 60.0, 20.0), (11, 44.0, 60.0), (12, 56.0, 60.0)] {
            k[j] = [x, y, 0.9];
        }
        for (j, x, y) in [(13, 44.0, 80.0), (14, 56.0, 80.0), (15, 44.0, 100.0), (16, 56.0, 100.0)] {
            k[j] = [x, y, 0.9];
        }
        k
    }

    /// A red top above y = 60 and blue trousers below, on a grey background.
    fn dressed(width: u32, height: u32) -> RgbImage {
        let mut image = RgbImage::from_pixel(width, height, Rgb([128, 128, 128]));
        let (sx, sy) = (width as f32 / 100.0, height as f32 / 120.0);
        for y in 0..height {
            for x in 0..width {
                let (vx, vy) = (x as f32 / sx, y as f32 / sy);
                if (35.0..65.0).contains(&vx) && (15.0..60.0).contains(&vy) {
                    image.put_pixel(x, y, Rgb([200, 30, 30]));
                } else if (38.0..62.0).contains(&vx) && (60.0..105.0).contains(&vy) {
                    image.put_pixel(x, y, Rgb([30, 40, 180]));
                }
            }
        }
        image
    }

    #[test]
    fn a_red_top_and_blue_trousers_fill_the_red_and_blue_bins_of_each_part() {
        let d = describe(&dressed(100, 120), (100, 120), &standing(), 0.5, None).unwrap();
        assert_eq!(d.len(), APPEARANCE_BINS);
        assert!(
            (d[..12].iter().sum::<f32>() - 0.5).abs() < 1e-6
                && (d[12..].iter().sum::<f32>() - 0.5).abs() < 1e-6
        );
        // Red is hue bin 0; blue (hue 236°) bin 5 of 8.
        assert!(d[0] > 0.45, "{d:?}");
        assert!(d[12 + 5] > 0.4, "{d:?}");
        // The same person decoded at half size looks the same.
        let half = describe(&dressed(50, 60), (100, 120), &standing(), 0.5, None).unwrap();
        assert!(half[0] > 0.45 && half[12 + 5] > 0.4, "{half:?}");
    }

    #[test]
    fn grey_clothes_go_by_brightness_and_unseen_parts_give_nothing() {
        assert_eq!(bin([10, 10, 10]), HUE_BINS);
        assert_eq!(bin([250, 250, 250]), HUE_BINS + GREY_BINS - 1);
        assert_eq!(bin([200, 30, 30]), 0);
        assert_eq!(bin([30, 200, 30]), 2);
        // Legs unseen (ankles and knees unconfident): no descriptor.
        let mut k = standing();
        k[13..17].iter_mut().for_each(|kp| kp[2] = 0.1);
        assert_eq!(describe(&dressed(100, 120), (100, 120), &k, 0.5, None), None);
        // A person outside the picture: none either.
        let far: Vec<[f32; 3]> = standing().iter().map(|&[x, y, c]| [x + 500.0, y, c]).collect();
        assert_eq!(describe(&dressed(100, 120), (100, 120), &far, 0.5, None), None);
    }

    #[test]
    fn a_board_in_front_of_the_torso_is_left_out_by_the_persons_mask() {
        use image::Rgb;
        // A cyan board over the left of the torso (x 41–48, y 31–48), not part of the person's
        // instance (label 1) on a 10 × 12 grid of 10 px cells: the board's cells are (4, 3..5).
        let mut image = dressed(100, 120);
        for y in 31..49 {
            for x in 41..49 {
                image.put_pixel(x, y, Rgb([20, 200, 200]));
            }
        }
        let mut labels = Array2::<u8>::zeros((12, 10));
        for v in 1..11 {
            for u in 3..7 {
                labels[[v, u]] = 1;
            }
        }
        labels[[3, 4]] = 0;
        labels[[4, 4]] = 0;
        let cyan_bin = 4; // hue 180°
        let unmasked = describe(&image, (100, 120), &standing(), 0.5, None).unwrap();
        assert!(unmasked[cyan_bin] > 0.1, "{unmasked:?}");
        let own = OwnCells::of(&labels, (100, 120), &standing(), 0.5).unwrap();
        let masked = describe(&image, (100, 120), &standing(), 0.5, Some(&own)).unwrap();
        assert!(masked[cyan_bin] < 0.02, "{masked:?}");
        assert!(masked[0] > 0.45, "the red top is what is left: {masked:?}");
        // Nobody's keypoints on an instance: no cells.
        assert!(OwnCells::of(&Array2::zeros((12, 10)), (100, 120), &standing(), 0.5).is_none());
    }
}
