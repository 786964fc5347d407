//! One module per model family (pre-set decoding of its outputs), and [`run_model`], which feeds
//! a model one frame (or that frame's person crops) and merges what it decodes into the frame's
//! observations. Every decoded coordinate is in original video pixels.

pub mod depth;
pub mod detector;
pub mod lift;
pub mod missed;
pub mod pose;
pub mod regressor;
pub mod segment;

use std::time::Instant;

use image::RgbImage;
use ndarray::Array2;

use super::PerceiveError;
use super::manifest::{BoxSource, Family, KeypointFormat};
use super::model::Model;
use super::preprocess::{Affine, TensorBatch, fit_region, plan_frame, square_around};
use crate::observe::FrameDetections;

/// A person box in video pixels, from the detector or from a 2D pose.
#[derive(Debug, Clone, PartialEq)]
pub struct PersonBox {
    pub bbox: [f64; 4],
    pub score: f32,
    /// The 2D pose it came from, when it came from one.
    pub pose_index: Option<usize>,
}

/// The working grid for depth and masks: `cols × rows` cells over the `video` frame, cell
/// (u, v) centred at ((u+0.5)·W/cols, (v+0.5)·H/rows).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    pub cols: usize,
    pub rows: usize,
    pub video: (u32, u32),
}

impl Grid {
    /// `scale` × the video size, each side at least 1.
    pub fn new(video: (u32, u32), scale: f64) -> Self {
        let side = |v: u32| ((f64::from(v) * scale).round() as usize).max(1);
        Self { cols: side(video.0), rows: side(video.1), video }
    }

    pub fn centre(&self, u: usize, v: usize) -> (f64, f64) {
        (
            (u as f64 + 0.5) * f64::from(self.video.0) / self.cols as f64,
            (v as f64 + 0.5) * f64::from(self.video.1) / self.rows as f64,
        )
    }
}

/// One decoded frame as the models see it.
pub struct FrameInput<'a> {
    pub index: usize,
    /// The decoded pixels (possibly smaller than the video).
    pub image: &'a RgbImage,
    /// Original video size; every output coordinate is in this frame.
    pub video: (u32, u32),
    pub grid: Grid,
    pub max_people: usize,
    /// For the `blazepose` regressor family (its own model, or riding on the segment's run).
    pub lifter: Option<&'a lift::Lifter>,
}

impl FrameInput<'_> {
    /// Decoded pixels → video pixels.
    fn to_video_scale(&self) -> (f64, f64) {
        (
            f64::from(self.video.0) / f64::from(self.image.width()),
            f64::from(self.video.1) / f64::from(self.image.height()),
        )
    }
}

/// What the models have found in a frame so far.
#[derive(Debug, Default)]
pub struct FrameState {
    /// Detector boxes, best first.
    pub boxes: Vec<PersonBox>,
    /// Whether the detector ran on this frame (it may run on every n-th only).
    pub detector_ran: bool,
    pub detections: FrameDetections,
    pub depth: Option<Array2<f32>>,
    pub masks: Option<Array2<u8>>,
}

impl FrameState {
    fn boxes_from(&self, source: BoxSource) -> Vec<PersonBox> {
        match source {
            BoxSource::Detector => self.boxes.clone(),
            BoxSource::Pose2d | BoxSource::PosesAndDetector => self
                .detections
                .poses
                .iter()
                .enumerate()
                .map(|(i, p)| PersonBox { bbox: p.bbox.map(f64::from), score: p.score, pose_index: Some(i) })
                .collect(),
        }
    }
}

pub(crate) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

pub(crate) fn f32_box(b: [f64; 4]) -> [f32; 4] {
    b.map(|v| v as f32)
}

