//! The model manifest: which ONNX file plays which part, and how to feed and decode it.
//!
//! ```toml
//! [pose2d]
//! family = "movenet-multipose"
//! file = "../../shared/models/movenet-multipose.onnx"   # relative to this manifest
//! sha256 = "91e851a2..."                                 # optional; checked when given
//! min_score = 0.2
//! [pose2d.input]
//! size = [256, 192]            # [width, height]; or long_side = 256 + multiple_of = 32
//! resize = "letterbox"         # letterbox | stretch | crop
//! layout = "nhwc"              # nchw | nhwc
//! dtype = "i32"                # f32 | u8 | i32
//! scale = 1.0                  # value = (pixel · scale − mean) / std
//! [pose2d.outputs]
//! keypoints = "output_0"
//! ```
//!
//! Sections: `detector`, `pose2d`, `segment`, `regressor`, `depth` (any subset). Every key is
//! checked: an unknown or mistyped one is an error naming the key and its line.

use std::collections::BTreeSet;
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use toml::de::{DeTable, DeValue};

use super::PerceiveError;
use super::preprocess::{DType, InputSize, Layout, ResizeMode, TensorFormat};
use crate::observe::PoseCalibration;

/// The part a model plays. Models run in this order (later kinds may use earlier ones' boxes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Kind {
    Detector,
    Pose2d,
    Segment,
    Regressor,
    Depth,
}

impl Kind {
    pub const ALL: [Kind; 5] = [Kind::Detector, Kind::Pose2d, Kind::Segment, Kind::Regressor, Kind::Depth];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Detector => "detector",
            Kind::Pose2d => "pose2d",
            Kind::Segment => "segment",
            Kind::Regressor => "regressor",
            Kind::Depth => "depth",
        }
    }
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Where a top-down model's person boxes come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxSource {
    Pose2d,
    Detector,
    /// The 2D poses' boxes, then the detector's boxes that no pose accounts for — the people the
    /// pose model missed (behind a post, merged with a neighbour), followed between the
    /// detector's frames by their own landmarks ([`crate::perceive::families::missed`]).
    PosesAndDetector,
}

/// How to turn a raw depth map into normalised disparity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DepthNormalise {
    /// min → 0, max → 1 (the reference).
    MinMax,
    /// The `low`/`high` percentiles → 0/1, clamped: robust to a few wild pixels.
    Percentile { low: f64, high: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rotation {
    /// 3×3 rotation matrices, row-major.
    Matrix,
    /// 6D (the first two columns of the matrix, stored as a 3×2 row-major block, as HMR2/SPIN emit).
    SixD,
    AxisAngle,
}

/// Per-crop keypoint outputs of a top-down pose model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeypointFormat {
    /// BlazePose `ld_3d`: 39 × (x, y, z, visibility logit, presence logit) in crop pixels.
    Blazepose33,
    /// `[N, 17, h, w]` COCO-17 heatmaps (SimpleBaseline, ViTPose, ...): arg-max per joint.
    Heatmaps,
}

/// What a `topdown-mask` model that also poses the people the 2D pose model missed reads: BlazePose's
/// `ld_3d` landmarks and its person-present flag (a crop with a flag below `min_score` holds nobody:
/// the detector boxed a sign or a shadow).
#[derive(Debug, Clone, PartialEq)]
pub struct MissedOutputs {
    pub landmarks: String,
    pub presence: String,
    pub min_score: f32,
}

/// Each family's decoding parameters.
#[derive(Debug, Clone, PartialEq)]
pub enum Family {
    /// Inverse depth (Depth-Anything, MiDaS, DPT) or metric depth (converted to disparity).
    DepthMap { output: Option<String>, metric: bool, normalise: DepthNormalise },
    /// MoveNet MultiPose: `[1, 6, 56]` person slots.
    MovenetMultipose { output: Option<String>, min_score: f32 },
    /// YOLOv8/11-pose: `[1, 56, N]` (or `[1, N, 56]`) candidates, NMS.
    YoloPose { output: Option<String>, min_score: f32, iou: f32 },
    /// Single-person keypoints on person boxes.
    TopdownKeypoints {
        output: Option<String>,
        format: KeypointFormat,
        boxes: BoxSource,
        expand: f64,
        min_score: f32,
    },
    /// NanoDet (GFL head) person boxes for the top-down models, on every `every`-th frame.
    Nanodet { strides: Vec<u32>, bins: usize, class: usize, min_score: f32, iou: f32, every: usize },
    /// HMR-style regressor on person crops.
    RegressorCrop {
        rotation: Rotation,
        global_orient: Option<String>,
        body_pose: String,
        betas: String,
        camera: String,
        boxes: BoxSource,
        expand: f64,
    },
    /// BlazePose GHUM on person crops, lifted: its 33 metric world landmarks become the body
    /// model's joint rotations by inverse kinematics ([`crate::body::ik`]), its 2D landmarks with
    /// them give a camera-frame translation. When the manifest's `topdown-mask` segment runs the
    /// same file on the same boxes, one network run per person-frame feeds both.
    RegressorBlazepose {
        world: String,
        landmarks: String,
        presence: String,
        boxes: BoxSource,
        expand: f64,
        min_score: f32,
    },
    /// ROMP/BEV-style whole-image person slots.
    RegressorSlots { pose: String, betas: String, camera: String, score: String, min_score: f32 },
    /// BlazePose-style per-person masks on person crops. With `boxes = "pose2d+detector"` it
    /// also gives the 2D poses of the people the pose model missed, from the same run: BlazePose's
    /// own landmarks (`missed`).
    SegmentTopdown {
        output: Option<String>,
        boxes: BoxSource,
        expand: f64,
        threshold: f32,
        logits: bool,
        missed: Option<MissedOutputs>,
    },
    /// YOLOv8/11-seg: boxes + coefficients, prototypes.
    YoloSeg { output: String, protos: String, classes: usize, min_score: f32, iou: f32, threshold: f32 },
    /// A whole-image instance label map (0 = background, k = instance k).
    LabelMap { output: Option<String> },
}

