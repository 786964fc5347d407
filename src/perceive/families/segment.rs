//! Person masks → one instance label map on the working grid (0 = background, k = instance k).
//!
//! Each family produces, per person, a probability over the grid; [`LabelPainter`] gives every
//! grid cell to the person with the highest probability above the threshold, and drops people
//! that end up with no cell, so labels are dense and every instance has pixels.

use ndarray::Array2;

use super::super::model::Outputs;
use super::super::nms::{Bbox, nms};
use super::super::preprocess::Affine;
use super::pose::{candidates, cxcywh};
use super::{Grid, PersonBox, bilinear, f32_box, sigmoid};
use crate::observe::Instance;
use crate::perceive::PerceiveError;

/// The most instances a uint8 label map can hold.
pub const MAX_INSTANCES: usize = 255;

pub struct LabelPainter {
    best: Array2<f32>,
    owner: Array2<u16>,
    people: Vec<Instance>,
}

impl LabelPainter {
    pub fn new(grid: &Grid) -> Self {
        Self {
            best: Array2::zeros((grid.rows, grid.cols)),
            owner: Array2::zeros((grid.rows, grid.cols)),
            people: Vec::new(),
        }
    }

    /// Adds one person: `probability(u, v)` for the cells in `cells` (col range, row range).
    pub fn paint(
        &mut self,
        instance: Instance,
        threshold: f32,
        cells: ([usize; 2], [usize; 2]),
        probability: impl Fn(usize, usize) -> f32,
    ) {
        if self.people.len() >= MAX_INSTANCES {
            return;
        }
        self.people.push(instance);
        let id = self.people.len() as u16;
        for v in cells.1[0]..cells.1[1] {
            for u in cells.0[0]..cells.0[1] {
                let p = probability(u, v);
                if p > threshold && p > self.best[[v, u]] {
                    self.best[[v, u]] = p;
                    self.owner[[v, u]] = id;
                }
            }
        }
    }

    /// The label map and its instances; people without any cell are dropped and labels compacted.
    pub fn finish(self) -> (Array2<u8>, Vec<Instance>) {
        let mut count = vec![0usize; self.people.len() + 1];
        for &o in &self.owner {
            count[o as usize] += 1;
        }
        let mut relabel = vec![0u8; self.people.len() + 1];
        let mut instances = Vec::new();
        for (i, person) in self.people.into_iter().enumerate() {
            if count[i + 1] > 0 {
                instances.push(person);
                relabel[i + 1] = instances.len() as u8;
            }
        }
        (self.owner.mapv(|o| relabel[o as usize]), instances)
    }
}

/// Grid cells whose centres fall inside `b` (video pixels).
pub fn cells_in(grid: &Grid, b: &Bbox) -> ([usize; 2], [usize; 2]) {
    let (cw, ch) = (f64::from(grid.video.0) / grid.cols as f64, f64::from(grid.video.1) / grid.rows as f64);
    let range = |lo: f64, hi: f64, cell: f64, n: usize| {
        let first = ((lo / cell - 0.5).ceil().max(0.0) as usize).min(n);
        let last = (((hi / cell - 0.5).floor() + 1.0).max(0.0) as usize).min(n);
        [first, last.max(first)]
    };
    (range(b[0], b[2], cw, grid.cols), range(b[1], b[3], ch, grid.rows))
}

/// Top-down masks: item i of the `mask` output is `people[i]`'s crop, mapped by `crops[i]`
/// (tensor → video) and covering `regions[i]` (video pixels).
#[allow(clippy::too_many_arguments)]
pub fn paint_topdown_masks(
    painter: &mut LabelPainter,
    outputs: &Outputs,
    people: &[PersonBox],
    crops: &[Affine],
    regions: &[Bbox],
    tensor: (u32, u32),
    grid: &Grid,
    threshold: f32,
    logits: bool,
) -> Result<(), PerceiveError> {
    let (_, t) = outputs.get("mask")?;
    let (n, h, w) = match t.shape[..] {
        [n, h, w, 1] | [n, 1, h, w] | [n, h, w] => (n, h, w),
        _ => {
            return Err(outputs.error(
                "mask",
                format!("has shape {:?}; expected [N, h, w, 1], [N, 1, h, w] or [N, h, w]", t.shape),
            ));
        }
    };
    if n < people.len() || h == 0 || w == 0 {
        return Err(outputs.error("mask", format!("has shape {:?} for {} crops", t.shape, people.len())));
    }
    let (kx, ky) = (w as f64 / f64::from(tensor.0), h as f64 / f64::from(tensor.1));
    for (i, person) in people.iter().enumerate() {
        let mask = &t.data[i * h * w..(i + 1) * h * w];
        let crop = &crops[i];
        painter.paint(
            Instance { bbox: f32_box(person.bbox), score: person.score },
            threshold,
            cells_in(grid, &regions[i]),
            |u, v| {
                let (x, y) = grid.centre(u, v);
                let (tx, ty) = crop.to_tensor(x, y);
                let p = bilinear(mask, w, h, tx * kx, ty * ky);
                if logits { sigmoid(p) } else { p }
            },
        );
    }
    Ok(())
}

