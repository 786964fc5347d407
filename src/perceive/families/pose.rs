//! 2D pose families: MoveNet MultiPose person slots, YOLO-pose candidates with NMS, and top-down
//! single-person keypoints on person boxes (BlazePose landmarks or COCO heatmaps).

use crate::observe::{NUM_KEYPOINTS, Pose2d};

use super::super::model::Outputs;
use super::super::nms::{Bbox, nms};
use super::super::preprocess::Affine;
use super::{PersonBox, f32_box, sigmoid};
use crate::perceive::PerceiveError;

/// MoveNet MultiPose `[1, 6, 56]`: per slot 17 × (y, x, score) normalised to the input tensor,
/// then (ymin, xmin, ymax, xmax) and the instance score. `to_video` maps tensor pixels (size
/// `tensor`) to video pixels. Slots scoring below `min_score` are empty; the rest come best first.
pub fn decode_movenet(
    outputs: &Outputs,
    tensor: (u32, u32),
    to_video: &Affine,
    min_score: f32,
) -> Result<Vec<Pose2d>, PerceiveError> {
    let (_, t) = outputs.get("keypoints")?;
    if t.shape.len() != 3 || t.shape[2] != 56 {
        return Err(outputs
            .error("keypoints", format!("has shape {:?}; movenet-multipose needs [1, slots, 56]", t.shape)));
    }
    let (tw, th) = (f64::from(tensor.0), f64::from(tensor.1));
    let point = |x: f32, y: f32| to_video.to_image(f64::from(x) * tw, f64::from(y) * th);
    let mut poses: Vec<Pose2d> = t
        .data
        .chunks_exact(56)
        .filter(|slot| slot[55] >= min_score)
        .map(|slot| {
            let keypoints = (0..NUM_KEYPOINTS)
                .map(|k| {
                    let (x, y) = point(slot[3 * k + 1], slot[3 * k]);
                    [x as f32, y as f32, slot[3 * k + 2]]
                })
                .collect();
            let (x0, y0) = point(slot[52], slot[51]);
            let (x1, y1) = point(slot[54], slot[53]);
            Pose2d::detected(keypoints, f32_box([x0, y0, x1, y1]), slot[55])
        })
        .collect();
    poses.sort_by(|a, b| b.score.total_cmp(&a.score));
    Ok(poses)
}

/// YOLOv8/11-pose: `[1, 56, N]` (or `[1, N, 56]`) = cx, cy, w, h, person score, 17 × (x, y,
/// visibility), all in tensor pixels.
pub fn decode_yolo_pose(
    outputs: &Outputs,
    to_video: &Affine,
    min_score: f32,
    iou: f32,
) -> Result<Vec<Pose2d>, PerceiveError> {
    const CHANNELS: usize = 5 + 3 * NUM_KEYPOINTS;
    let (_, t) = outputs.get("predictions")?;
    let rows = candidates(outputs, "predictions", &t.shape, &t.data, CHANNELS)?;
    let keep: Vec<&Vec<f32>> = rows.iter().filter(|r| r[4] >= min_score).collect();
    let boxes: Vec<Bbox> = keep.iter().map(|r| cxcywh(r)).collect();
    let scores: Vec<f32> = keep.iter().map(|r| r[4]).collect();
    Ok(nms(&boxes, &scores, f64::from(iou))
        .into_iter()
        .map(|i| {
            let r = keep[i];
            let keypoints = (0..NUM_KEYPOINTS)
                .map(|k| {
                    let (x, y) = to_video.to_image(f64::from(r[5 + 3 * k]), f64::from(r[6 + 3 * k]));
                    [x as f32, y as f32, r[7 + 3 * k]]
                })
                .collect();
            Pose2d::detected(keypoints, f32_box(to_video.box_to_image(boxes[i])), r[4])
        })
        .collect())
}