impl Family {
    pub fn name(&self) -> &'static str {
        match self {
            Family::DepthMap { metric: false, .. } => "inverse-depth",
            Family::DepthMap { metric: true, .. } => "metric-depth",
            Family::MovenetMultipose { .. } => "movenet-multipose",
            Family::YoloPose { .. } => "yolo-pose",
            Family::TopdownKeypoints { .. } => "topdown-keypoints",
            Family::Nanodet { .. } => "nanodet",
            Family::RegressorCrop { .. } => "crop-regressor",
            Family::RegressorSlots { .. } => "slot-regressor",
            Family::RegressorBlazepose { .. } => "blazepose",
            Family::SegmentTopdown { .. } => "topdown-mask",
            Family::YoloSeg { .. } => "yolo-seg",
            Family::LabelMap { .. } => "label-map",
        }
    }

    /// Association thresholds that fit this 2D pose family's confidences: `(joint confidence,
    /// least pose extent as a fraction of min(W, H))`. MoveNet's keypoint confidences sit lower
    /// and flatter than AlphaPose's (whose 0.5 the reference uses); the extent is small for
    /// every family, so that a small (far, or young) person is never dropped for being small.
    pub fn pose_calibration(&self) -> Option<(f32, f32)> {
        match self {
            Family::MovenetMultipose { .. } => Some((0.3, 0.04)),
            Family::YoloPose { .. } | Family::TopdownKeypoints { .. } => Some((0.5, 0.04)),
            _ => None,
        }
    }

    /// The model's input is a person crop (one batch item per box) rather than the frame.
    pub fn box_source(&self) -> Option<BoxSource> {
        match self {
            Family::TopdownKeypoints { boxes, .. }
            | Family::RegressorCrop { boxes, .. }
            | Family::RegressorBlazepose { boxes, .. }
            | Family::SegmentTopdown { boxes, .. } => Some(*boxes),
            _ => None,
        }
    }
}

/// The families each kind accepts.
fn families_of(kind: Kind) -> &'static [&'static str] {
    match kind {
        Kind::Detector => &["nanodet"],
        Kind::Pose2d => &["movenet-multipose", "yolo-pose", "topdown-keypoints"],
        Kind::Segment => &["topdown-mask", "yolo-seg", "label-map"],
        Kind::Regressor => &["crop-regressor", "slot-regressor", "blazepose"],
        Kind::Depth => &["inverse-depth", "metric-depth"],
    }
}