/// Bilinear sample of a `w × h` row-major map at continuous coordinates (cell centres at +0.5),
/// clamped to the edge.
pub(crate) fn bilinear(map: &[f32], w: usize, h: usize, x: f64, y: f64) -> f32 {
    let px = (x - 0.5).clamp(0.0, (w - 1) as f64);
    let py = (y - 0.5).clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (px.floor() as usize, py.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((px - x0 as f64) as f32, (py - y0 as f64) as f32);
    let at = |r: usize, c: usize| map[r * w + c];
    let top = at(y0, x0) * (1.0 - fx) + at(y0, x1) * fx;
    let bottom = at(y1, x0) * (1.0 - fx) + at(y1, x1) * fx;
    top * (1.0 - fy) + bottom * fy
}

/// Runs `model` on one frame and adds its observations to `state`.
pub fn run_model(
    model: &mut Model,
    frame: &FrameInput<'_>,
    state: &mut FrameState,
) -> Result<(), PerceiveError> {
    if model.spec.family.box_source().is_some() {
        return run_top_down(model, frame, state);
    }
    if let Family::Nanodet { every, .. } = model.spec.family
        && !frame.index.is_multiple_of(every)
    {
        return Ok(()); // a frame between the detector's: the missed people are followed instead
    }
    let pre = Instant::now();
    let input = &model.spec.input;
    let (tensor, affine) = plan_frame(frame.image.width(), frame.image.height(), input.size, input.resize);
    let mut batch = TensorBatch::new(1, tensor.0, tensor.1, input.format.layout);
    batch.fill(0, frame.image, &affine, &input.format);
    let (kx, ky) = frame.to_video_scale();
    let to_video = affine.then_scale(kx, ky);
    model.times.pre += pre.elapsed();

    let outputs = model.run(frame.index, batch)?;
    model.times.runs += 1;

    let post = Instant::now();
    let max_people = frame.max_people;
    match &model.spec.family {
        Family::MovenetMultipose { min_score, .. } => {
            let mut poses = pose::decode_movenet(&outputs, tensor, &to_video, *min_score)?;
            poses.truncate(max_people);
            state.detections.poses = poses;
        }
        Family::YoloPose { min_score, iou, .. } => {
            let mut poses = pose::decode_yolo_pose(&outputs, &to_video, *min_score, *iou)?;
            poses.truncate(max_people);
            state.detections.poses = poses;
        }
        Family::Nanodet { strides, bins, class, min_score, iou, .. } => {
            let names: Vec<String> = model.roles.iter().map(|(role, _)| role.clone()).collect();
            let params = detector::NanodetParams {
                strides,
                bins: *bins,
                class: *class,
                min_score: *min_score,
                iou: *iou,
                names: &names,
            };
            let mut boxes = detector::decode_nanodet(&outputs, &params, tensor, &to_video)?;
            boxes.truncate(max_people);
            state.boxes = boxes;
            state.detector_ran = true;
        }
        Family::DepthMap { metric, normalise, .. } => {
            state.depth =
                Some(depth::decode_depth(&outputs, *metric, *normalise, tensor, &to_video, &frame.grid)?);
        }
        Family::RegressorSlots { min_score, .. } => {
            let frame_box = [0.0, 0.0, f64::from(frame.video.0), f64::from(frame.video.1)];
            let mut bodies = regressor::decode_slot_regressor(&outputs, *min_score, frame_box)?;
            bodies.truncate(max_people);
            state.detections.bodies = bodies;
        }
        Family::YoloSeg { classes, min_score, iou, threshold, .. } => {
            let mut painter = segment::LabelPainter::new(&frame.grid);
            let params = segment::YoloSegParams {
                classes: *classes,
                min_score: *min_score,
                iou: *iou,
                threshold: *threshold,
                max_people,
            };
            segment::paint_yolo_seg(&mut painter, &outputs, &params, tensor, &to_video, &frame.grid)?;
            let (labels, instances) = painter.finish();
            state.masks = Some(labels);
            state.detections.instances = instances;
        }
        Family::LabelMap { .. } => {
            let (labels, instances) = segment::decode_label_map(&outputs, tensor, &to_video, &frame.grid)?;
            state.masks = Some(labels);
            state.detections.instances = instances;
        }
        Family::TopdownKeypoints { .. }
        | Family::RegressorCrop { .. }
        | Family::RegressorBlazepose { .. }
        | Family::SegmentTopdown { .. } => {
            unreachable!("top-down families run in run_top_down")
        }
    }
    model.times.post += post.elapsed();
    Ok(())
}

/// Top-down families: one crop per person box, batched up to the model's `max_batch`. A segment
/// model on `pose2d+detector` boxes then runs on the missed people too ([`missed`]).
fn run_top_down(
    model: &mut Model,
    frame: &FrameInput<'_>,
    state: &mut FrameState,
) -> Result<(), PerceiveError> {
    let family = model.spec.family.clone();
    let (source, expand) = match &family {
        Family::TopdownKeypoints { boxes, expand, .. }
        | Family::RegressorCrop { boxes, expand, .. }
        | Family::RegressorBlazepose { boxes, expand, .. }
        | Family::SegmentTopdown { boxes, expand, .. } => (*boxes, *expand),
        _ => unreachable!("only top-down families have a box source"),
    };
    let mut people = state.boxes_from(source);
    people.truncate(frame.max_people);
    // The lifting family decodes this model's run, whether it is the regressor itself or the
    // segment model whose network (BlazePose) it shares.
    let lifts = matches!(family, Family::RegressorBlazepose { .. }) || model.lifts_too;
    let lifter = match (lifts, frame.lifter) {
        (false, _) => None,
        (true, Some(lifter)) => Some(lifter),
        (true, None) => {
            return Err(PerceiveError::InvalidOption(
                "the blazepose regressor family needs a lifter (a body model to lift onto)".into(),
            ));
        }
    };
    let mut found =
        Found { painter: segment::LabelPainter::new(&frame.grid), poses: Vec::new(), bodies: Vec::new() };
    for chunk in people.chunks(model.spec.input.max_batch.max(1)) {
        let run = run_crops(model, frame, chunk, expand)?;
        let post = Instant::now();
        found.decode(&family, &run, chunk, frame, lifter)?;
        model.times.post += post.elapsed();
    }
    if let Family::SegmentTopdown { missed: Some(outputs), .. } = &family {
        find_missed(model, frame, state, outputs, &mut found, expand, lifter)?;
    }
    let post = Instant::now();
    match family {
        Family::TopdownKeypoints { .. } => state.detections.poses = found.poses,
        Family::RegressorCrop { .. } | Family::RegressorBlazepose { .. } => {
            state.detections.bodies = found.bodies
        }
        _ => {
            let (labels, instances) = found.painter.finish();
            state.masks = Some(labels);
            state.detections.instances = instances;
            if lifts {
                state.detections.bodies = found.bodies;
            }
        }
    }
    model.times.post += post.elapsed();
    Ok(())
}

/// What a top-down model's crops have given so far in a frame.
struct Found {
    painter: segment::LabelPainter,
    poses: Vec<crate::observe::Pose2d>,
    bodies: Vec<crate::observe::BodyEstimate>,
}

/// One batch of person crops through a top-down model: its outputs, and per crop the square region
/// (video pixels) and the map from tensor to video pixels.
struct CropRun {
    outputs: super::model::Outputs,
    regions: Vec<[f64; 4]>,
    crops: Vec<Affine>,
    /// The model's input size.
    tensor: (u32, u32),
}

fn run_crops(
    model: &mut Model,
    frame: &FrameInput<'_>,
    people: &[PersonBox],
    expand: f64,
) -> Result<CropRun, PerceiveError> {
    let pre = Instant::now();
    let input = &model.spec.input;
    let super::preprocess::InputSize::Fixed(tw, th) = input.size else {
        unreachable!("the manifest gives top-down models a fixed size")
    };
    let (kx, ky) = frame.to_video_scale();
    let mut batch = TensorBatch::new(people.len(), tw, th, input.format.layout);
    let mut regions = Vec::with_capacity(people.len());
    let mut crops = Vec::with_capacity(people.len());
    for (i, person) in people.iter().enumerate() {
        let region = square_around(person.bbox, expand);
        let in_decoded = [region[0] / kx, region[1] / ky, region[2] / kx, region[3] / ky];
        let affine: Affine = fit_region(in_decoded, tw, th, input.resize);
        batch.fill(i, frame.image, &affine, &input.format);
        regions.push(region);
        crops.push(affine.then_scale(kx, ky));
    }
    model.times.pre += pre.elapsed();
    let outputs = model.run(frame.index, batch)?;
    model.times.runs += 1;
    Ok(CropRun { outputs, regions, crops, tensor: (tw, th) })
}

impl Found {
    /// Decodes one run's crops of `people` as `family` reads them.
    fn decode(
        &mut self,
        family: &Family,
        run: &CropRun,
        people: &[PersonBox],
        frame: &FrameInput<'_>,
        lifter: Option<&lift::Lifter>,
    ) -> Result<(), PerceiveError> {
        let CropRun { outputs, regions, crops, tensor } = run;
        match family {
            Family::TopdownKeypoints { format: KeypointFormat::Blazepose33, min_score, .. } => {
                let decoded = pose::decode_topdown_blazepose(outputs, "keypoints", people, crops)?;
                self.poses.extend(decoded.into_iter().filter(|p| mean_confidence(p) >= *min_score));
            }
            Family::TopdownKeypoints { format: KeypointFormat::Heatmaps, min_score, .. } => {
                let decoded = pose::decode_topdown_heatmaps(outputs, people, crops, *tensor)?;
                self.poses.extend(decoded.into_iter().filter(|p| mean_confidence(p) >= *min_score));
            }
            Family::RegressorCrop { rotation, global_orient, .. } => {
                self.bodies.extend(regressor::decode_crop_regressor(
                    outputs,
                    *rotation,
                    global_orient.is_some(),
                    people,
                    regions,
                )?);
            }
            Family::RegressorBlazepose { .. } => {}
            Family::SegmentTopdown { threshold, logits, .. } => {
                segment::paint_topdown_masks(
                    &mut self.painter,
                    outputs,
                    people,
                    crops,
                    regions,
                    *tensor,
                    &frame.grid,
                    *threshold,
                    *logits,
                )?;
            }
            _ => unreachable!("only top-down families reach here"),
        }
        if let Some(lifter) = lifter {
            self.bodies.extend(lifter.decode(outputs, people, crops)?);
        }
        Ok(())
    }
}

/// The people the 2D pose model missed ([`missed`]): the candidates' crops through the segment
/// model, each one admitted posed by its own landmarks, then masked and lifted like the others.
/// Their poses are appended to the frame's, and their crops name them (`pose_index`).
fn find_missed(
    model: &mut Model,
    frame: &FrameInput<'_>,
    state: &mut FrameState,
    outputs: &crate::perceive::manifest::MissedOutputs,
    found: &mut Found,
    expand: f64,
    lifter: Option<&lift::Lifter>,
) -> Result<(), PerceiveError> {
    let detected = state.detector_ran.then_some(state.boxes.as_slice());
    if let Some(boxes) = detected.filter(|_| log::log_enabled!(log::Level::Trace)) {
        let listed: Vec<String> = boxes
            .iter()
            .map(|b| {
                format!(
                    "[{:.0}, {:.0}, {:.0}, {:.0}] {:.2}",
                    b.bbox[0], b.bbox[1], b.bbox[2], b.bbox[3], b.score
                )
            })
            .collect();
        log::trace!("frame {}: detector boxes {}", frame.index, listed.join(", "));
    }
    let min_height = model.missed.min_extent * f64::from(frame.video.0.min(frame.video.1));
    let mut candidates = model.missed.candidates(&state.detections.poses, detected, min_height);
    candidates.truncate(frame.max_people.saturating_sub(state.detections.poses.len()));
    let family = model.spec.family.clone();
    let posed = state.detections.poses.len();
    let mut followed = Vec::new();
    for chunk in candidates.chunks(model.spec.input.max_batch.max(1)) {
        let people: Vec<PersonBox> = chunk.iter().map(|c| c.person.clone()).collect();
        let run = run_crops(model, frame, &people, expand)?;
        let post = Instant::now();
        let decoded = pose::decode_topdown_blazepose(&run.outputs, "landmarks", &people, &run.crops)?;
        let (_, presence) = run.outputs.get("presence")?;
        if presence.data.len() < chunk.len() {
            return Err(run
                .outputs
                .error("presence", format!("has shape {:?} for {} crops", presence.shape, chunk.len())));
        }
        let present: Vec<bool> =
            presence.data.iter().take(chunk.len()).map(|&p| p >= outputs.min_score).collect();
        let verdicts = missed::verdicts(chunk, &decoded, &present, &state.detections.poses);
        for ((candidate, verdict), p) in chunk.iter().zip(&verdicts).zip(&presence.data) {
            let b = candidate.person.bbox;
            log::debug!(
                "frame {}: missed-person crop [{:.0}, {:.0}, {:.0}, {:.0}], {} frames unconfirmed, presence {p:.2}: {verdict:?}",
                frame.index,
                b[0],
                b[1],
                b[2],
                b[3],
                candidate.unconfirmed,
            );
        }
        let admitted: Vec<usize> =
            (0..verdicts.len()).filter(|&i| verdicts[i] == missed::Verdict::Admitted).collect();
        model.missed.tried += chunk.len();
        model.missed.posed += admitted.len();
        let mut named = Vec::with_capacity(admitted.len());
        for &i in &admitted {
            let mut pose = decoded[i].clone();
            // Its box is its landmarks' (the candidate's may be a frame old), and that is where
            // it is looked for next.
            if let Some(bbox) = missed::follow_box(&pose) {
                pose.bbox = f32_box(bbox);
                let person = PersonBox { bbox, ..people[i].clone() };
                followed.push(missed::Candidate { person, unconfirmed: chunk[i].unconfirmed });
            }
            named.push(PersonBox { pose_index: Some(state.detections.poses.len()), ..people[i].clone() });
            state.detections.poses.push(pose);
        }
        let run = CropRun {
            outputs: run.outputs.select(&admitted)?,
            regions: admitted.iter().map(|&i| run.regions[i]).collect(),
            crops: admitted.iter().map(|&i| run.crops[i]).collect(),
            tensor: run.tensor,
        };
        found.decode(&family, &run, &named, frame, lifter)?;
        model.times.post += post.elapsed();
    }
    model.missed.follow(&state.detections.poses[..posed], followed);
    Ok(())
}

fn mean_confidence(pose: &crate::observe::Pose2d) -> f32 {
    pose.keypoints.iter().map(|k| k[2]).sum::<f32>() / pose.keypoints.len().max(1) as f32
}