/// Candidate rows of a YOLO-style head, whichever way round the export put the axes.
pub(crate) fn candidates(
    outputs: &Outputs,
    role: &str,
    shape: &[usize],
    data: &[f32],
    channels: usize,
) -> Result<Vec<Vec<f32>>, PerceiveError> {
    match *shape {
        [1, c, n] if c == channels => {
            Ok((0..n).map(|a| (0..c).map(|ch| data[ch * n + a]).collect()).collect())
        }
        [1, n, c] if c == channels => Ok(data.chunks_exact(c).take(n).map(<[f32]>::to_vec).collect()),
        _ => Err(outputs
            .error(role, format!("has shape {shape:?}; expected [1, {channels}, N] or [1, N, {channels}]"))),
    }
}

pub(crate) fn cxcywh(r: &[f32]) -> Bbox {
    let (cx, cy, w, h) = (f64::from(r[0]), f64::from(r[1]), f64::from(r[2]), f64::from(r[3]));
    [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0]
}

/// BlazePose-33 landmark for each COCO-17 keypoint.
pub const BLAZEPOSE_TO_COCO: [usize; NUM_KEYPOINTS] =
    [0, 2, 5, 7, 8, 11, 12, 13, 14, 15, 16, 23, 24, 25, 26, 27, 28];

/// Top-down keypoints for `boxes`, item i of the batch = `boxes[i]` cropped through
/// `crops[i]` (tensor → video).
pub fn decode_topdown_blazepose(
    outputs: &Outputs,
    role: &str,
    boxes: &[PersonBox],
    crops: &[Affine],
) -> Result<Vec<Pose2d>, PerceiveError> {
    let (_, t) = outputs.get(role)?;
    let per_item = 195;
    if t.shape.len() != 2 || t.shape[1] != per_item || t.shape[0] < boxes.len() {
        return Err(outputs.error(role, format!("has shape {:?}; expected [{}, 195]", t.shape, boxes.len())));
    }
    Ok(boxes
        .iter()
        .zip(crops)
        .zip(t.data.chunks_exact(per_item))
        .map(|((person, crop), ld)| {
            let keypoints = BLAZEPOSE_TO_COCO
                .iter()
                .map(|&b| {
                    let (x, y) = crop.to_image(f64::from(ld[5 * b]), f64::from(ld[5 * b + 1]));
                    [x as f32, y as f32, sigmoid(ld[5 * b + 3])]
                })
                .collect();
            Pose2d::detected(keypoints, f32_box(person.bbox), person.score)
        })
        .collect())
}

/// `[N, 17, h, w]` heatmaps: each keypoint at its arg-max cell's centre, confidence = the peak.
pub fn decode_topdown_heatmaps(
    outputs: &Outputs,
    boxes: &[PersonBox],
    crops: &[Affine],
    tensor: (u32, u32),
) -> Result<Vec<Pose2d>, PerceiveError> {
    let (_, t) = outputs.get("keypoints")?;
    let [n, k, h, w] = t.shape[..] else {
        return Err(outputs.error("keypoints", format!("has shape {:?}; expected [N, 17, h, w]", t.shape)));
    };
    if k != NUM_KEYPOINTS || n < boxes.len() || h == 0 || w == 0 {
        return Err(outputs
            .error("keypoints", format!("has shape {:?}; expected [{}, 17, h, w]", t.shape, boxes.len())));
    }
    let (sx, sy) = (f64::from(tensor.0) / w as f64, f64::from(tensor.1) / h as f64);
    Ok(boxes
        .iter()
        .zip(crops)
        .zip(t.data.chunks_exact(k * h * w))
        .map(|((person, crop), maps)| {
            let keypoints = maps
                .chunks_exact(h * w)
                .map(|map| {
                    let (best, peak) = map
                        .iter()
                        .enumerate()
                        .fold((0, f32::NEG_INFINITY), |acc, (i, &v)| if v > acc.1 { (i, v) } else { acc });
                    let (row, col) = (best / w, best % w);
                    let (x, y) = crop.to_image((col as f64 + 0.5) * sx, (row as f64 + 0.5) * sy);
                    [x as f32, y as f32, peak]
                })
                .collect();
            Pose2d::detected(keypoints, f32_box(person.bbox), person.score)
        })
        .collect())
}
