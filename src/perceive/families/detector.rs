//! NanoDet (GFL head): person boxes for the top-down models.
//!
//! Per stride level the head gives class probabilities `[1, g², classes]` (sigmoid applied) and
//! box distributions `[1, g², 4·bins]` (left, top, right, bottom). A side's distance is the
//! softmax expectation over its bins times the stride; the cell centre is ((c+0.5)·s, (r+0.5)·s).
//! Outputs are matched to levels by their row counts, because the exported names are opaque.

use super::super::model::Outputs;
use super::super::nms::{Bbox, nms};
use super::super::preprocess::Affine;
use super::PersonBox;
use crate::perceive::PerceiveError;

pub struct NanodetParams<'a> {
    pub strides: &'a [u32],
    pub bins: usize,
    pub class: usize,
    pub min_score: f32,
    pub iou: f32,
    /// The output names (every output of the model).
    pub names: &'a [String],
}

pub fn decode_nanodet(
    outputs: &Outputs,
    params: &NanodetParams<'_>,
    tensor: (u32, u32),
    to_video: &Affine,
) -> Result<Vec<PersonBox>, PerceiveError> {
    let mut boxes: Vec<Bbox> = Vec::new();
    let mut scores: Vec<f32> = Vec::new();
    let box_width = 4 * params.bins;
    for &stride in params.strides {
        let gw = (tensor.0 as usize).div_ceil(stride as usize);
        let gh = (tensor.1 as usize).div_ceil(stride as usize);
        let rows = gw * gh;
        let find = |is_box: bool| {
            params.names.iter().find_map(|name| {
                let (_, t) = outputs.get(name).ok()?;
                let last = *t.shape.last()?;
                let fits = t.data.len() == rows * last && (last == box_width) == is_box;
                fits.then_some(t)
            })
        };
        let (Some(cls), Some(reg)) = (find(false), find(true)) else {
            return Err(outputs.error(
                "outputs",
                format!("no score/box output pair with {rows} rows for stride {stride} (a {gw}x{gh} grid)"),
            ));
        };
        let classes = cls.shape.last().copied().unwrap_or(0);
        if params.class >= classes {
            return Err(
                outputs.error("outputs", format!("class {} is beyond the {classes} classes", params.class))
            );
        }
        let s = f64::from(stride);
        for i in 0..rows {
            let score = cls.data[i * classes + params.class];
            if score < params.min_score {
                continue;
            }
            let bins = &reg.data[i * box_width..(i + 1) * box_width];
            let d: Vec<f64> = bins.chunks_exact(params.bins).map(|side| expectation(side) * s).collect();
            let (cx, cy) = (((i % gw) as f64 + 0.5) * s, ((i / gw) as f64 + 0.5) * s);
            boxes.push([cx - d[0], cy - d[1], cx + d[2], cy + d[3]]);
            scores.push(score);
        }
    }
    Ok(nms(&boxes, &scores, f64::from(params.iou))
        .into_iter()
        .map(|i| PersonBox { bbox: to_video.box_to_image(boxes[i]), score: scores[i], pose_index: None })
        .collect())
}

/// Σ softmax(bins)_k · k.
fn expectation(bins: &[f32]) -> f64 {
    let max = bins.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let weights: Vec<f64> = bins.iter().map(|&b| f64::from(b - max).exp()).collect();
    let total: f64 = weights.iter().sum();
    weights.iter().enumerate().map(|(k, w)| k as f64 * w).sum::<f64>() / total
}