/// Input tensor: its name (when the model has several), size and pixel format.
#[derive(Debug, Clone, PartialEq)]
pub struct InputSpec {
    pub name: Option<String>,
    pub size: InputSize,
    pub resize: ResizeMode,
    pub format: TensorFormat,
    /// Largest batch the model accepts for crops (1 = run one crop at a time).
    pub max_batch: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ModelSpec {
    pub kind: Kind,
    /// Recorded in meta.json: the `id` key, else the file's stem.
    pub id: String,
    pub file: PathBuf,
    pub sha256: Option<String>,
    pub input: InputSpec,
    pub family: Family,
    /// For 2D pose models: what the association counts as a confident keypoint and a usable
    /// pose, the family's defaults ([`Family::pose_calibration`]) unless the section overrides
    /// them (`joint_confidence`, `min_pose_extent`).
    pub calibration: Option<PoseCalibration>,
    /// Line of the section header, for messages.
    pub line: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    pub path: PathBuf,
    /// In run order ([`Kind::ALL`]).
    pub models: Vec<ModelSpec>,
}

impl Manifest {
    pub fn load(path: &Path) -> Result<Self, PerceiveError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| PerceiveError::ManifestRead { path: path.to_owned(), source })?;
        Self::parse(&text, path)
    }

    /// Parses manifest text; `path` is where it came from (relative model paths start there).
    pub fn parse(text: &str, path: &Path) -> Result<Self, PerceiveError> {
        let doc = DeTable::parse(text).map_err(|e| {
            let line = e.span().map_or(1, |s| line_of(text, s.start));
            PerceiveError::Manifest {
                path: path.to_owned(),
                line,
                key: "(syntax)".into(),
                reason: e.message().trim().to_owned(),
            }
        })?;
        let ctx = Ctx { text, path };
        let root = Section {
            ctx: &ctx,
            key: String::new(),
            table: doc.get_ref(),
            line: 1,
            used: Default::default(),
        };
        let base = path.parent().unwrap_or(Path::new("."));
        let mut models = Vec::new();
        for kind in Kind::ALL {
            if let Some(section) = root.table(kind.name())? {
                models.push(model_spec(kind, section, base)?);
            }
        }
        root.finish()?;
        if models.is_empty() {
            return Err(ctx.error(
                1,
                "(manifest)",
                "names no model: add a [pose2d], [depth], [segment], [regressor] or [detector] section",
            ));
        }
        let manifest = Self { path: path.to_owned(), models };
        manifest.check_box_sources()?;
        Ok(manifest)
    }

    pub fn get(&self, kind: Kind) -> Option<&ModelSpec> {
        self.models.iter().find(|m| m.kind == kind)
    }

    fn check_box_sources(&self) -> Result<(), PerceiveError> {
        // A detector that skips frames leaves a model on its boxes alone nobody to look at there.
        if let Some(detector) = self.get(Kind::Detector)
            && let Family::Nanodet { every, .. } = detector.family
            && every > 1
            && let Some(model) =
                self.models.iter().find(|m| m.family.box_source() == Some(BoxSource::Detector))
        {
            return Err(PerceiveError::Manifest {
                path: self.path.clone(),
                line: detector.line,
                key: "detector.every".into(),
                reason: format!(
                    "is {every}, but [{}] takes its boxes from the detector alone: it would see nobody on the \
                     frames between (use every = 1, or boxes = \"pose2d+detector\")",
                    model.kind
                ),
            });
        }
        for model in &self.models {
            let Some(source) = model.family.box_source() else { continue };
            let needed: &[(Kind, &str)] = match source {
                BoxSource::Pose2d => &[(Kind::Pose2d, "pose2d")],
                BoxSource::Detector => &[(Kind::Detector, "detector")],
                BoxSource::PosesAndDetector => &[(Kind::Pose2d, "pose2d"), (Kind::Detector, "detector")],
            };
            for &(kind, name) in needed {
                let ok = match self.get(kind) {
                    None => false,
                    // A top-down pose model cannot take its boxes from itself.
                    Some(m) => m.kind != model.kind,
                };
                if !ok {
                    return Err(PerceiveError::Manifest {
                        path: self.path.clone(),
                        line: model.line,
                        key: format!("{}.boxes", model.kind),
                        reason: format!(
                            "takes person boxes from [{name}], which this manifest does not define"
                        ),
                    });
                }
            }
            // Only the segment model poses the missed people; a lifter on the same boxes must ride
            // on its runs (the same file, crops and input), or it would lift people nobody posed.
            let rides_on_segment = || {
                self.get(Kind::Segment).is_some_and(|segment| {
                    segment.family.box_source() == Some(source)
                        && segment.file == model.file
                        && segment.input.size == model.input.size
                })
            };
            let ok = match (&model.family, source) {
                (_, BoxSource::Pose2d | BoxSource::Detector) => true,
                (Family::SegmentTopdown { .. }, _) => true,
                (Family::RegressorBlazepose { .. }, _) => rides_on_segment(),
                _ => false,
            };
            if !ok {
                return Err(PerceiveError::Manifest {
                    path: self.path.clone(),
                    line: model.line,
                    key: format!("{}.boxes", model.kind),
                    reason: "\"pose2d+detector\" is for a topdown-mask model (it poses the missed people) \
                             and a blazepose regressor on the same file and input"
                        .into(),
                });
            }
        }
        Ok(())
    }
}