pub struct YoloSegParams {
    pub classes: usize,
    pub min_score: f32,
    pub iou: f32,
    pub threshold: f32,
    pub max_people: usize,
}

/// YOLOv8/11-seg: `predictions [1, 4 + classes + m, N]`, `protos [1, m, ph, pw]`; person = class 0.
/// A person's mask is sigmoid(coefficients · prototypes) inside its box.
pub fn paint_yolo_seg(
    painter: &mut LabelPainter,
    outputs: &Outputs,
    params: &YoloSegParams,
    tensor: (u32, u32),
    to_video: &Affine,
    grid: &Grid,
) -> Result<(), PerceiveError> {
    let (_, protos) = outputs.get("protos")?;
    let [1, m, ph, pw] = protos.shape[..] else {
        return Err(outputs.error("protos", format!("has shape {:?}; expected [1, m, h, w]", protos.shape)));
    };
    let (_, pred) = outputs.get("predictions")?;
    let rows = candidates(outputs, "predictions", &pred.shape, &pred.data, 4 + params.classes + m)?;
    let keep: Vec<&Vec<f32>> = rows.iter().filter(|r| r[4] >= params.min_score).collect();
    let boxes: Vec<Bbox> = keep.iter().map(|r| cxcywh(r)).collect();
    let scores: Vec<f32> = keep.iter().map(|r| r[4]).collect();
    let (kx, ky) = (pw as f64 / f64::from(tensor.0), ph as f64 / f64::from(tensor.1));
    let plane = ph * pw;
    for i in nms(&boxes, &scores, f64::from(params.iou)).into_iter().take(params.max_people) {
        let coefficients = &keep[i][4 + params.classes..];
        // The mask logits at prototype resolution, then sampled per grid cell.
        let logits: Vec<f32> = (0..plane)
            .map(|p| coefficients.iter().enumerate().map(|(c, k)| k * protos.data[c * plane + p]).sum())
            .collect();
        let video_box = to_video.box_to_image(boxes[i]);
        let instance = Instance { bbox: f32_box(video_box), score: scores[i] };
        painter.paint(instance, params.threshold, cells_in(grid, &video_box), |u, v| {
            let (x, y) = grid.centre(u, v);
            let (tx, ty) = to_video.to_tensor(x, y);
            sigmoid(bilinear(&logits, pw, ph, tx * kx, ty * ky))
        });
    }
    Ok(())
}

/// A label-map output (`[1, h, w]`, values = instance ids, 0 = background), sampled nearest per
/// grid cell; ids are renumbered 1..K in increasing order, each instance's bbox spans its cells.
pub fn decode_label_map(
    outputs: &Outputs,
    tensor: (u32, u32),
    to_video: &Affine,
    grid: &Grid,
) -> Result<(Array2<u8>, Vec<Instance>), PerceiveError> {
    let (_, t) = outputs.get("labels")?;
    let (h, w) = match t.shape[..] {
        [h, w] | [1, h, w] | [1, 1, h, w] => (h, w),
        _ => return Err(outputs.error("labels", format!("has shape {:?}; expected [1, h, w]", t.shape))),
    };
    let (kx, ky) = (w as f64 / f64::from(tensor.0), h as f64 / f64::from(tensor.1));
    let raw = Array2::from_shape_fn((grid.rows, grid.cols), |(v, u)| {
        let (x, y) = grid.centre(u, v);
        let (tx, ty) = to_video.to_tensor(x, y);
        let (col, row) = (
            ((tx * kx).floor().max(0.0) as usize).min(w - 1),
            ((ty * ky).floor().max(0.0) as usize).min(h - 1),
        );
        t.data[row * w + col].round().max(0.0) as u32
    });
    let mut ids: Vec<u32> = raw.iter().copied().filter(|&l| l > 0).collect();
    ids.sort_unstable();
    ids.dedup();
    if ids.len() > MAX_INSTANCES {
        return Err(outputs.error(
            "labels",
            format!("holds {} instances; a uint8 label map takes {MAX_INSTANCES}", ids.len()),
        ));
    }
    let labels = raw.mapv(|l| if l == 0 { 0 } else { (ids.binary_search(&l).map_or(0, |i| i + 1)) as u8 });
    let (cw, ch) = (f64::from(grid.video.0) / grid.cols as f64, f64::from(grid.video.1) / grid.rows as f64);
    let mut extents = vec![[f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY]; ids.len()];
    for ((v, u), &l) in labels.indexed_iter() {
        if l > 0 {
            let e = &mut extents[l as usize - 1];
            *e = [
                e[0].min(u as f64 * cw),
                e[1].min(v as f64 * ch),
                e[2].max((u + 1) as f64 * cw),
                e[3].max((v + 1) as f64 * ch),
            ];
        }
    }
    let instances = extents.into_iter().map(|b| Instance { bbox: f32_box(b), score: 1.0 }).collect();
    Ok((labels, instances))
}
