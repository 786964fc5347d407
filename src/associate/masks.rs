//! Mask instances ↔ people by max-vote (the reference's `assign_instances_to_poses_v2`): each
//! confident keypoint of an observed person votes for the instance label under it; an instance
//! goes to the person with the most votes (ties: the larger summed confidence), several instances
//! may go to one person (their union is the person's mask), and an instance without votes is
//! dropped. Per frame, no temporal logic. The raw (unsmoothed) keypoints vote.

use image::{GrayImage, Luma};
use imageproc::distance_transform::Norm;
use imageproc::morphology::{dilate, erode};
use ndarray::ArrayView2;

use crate::observe::Observations;

use super::bodies::Observed;

/// Per person and frame, the instance labels (1-based) given to the person; also the number of
/// instances dropped for want of votes.
pub(crate) fn vote_instances(
    obs: &Observations,
    people: &[Observed],
    joint_confidence: f32,
) -> (Vec<Vec<Vec<u8>>>, usize) {
    let frames = obs.detections.len();
    let mut assigned = vec![vec![Vec::new(); frames]; people.len()];
    let Some(masks) = &obs.masks else { return (assigned, 0) };
    let (w, h) = (obs.meta.width as f32, obs.meta.height as f32);
    let mut dropped = 0;
    for frame in 0..frames {
        let labels = masks.frame(frame);
        let (hm, wm) = labels.dim();
        if hm == 0 || wm == 0 {
            continue;
        }
        // votes[label][person] = (keypoints inside, their summed confidence), for every u8 label
        // so that a label the frame's instance list does not name cannot go out of bounds.
        let mut votes = vec![vec![(0u32, 0.0f32); people.len()]; usize::from(u8::MAX) + 1];
        let mut highest_voted = 0;
        for (person, observed) in people.iter().enumerate() {
            let Some((_, keypoints)) = &observed[frame] else { continue };
            for &[x, y, c] in keypoints.iter().filter(|k| k[2] > joint_confidence) {
                // The mask pixel containing (x, y): pixel centres sit at (u + 0.5)·W/Wm.
                let u = ((x * wm as f32 / w).floor() as usize).min(wm - 1);
                let v = ((y * hm as f32 / h).floor() as usize).min(hm - 1);
                let label = usize::from(labels[[v, u]]);
                if label > 0 {
                    highest_voted = highest_voted.max(label);
                    votes[label][person].0 += 1;
                    votes[label][person].1 += c;
                }
            }
        }
        let instances = obs.detections[frame].instances.len().max(highest_voted);
        for (label, tally) in votes.iter().enumerate().take(instances + 1).skip(1) {
            let best = tally
                .iter()
                .enumerate()
                .filter(|(_, (n, _))| *n > 0)
                .max_by(|(_, a), (_, b)| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
            match best {
                Some((person, _)) => assigned[person][frame].push(label as u8),
                None => dropped += 1,
            }
        }
    }
    (assigned, dropped)
}

/// 255 where `keep(label)`, else 0, at mask resolution.
pub(crate) fn binary_mask(labels: ArrayView2<'_, u8>, keep: impl Fn(u8) -> bool) -> GrayImage {
    let (h, w) = labels.dim();
    GrayImage::from_fn(w as u32, h as u32, |x, y| {
        Luma([if keep(labels[[y as usize, x as usize]]) { 255 } else { 0 }])
    })
}

/// Erodes (`px` > 0) or dilates (`px` < 0) by |px| pixels with a square (3×3, repeated) kernel,
/// as the reference's OpenCV erosion does; outside the image counts as neither.
pub(crate) fn erode_by(mask: GrayImage, px: i32) -> GrayImage {
    let k = px.unsigned_abs().min(u32::from(u8::MAX)) as u8;
    match px {
        0 => mask,
        p if p > 0 => erode(&mask, Norm::LInf, k),
        _ => dilate(&mask, Norm::LInf, k),
    }
}