fn model_spec(kind: Kind, s: Section<'_>, base: &Path) -> Result<ModelSpec, PerceiveError> {
    let family_name = s.required_str("family")?;
    if !families_of(kind).contains(&family_name.as_str()) {
        let line = s.line_of_key("family");
        return Err(s.ctx.error(
            line,
            &s.child_key("family"),
            &format!(
                "{family_name:?} is not a {kind} family; expected one of {}",
                families_of(kind).join(", ")
            ),
        ));
    }
    let file_text = s.required_str("file")?;
    let file = base.join(&file_text);
    let sha256 = s.str("sha256")?.map(|v| v.to_ascii_lowercase());
    if let Some(sha) = &sha256
        && (sha.len() != 64 || !sha.bytes().all(|b| b.is_ascii_hexdigit()))
    {
        return Err(s.ctx.error(s.line_of_key("sha256"), &s.child_key("sha256"), "is not 64 hex digits"));
    }
    let id = match s.str("id")? {
        Some(id) => id,
        None => {
            Path::new(&file_text).file_stem().map_or(file_text.clone(), |t| t.to_string_lossy().into_owned())
        }
    };
    let top_down =
        matches!(family_name.as_str(), "topdown-keypoints" | "crop-regressor" | "topdown-mask" | "blazepose");
    let input = input_spec(s.table("input")?, &s, top_down)?;
    let outputs = s.table("outputs")?;
    let out = |key: &str| -> Result<Option<String>, PerceiveError> {
        match &outputs {
            Some(o) => o.str(key),
            None => Ok(None),
        }
    };
    let required_out = |key: &str| -> Result<String, PerceiveError> {
        out(key)?.ok_or_else(|| {
            s.ctx.error(
                s.line,
                &format!("{}.outputs.{key}", s.key),
                "is required for this family (the output's name)",
            )
        })
    };
    let boxes = |default: BoxSource| -> Result<BoxSource, PerceiveError> {
        match s.str("boxes")?.as_deref() {
            None => Ok(default),
            Some("pose2d") => Ok(BoxSource::Pose2d),
            Some("detector") => Ok(BoxSource::Detector),
            Some("pose2d+detector") => Ok(BoxSource::PosesAndDetector),
            Some(other) => Err(s.ctx.error(
                s.line_of_key("boxes"),
                &s.child_key("boxes"),
                &format!("{other:?}: expected \"pose2d\", \"detector\" or \"pose2d+detector\""),
            )),
        }
    };
    let family = match family_name.as_str() {
        "inverse-depth" | "metric-depth" => {
            let normalise = match s.str("normalise")?.as_deref() {
                None | Some("minmax") => DepthNormalise::MinMax,
                Some("percentile") => {
                    let [low, high] = s.f64_pair("percentiles")?.unwrap_or([2.0, 98.0]);
                    if !(0.0 <= low && low < high && high <= 100.0) {
                        return Err(s.ctx.error(
                            s.line_of_key("percentiles"),
                            &s.child_key("percentiles"),
                            "needs 0 <= low < high <= 100",
                        ));
                    }
                    DepthNormalise::Percentile { low, high }
                }
                Some(other) => {
                    return Err(s.ctx.error(
                        s.line_of_key("normalise"),
                        &s.child_key("normalise"),
                        &format!("{other:?}: expected \"minmax\" or \"percentile\""),
                    ));
                }
            };
            Family::DepthMap { output: out("depth")?, metric: family_name == "metric-depth", normalise }
        }
        "movenet-multipose" => Family::MovenetMultipose {
            output: out("keypoints")?,
            min_score: s.f32("min_score")?.unwrap_or(0.2),
        },
        "yolo-pose" => Family::YoloPose {
            output: out("predictions")?,
            min_score: s.f32("min_score")?.unwrap_or(0.25),
            iou: s.f32("iou")?.unwrap_or(0.5),
        },
        "topdown-keypoints" => {
            let format = match s.required_str("format")?.as_str() {
                "blazepose33" => KeypointFormat::Blazepose33,
                "heatmaps" => KeypointFormat::Heatmaps,
                other => {
                    return Err(s.ctx.error(
                        s.line_of_key("format"),
                        &s.child_key("format"),
                        &format!("{other:?}: expected \"blazepose33\" or \"heatmaps\""),
                    ));
                }
            };
            Family::TopdownKeypoints {
                output: out("keypoints")?,
                format,
                boxes: boxes(BoxSource::Detector)?,
                expand: s.f64("expand")?.unwrap_or(1.25),
                min_score: s.f32("min_score")?.unwrap_or(0.0),
            }
        }
        "nanodet" => Family::Nanodet {
            strides: s.u32_list("strides")?.unwrap_or_else(|| vec![8, 16, 32]),
            bins: s.usize("bins")?.unwrap_or(11),
            class: s.usize("class")?.unwrap_or(0),
            min_score: s.f32("min_score")?.unwrap_or(0.35),
            iou: s.f32("iou")?.unwrap_or(0.5),
            every: match s.usize("every")? {
                None => 1,
                Some(0) => {
                    return Err(s.ctx.error(
                        s.line_of_key("every"),
                        &s.child_key("every"),
                        "must be at least 1",
                    ));
                }
                Some(n) => n,
            },
        },
        "crop-regressor" => {
            let rotation = match s.str("rotation")?.as_deref() {
                None | Some("matrix") => Rotation::Matrix,
                Some("6d") => Rotation::SixD,
                Some("axis-angle") => Rotation::AxisAngle,
                Some(other) => {
                    return Err(s.ctx.error(
                        s.line_of_key("rotation"),
                        &s.child_key("rotation"),
                        &format!("{other:?}: expected \"matrix\", \"6d\" or \"axis-angle\""),
                    ));
                }
            };
            Family::RegressorCrop {
                rotation,
                global_orient: out("global_orient")?,
                body_pose: required_out("body_pose")?,
                betas: required_out("betas")?,
                camera: required_out("camera")?,
                boxes: boxes(BoxSource::Pose2d)?,
                expand: s.f64("expand")?.unwrap_or(1.2),
            }
        }
        "blazepose" => Family::RegressorBlazepose {
            world: out("world")?.unwrap_or_else(|| "world_3d".into()),
            landmarks: out("landmarks")?.unwrap_or_else(|| "ld_3d".into()),
            presence: out("presence")?.unwrap_or_else(|| "output_poseflag".into()),
            boxes: boxes(BoxSource::Pose2d)?,
            expand: s.f64("expand")?.unwrap_or(1.25),
            min_score: s.f32("min_score")?.unwrap_or(0.5),
        },
        "slot-regressor" => Family::RegressorSlots {
            pose: required_out("pose")?,
            betas: required_out("betas")?,
            camera: required_out("camera")?,
            score: required_out("score")?,
            min_score: s.f32("min_score")?.unwrap_or(0.3),
        },
        "topdown-mask" => {
            let boxes = boxes(BoxSource::Pose2d)?;
            let min_score = s.f32("min_score")?;
            let (landmarks, presence) = (out("landmarks")?, out("presence")?);
            let missed = if boxes == BoxSource::PosesAndDetector {
                let required = |name: Option<String>, key: &str| {
                    name.ok_or_else(|| {
                        s.ctx.error(
                            s.line_of_key("boxes"),
                            &format!("{}.outputs.{key}", s.key),
                            "is required with boxes = \"pose2d+detector\" (the landmarks that pose the missed people)",
                        )
                    })
                };
                Some(MissedOutputs {
                    landmarks: required(landmarks, "landmarks")?,
                    presence: required(presence, "presence")?,
                    min_score: min_score.unwrap_or(0.5),
                })
            } else {
                if landmarks.is_some() || presence.is_some() || min_score.is_some() {
                    return Err(s.ctx.error(
                        s.line_of_key("boxes"),
                        &s.child_key("boxes"),
                        "landmarks, presence and min_score are read only with boxes = \"pose2d+detector\"",
                    ));
                }
                None
            };
            Family::SegmentTopdown {
                output: out("mask")?,
                boxes,
                expand: s.f64("expand")?.unwrap_or(1.25),
                threshold: s.f32("threshold")?.unwrap_or(0.5),
                logits: s.bool("logits")?.unwrap_or(false),
                missed,
            }
        }
        "yolo-seg" => Family::YoloSeg {
            output: required_out("predictions")?,
            protos: required_out("protos")?,
            classes: s.usize("classes")?.unwrap_or(80),
            min_score: s.f32("min_score")?.unwrap_or(0.25),
            iou: s.f32("iou")?.unwrap_or(0.5),
            threshold: s.f32("threshold")?.unwrap_or(0.5),
        },
        "label-map" => Family::LabelMap { output: out("labels")? },
        _ => unreachable!("checked against families_of above"),
    };
    if let Some(o) = outputs {
        o.finish()?;
    }
    let calibration = match family.pose_calibration() {
        Some((confidence, extent)) if kind == Kind::Pose2d => {
            let fraction = |key: &str, default: f32| -> Result<f32, PerceiveError> {
                let value = s.f32(key)?.unwrap_or(default);
                if (0.0..=1.0).contains(&value) {
                    Ok(value)
                } else {
                    Err(s.ctx.error(s.line_of_key(key), &s.child_key(key), "must be in [0, 1]"))
                }
            };
            Some(PoseCalibration {
                family: family.name().to_owned(),
                joint_confidence: fraction("joint_confidence", confidence)?,
                min_pose_extent: fraction("min_pose_extent", extent)?,
            })
        }
        _ => None,
    };
    let line = s.line;
    s.finish()?;
    Ok(ModelSpec { kind, id, file, sha256, input, family, calibration, line })
}

fn input_spec(
    s: Option<Section<'_>>,
    parent: &Section<'_>,
    top_down: bool,
) -> Result<InputSpec, PerceiveError> {
    let Some(s) = s else {
        return Err(parent.ctx.error(
            parent.line,
            &format!("{}.input", parent.key),
            "is required: give at least its size (e.g. size = [256, 256])",
        ));
    };
    let size = match (s.u32_pair("size")?, s.u32_opt("long_side")?) {
        (Some([w, h]), None) if w > 0 && h > 0 => InputSize::Fixed(w, h),
        (None, Some(long_side)) if long_side > 0 && !top_down => {
            InputSize::LongSide { long_side, multiple_of: s.u32_opt("multiple_of")?.unwrap_or(1).max(1) }
        }
        (Some(_), Some(_)) => {
            return Err(s.ctx.error(
                s.line_of_key("long_side"),
                &s.child_key("long_side"),
                "give either size or long_side, not both",
            ));
        }
        // Once "is required" for a size that was given, only empty.
        (Some([w, h]), None) => {
            return Err(s.ctx.error(
                s.line_of_key("size"),
                &s.child_key("size"),
                &format!("[{w}, {h}] is empty: both sides must be at least 1 pixel"),
            ));
        }
        (None, Some(0)) => {
            return Err(s.ctx.error(
                s.line_of_key("long_side"),
                &s.child_key("long_side"),
                "must be at least 1",
            ));
        }
        _ if top_down => {
            return Err(s.ctx.error(
                s.line,
                &s.child_key("size"),
                "a top-down model needs a fixed size = [width, height]",
            ));
        }
        _ => {
            return Err(s.ctx.error(
                s.line,
                &s.child_key("size"),
                "is required: size = [width, height], or long_side = N (with multiple_of) for dynamic models",
            ));
        }
    };
    let resize = match s.str("resize")?.as_deref() {
        None | Some("letterbox") => ResizeMode::Letterbox,
        Some("stretch") => ResizeMode::Stretch,
        Some("crop") => ResizeMode::Crop,
        Some(other) => {
            return Err(s.ctx.error(
                s.line_of_key("resize"),
                &s.child_key("resize"),
                &format!("{other:?}: expected \"letterbox\", \"stretch\" or \"crop\""),
            ));
        }
    };
    let layout = match s.str("layout")?.as_deref() {
        None | Some("nchw") => Layout::Nchw,
        Some("nhwc") => Layout::Nhwc,
        Some(other) => {
            return Err(s.ctx.error(
                s.line_of_key("layout"),
                &s.child_key("layout"),
                &format!("{other:?}: expected \"nchw\" or \"nhwc\""),
            ));
        }
    };
    let dtype = match s.str("dtype")?.as_deref() {
        None | Some("f32") => DType::F32,
        Some("u8") => DType::U8,
        Some("i32") => DType::I32,
        Some(other) => {
            return Err(s.ctx.error(
                s.line_of_key("dtype"),
                &s.child_key("dtype"),
                &format!("{other:?}: expected \"f32\", \"u8\" or \"i32\""),
            ));
        }
    };
    let default_scale = if dtype == DType::F32 { 1.0 / 255.0 } else { 1.0 };
    let std = s.f32_triple("std")?.unwrap_or([1.0; 3]);
    if std.iter().any(|&v| v == 0.0 || !v.is_finite()) {
        return Err(s.ctx.error(
            s.line_of_key("std"),
            &s.child_key("std"),
            "every std must be finite and non-zero",
        ));
    }
    let channels = match s.str("channels")?.as_deref() {
        None | Some("rgb") => false,
        Some("bgr") => true,
        Some(other) => {
            return Err(s.ctx.error(
                s.line_of_key("channels"),
                &s.child_key("channels"),
                &format!("{other:?}: expected \"rgb\" or \"bgr\""),
            ));
        }
    };
    let pad = s.usize("pad")?.unwrap_or(0);
    if pad > 255 {
        return Err(s.ctx.error(s.line_of_key("pad"), &s.child_key("pad"), "is a pixel value, 0..255"));
    }
    let format = TensorFormat {
        layout,
        dtype,
        scale: s.f32("scale")?.unwrap_or(default_scale),
        mean: s.f32_triple("mean")?.unwrap_or([0.0; 3]),
        std,
        bgr: channels,
        pad: pad as u8,
    };
    let spec = InputSpec {
        name: s.str("name")?,
        size,
        resize,
        format,
        max_batch: s.usize("max_batch")?.unwrap_or(if top_down { 8 } else { 1 }).max(1),
    };
    s.finish()?;
    Ok(spec)
}

struct Ctx<'a> {
    text: &'a str,
    path: &'a Path,
}

impl Ctx<'_> {
    fn error(&self, line: usize, key: &str, reason: &str) -> PerceiveError {
        PerceiveError::Manifest {
            path: self.path.to_owned(),
            line,
            key: key.to_owned(),
            reason: reason.to_owned(),
        }
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())].iter().filter(|&&b| b == b'\n').count() + 1
}

/// A TOML table being read: every key read is marked, and [`finish`](Self::finish) rejects the
/// rest, so a typo never silently falls back to a default.
struct Section<'a> {
    ctx: &'a Ctx<'a>,
    /// Dotted path of this table (`pose2d.input`), empty at the root.
    key: String,
    table: &'a DeTable<'a>,
    line: usize,
    used: std::cell::RefCell<BTreeSet<String>>,
}

impl<'a> Section<'a> {
    fn child_key(&self, key: &str) -> String {
        if self.key.is_empty() { key.to_owned() } else { format!("{}.{key}", self.key) }
    }

    fn entry(&self, key: &str) -> Option<(Range<usize>, &'a DeValue<'a>)> {
        self.used.borrow_mut().insert(key.to_owned());
        self.table.iter().find(|(k, _)| k.get_ref().as_ref() == key).map(|(k, v)| (k.span(), v.get_ref()))
    }

    fn line_of_key(&self, key: &str) -> usize {
        self.table
            .iter()
            .find(|(k, _)| k.get_ref().as_ref() == key)
            .map_or(self.line, |(k, _)| line_of(self.ctx.text, k.span().start))
    }

    fn type_error(
        &self,
        span: &Range<usize>,
        key: &str,
        expected: &str,
        found: &DeValue<'_>,
    ) -> PerceiveError {
        self.ctx.error(
            line_of(self.ctx.text, span.start),
            &self.child_key(key),
            &format!("expected {expected}, found a {}", found.type_str()),
        )
    }

    fn table(&self, key: &str) -> Result<Option<Section<'a>>, PerceiveError> {
        let Some((span, value)) = self.entry(key) else { return Ok(None) };
        match value {
            DeValue::Table(t) => Ok(Some(Section {
                ctx: self.ctx,
                key: self.child_key(key),
                table: t,
                line: line_of(self.ctx.text, span.start),
                used: Default::default(),
            })),
            other => Err(self.type_error(&span, key, "a table", other)),
        }
    }

    fn str(&self, key: &str) -> Result<Option<String>, PerceiveError> {
        let Some((span, value)) = self.entry(key) else { return Ok(None) };
        match value {
            DeValue::String(v) => Ok(Some(v.to_string())),
            other => Err(self.type_error(&span, key, "a string", other)),
        }
    }

    fn required_str(&self, key: &str) -> Result<String, PerceiveError> {
        self.str(key)?.ok_or_else(|| self.ctx.error(self.line, &self.child_key(key), "is required"))
    }

    fn bool(&self, key: &str) -> Result<Option<bool>, PerceiveError> {
        let Some((span, value)) = self.entry(key) else { return Ok(None) };
        match value {
            DeValue::Boolean(v) => Ok(Some(*v)),
            other => Err(self.type_error(&span, key, "true or false", other)),
        }
    }

    fn number(&self, span: &Range<usize>, key: &str, value: &DeValue<'_>) -> Result<f64, PerceiveError> {
        let parsed = match value {
            DeValue::Integer(i) => {
                i64::from_str_radix(&i.as_str().replace('_', ""), i.radix()).ok().map(|v| v as f64)
            }
            DeValue::Float(f) => f.as_str().replace('_', "").parse::<f64>().ok(),
            _ => None,
        };
        parsed.ok_or_else(|| self.type_error(span, key, "a number", value))
    }

    fn f64(&self, key: &str) -> Result<Option<f64>, PerceiveError> {
        let Some((span, value)) = self.entry(key) else { return Ok(None) };
        let v = self.number(&span, key, value)?;
        if !v.is_finite() {
            return Err(self.ctx.error(
                line_of(self.ctx.text, span.start),
                &self.child_key(key),
                "must be finite",
            ));
        }
        Ok(Some(v))
    }

    fn f32(&self, key: &str) -> Result<Option<f32>, PerceiveError> {
        Ok(self.f64(key)?.map(|v| v as f32))
    }

    fn usize(&self, key: &str) -> Result<Option<usize>, PerceiveError> {
        let Some((span, value)) = self.entry(key) else { return Ok(None) };
        match value {
            DeValue::Integer(_) => {
                let v = self.number(&span, key, value)?;
                if v < 0.0 {
                    return Err(self.ctx.error(
                        line_of(self.ctx.text, span.start),
                        &self.child_key(key),
                        "must not be negative",
                    ));
                }
                Ok(Some(v as usize))
            }
            other => Err(self.type_error(&span, key, "a whole number", other)),
        }
    }

    fn u32_opt(&self, key: &str) -> Result<Option<u32>, PerceiveError> {
        Ok(self.usize(key)?.map(|v| v.min(u32::MAX as usize) as u32))
    }

    fn numbers(&self, key: &str, len: Option<usize>, whole: bool) -> Result<Option<Vec<f64>>, PerceiveError> {
        let Some((span, value)) = self.entry(key) else { return Ok(None) };
        let expected = match (len, whole) {
            (Some(n), true) => format!("an array of {n} whole numbers"),
            (Some(n), false) => format!("an array of {n} numbers"),
            (None, _) => "an array of whole numbers".to_owned(),
        };
        let DeValue::Array(items) = value else { return Err(self.type_error(&span, key, &expected, value)) };
        let mut out = Vec::with_capacity(items.len());
        for item in items.iter() {
            let item = item.get_ref();
            if whole && !matches!(item, DeValue::Integer(_)) {
                return Err(self.type_error(&span, key, &expected, item));
            }
            out.push(self.number(&span, key, item)?);
        }
        if len.is_some_and(|n| n != out.len()) || (whole && out.iter().any(|&v| v < 0.0)) {
            return Err(self.ctx.error(
                line_of(self.ctx.text, span.start),
                &self.child_key(key),
                &format!("expected {expected}"),
            ));
        }
        Ok(Some(out))
    }

    fn u32_pair(&self, key: &str) -> Result<Option<[u32; 2]>, PerceiveError> {
        Ok(self.numbers(key, Some(2), true)?.map(|v| [v[0] as u32, v[1] as u32]))
    }

    fn u32_list(&self, key: &str) -> Result<Option<Vec<u32>>, PerceiveError> {
        Ok(self.numbers(key, None, true)?.map(|v| v.into_iter().map(|x| x as u32).collect()))
    }

    fn f64_pair(&self, key: &str) -> Result<Option<[f64; 2]>, PerceiveError> {
        Ok(self.numbers(key, Some(2), false)?.map(|v| [v[0], v[1]]))
    }

    fn f32_triple(&self, key: &str) -> Result<Option<[f32; 3]>, PerceiveError> {
        Ok(self.numbers(key, Some(3), false)?.map(|v| [v[0] as f32, v[1] as f32, v[2] as f32]))
    }

    /// Rejects keys nobody read.
    fn finish(self) -> Result<(), PerceiveError> {
        let used = self.used.borrow();
        for (key, _) in self.table.iter() {
            let name = key.get_ref().as_ref();
            if !used.contains(name) {
                let line = line_of(self.ctx.text, key.span().start);
                let reason = if self.key.is_empty() {
                    format!("unknown section; expected one of {}", Kind::ALL.map(Kind::name).join(", "))
                } else {
                    let known: Vec<&str> = used.iter().map(String::as_str).collect();
                    format!("unknown key (this table takes: {})", known.join(", "))
                };
                return Err(self.ctx.error(line, &self.child_key(name), &reason));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Manifest, PerceiveError> {
        Manifest::parse(text, Path::new("/m/models.toml"))
    }

    const MOVENET: &str = r#"
[pose2d]
family = "movenet-multipose"
file = "movenet.onnx"
[pose2d.input]
size = [256, 192]
layout = "nhwc"
dtype = "i32"
"#;

    #[test]
    fn reads_a_minimal_manifest_with_defaults() {
        let m = parse(MOVENET).unwrap();
        let spec = m.get(Kind::Pose2d).unwrap();
        assert_eq!(spec.file, Path::new("/m/movenet.onnx"));
        assert_eq!(spec.id, "movenet");
        assert_eq!(spec.input.size, InputSize::Fixed(256, 192));
        assert_eq!(spec.input.format.scale, 1.0);
        assert_eq!(spec.family, Family::MovenetMultipose { output: None, min_score: 0.2 });
    }

    #[test]
    fn unknown_key_names_key_and_line() {
        let text = MOVENET.replace("dtype = \"i32\"", "dtype = \"i32\"\nmeen = [0, 0, 0]");
        let e = parse(&text).unwrap_err().to_string();
        assert!(e.contains("/m/models.toml:9: pose2d.input.meen: unknown key"), "{e}");
    }

    #[test]
    fn wrong_type_and_bad_value_name_the_line() {
        let e = parse(&MOVENET.replace("[256, 192]", "\"256x192\"")).unwrap_err().to_string();
        assert!(
            e.contains(":6: pose2d.input.size: expected an array of 2 whole numbers, found a string"),
            "{e}"
        );
        let e = parse(&MOVENET.replace("\"nhwc\"", "\"hwc\"")).unwrap_err().to_string();
        assert!(e.contains(":7: pose2d.input.layout: \"hwc\""), "{e}");
        let e = parse(&MOVENET.replace("movenet-multipose", "openpose")).unwrap_err().to_string();
        assert!(e.contains(":3: pose2d.family: \"openpose\" is not a pose2d family"), "{e}");
        let e = parse(&format!("{MOVENET}\n[bodies]\nfile = \"x\"\n")).unwrap_err().to_string();
        assert!(e.contains(":10: bodies: unknown section"), "{e}");
        let e = parse("[pose2d\nfile=1").unwrap_err().to_string();
        assert!(e.contains("models.toml:1: (syntax)"), "{e}");
    }

    #[test]
    fn top_down_needs_its_box_source() {
        let text = r#"
[segment]
family = "topdown-mask"
file = "blazepose.onnx"
boxes = "detector"
[segment.input]
size = [256, 256]
"#;
        let e = parse(text).unwrap_err().to_string();
        assert!(e.contains(":2: segment.boxes: takes person boxes from [detector]"), "{e}");
    }

    /// MoveNet, NanoDet on every 5th frame, BlazePose masks on the poses' and the detector's boxes.
    fn missed_people_manifest() -> String {
        format!(
            r#"{MOVENET}
[detector]
family = "nanodet"
file = "nanodet.onnx"
every = 5
[detector.input]
size = [416, 416]

[segment]
family = "topdown-mask"
file = "blazepose.onnx"
boxes = "pose2d+detector"
[segment.input]
size = [256, 256]
[segment.outputs]
mask = "activation_segmentation"
landmarks = "ld_3d"
presence = "output_poseflag"
"#
        )
    }

    #[test]
    fn the_segment_model_can_pose_the_people_the_pose_model_missed() {
        let m = parse(&missed_people_manifest()).unwrap();
        let Family::Nanodet { every, .. } = m.get(Kind::Detector).unwrap().family else { panic!() };
        assert_eq!(every, 5);
        let Family::SegmentTopdown { boxes, missed, .. } = &m.get(Kind::Segment).unwrap().family else {
            panic!()
        };
        assert_eq!(*boxes, BoxSource::PosesAndDetector);
        let missed = missed.as_ref().unwrap();
        assert_eq!(
            (missed.landmarks.as_str(), missed.presence.as_str(), missed.min_score),
            ("ld_3d", "output_poseflag", 0.5)
        );

        // The landmarks are required; without the detector there is nothing to add.
        let e =
            parse(&missed_people_manifest().replace("landmarks = \"ld_3d\"\n", "")).unwrap_err().to_string();
        assert!(e.contains("segment.outputs.landmarks: is required with boxes = \"pose2d+detector\""), "{e}");
        let no_detector = missed_people_manifest().replace("[detector]", "[unused]");
        assert!(parse(&no_detector).is_err());
        // Landmarks on pose boxes only are refused rather than ignored.
        let e = parse(&missed_people_manifest().replace("\"pose2d+detector\"", "\"pose2d\""))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("landmarks, presence and min_score are read only with boxes = \"pose2d+detector\""),
            "{e}"
        );
        // every = 0 is no schedule.
        let e = parse(&missed_people_manifest().replace("every = 5", "every = 0")).unwrap_err().to_string();
        assert!(e.contains("detector.every: must be at least 1"), "{e}");
    }

    #[test]
    fn a_detector_that_skips_frames_cannot_feed_a_model_on_its_boxes_alone() {
        let text = missed_people_manifest().replace("\"pose2d+detector\"", "\"detector\"").replace(
            "[segment.outputs]\nmask = \"activation_segmentation\"\nlandmarks = \"ld_3d\"\npresence = \"output_poseflag\"\n",
            "",
        );
        let e = parse(&text).unwrap_err().to_string();
        assert!(
            e.contains("detector.every: is 5, but [segment] takes its boxes from the detector alone"),
            "{e}"
        );
        assert!(parse(&text.replace("every = 5", "every = 1")).is_ok());
    }

    #[test]
    fn only_a_lifter_riding_on_the_segment_run_may_take_the_missed_people() {
        let lifter = |file: &str| {
            format!(
                "{}\n[regressor]\nfamily = \"blazepose\"\nfile = \"{file}\"\nboxes = \"pose2d+detector\"\n[regressor.input]\nsize = [256, 256]\n",
                missed_people_manifest()
            )
        };
        assert!(parse(&lifter("blazepose.onnx")).is_ok());
        let e = parse(&lifter("other.onnx")).unwrap_err().to_string();
        assert!(e.contains("regressor.boxes: \"pose2d+detector\" is for a topdown-mask model"), "{e}");
    }
}
