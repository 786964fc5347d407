//! Does a model file fit its manifest entry? The same check runs before `perceive` and for
//! `mocap models check`, which reports every mismatch instead of stopping at the first.

use std::fmt;
use std::path::PathBuf;

use ort::value::TensorElementType;

use super::manifest::{Family, KeypointFormat, Manifest, ModelSpec};
use super::preprocess::{DType, InputSize, Layout};
use super::runtime::{RuntimeOptions, TensorInfo, init_runtime, load_session};
use super::{PerceiveError, sha256_file};

/// What the check found for one model.
pub struct ContractReport {
    /// The input to feed, when one fits.
    pub input: Option<TensorInfo>,
    /// Role → output name, for the roles that could be resolved.
    pub roles: Vec<(String, String)>,
    pub mismatches: Vec<String>,
}

/// One output the family needs: its role, the name the manifest gave, the names tried when it
/// gave none, and the ranks it may have.
struct Need {
    role: &'static str,
    name: Option<String>,
    defaults: &'static [&'static str],
    ranks: &'static [usize],
    /// Size of the last axis when it is fixed by the family.
    last: Option<i64>,
}

fn need(
    role: &'static str,
    name: &Option<String>,
    defaults: &'static [&'static str],
    ranks: &'static [usize],
) -> Need {
    Need { role, name: name.clone(), defaults, ranks, last: None }
}

fn needs(family: &Family) -> Vec<Need> {
    let named = |s: &String| Some(s.clone());
    match family {
        Family::DepthMap { output, .. } => {
            vec![need("depth", output, &["predicted_depth", "depth"], &[2, 3, 4])]
        }
        Family::MovenetMultipose { output, .. } => {
            vec![Need { last: Some(56), ..need("keypoints", output, &["output_0"], &[3]) }]
        }
        Family::YoloPose { output, .. } => vec![need("predictions", output, &["output0"], &[3])],
        Family::TopdownKeypoints { output, format: KeypointFormat::Blazepose33, .. } => {
            vec![Need { last: Some(195), ..need("keypoints", output, &["ld_3d", "Identity"], &[2]) }]
        }
        Family::TopdownKeypoints { output, format: KeypointFormat::Heatmaps, .. } => {
            vec![need("keypoints", output, &["heatmaps", "output"], &[4])]
        }
        // Resolved by shape at run time (NanoDet's output names are opaque and its shapes dynamic).
        Family::Nanodet { .. } => Vec::new(),
        Family::RegressorCrop { global_orient, body_pose, betas, camera, .. } => {
            let mut v = vec![
                need("body_pose", &named(body_pose), &[], &[2, 3, 4]),
                need("betas", &named(betas), &[], &[2]),
                Need { last: Some(3), ..need("camera", &named(camera), &[], &[2]) },
            ];
            if global_orient.is_some() {
                v.push(need("global_orient", global_orient, &[], &[2, 3, 4]));
            }
            v
        }
        Family::RegressorSlots { pose, betas, camera, score, .. } => vec![
            Need { last: Some(72), ..need("pose", &named(pose), &[], &[3]) },
            Need { last: Some(10), ..need("betas", &named(betas), &[], &[3]) },
            Need { last: Some(3), ..need("camera", &named(camera), &[], &[3]) },
            need("score", &named(score), &[], &[2]),
        ],
        Family::RegressorBlazepose { world, landmarks, presence, .. } => vec![
            Need { last: Some(117), ..need("world", &named(world), &[], &[2]) },
            Need { last: Some(195), ..need("landmarks", &named(landmarks), &[], &[2]) },
            need("presence", &named(presence), &[], &[2]),
        ],
        Family::SegmentTopdown { output, missed, .. } => {
            let mut needs =
                vec![need("mask", output, &["activation_segmentation", "Identity_2", "mask"], &[3, 4])];
            if let Some(missed) = missed {
                needs.push(Need {
                    last: Some(195),
                    ..need("landmarks", &named(&missed.landmarks), &[], &[2])
                });
                needs.push(need("presence", &named(&missed.presence), &[], &[2]));
            }
            needs
        }
        Family::YoloSeg { output, protos, .. } => {
            vec![need("predictions", &named(output), &[], &[3]), need("protos", &named(protos), &[], &[4])]
        }
        Family::LabelMap { output } => vec![need("labels", output, &["labels"], &[2, 3, 4])],
    }
}

fn dtype_of(d: DType) -> TensorElementType {
    match d {
        DType::F32 => TensorElementType::Float32,
        DType::U8 => TensorElementType::Uint8,
        DType::I32 => TensorElementType::Int32,
    }
}

/// Checks the model's declared inputs and outputs against its manifest entry.
pub fn contract(spec: &ModelSpec, inputs: &[TensorInfo], outputs: &[TensorInfo]) -> ContractReport {
    let mut mismatches = Vec::new();
    let list = |v: &[TensorInfo]| v.iter().map(TensorInfo::describe).collect::<Vec<_>>().join(", ");
    let key = |k: &str| format!("[{}.{k}]", spec.kind);

    // Input.
    let input = match &spec.input.name {
        Some(name) => inputs.iter().find(|i| &i.name == name).cloned().or_else(|| {
            mismatches.push(format!(
                "{} name = {name:?}, but the model's inputs are {}",
                key("input"),
                list(inputs)
            ));
            None
        }),
        None if inputs.len() == 1 => Some(inputs[0].clone()),
        None => {
            mismatches.push(format!(
                "the model has {} inputs ({}); name the image one in {} name",
                inputs.len(),
                list(inputs),
                key("input")
            ));
            None
        }
    };
    if let Some(input) = &input {
        let want = dtype_of(spec.input.format.dtype);
        if input.dtype != Some(want) {
            mismatches.push(format!(
                "input {} is {}, the manifest's dtype is {:?}",
                input.name,
                input.dtype.map_or("not a tensor".to_owned(), |t| format!("{t:?}")),
                want
            ));
        }
        if input.shape.len() != 4 {
            mismatches.push(format!(
                "input {} has rank {}, an image input needs rank 4",
                input.describe(),
                input.shape.len()
            ));
        } else {
            let (c, h, w) = match spec.input.format.layout {
                Layout::Nchw => (input.shape[1], input.shape[2], input.shape[3]),
                Layout::Nhwc => (input.shape[3], input.shape[1], input.shape[2]),
            };
            if c >= 0 && c != 3 {
                mismatches.push(format!(
                    "input {} has {c} channels where layout {:?} puts them; check {} layout",
                    input.describe(),
                    spec.input.format.layout,
                    key("input")
                ));
            }
            match spec.input.size {
                InputSize::Fixed(tw, th) => {
                    if (h >= 0 && h != i64::from(th)) || (w >= 0 && w != i64::from(tw)) {
                        mismatches.push(format!(
                            "input {} is {w}x{h} (WxH), the manifest's size is [{tw}, {th}]",
                            input.describe()
                        ));
                    }
                }
                InputSize::LongSide { .. } if h >= 0 || w >= 0 => mismatches.push(format!(
                    "input {} has a fixed size; give size = [{w}, {h}] instead of long_side",
                    input.describe()
                )),
                InputSize::LongSide { .. } => {}
            }
        }
    }

    // Outputs.
    let mut roles = Vec::new();
    for need in needs(&spec.family) {
        let found = match &need.name {
            Some(name) => outputs.iter().find(|o| &o.name == name).or_else(|| {
                mismatches.push(format!(
                    "{} {} = {name:?}, but the model's outputs are {}",
                    key("outputs"),
                    need.role,
                    list(outputs)
                ));
                None
            }),
            None => {
                let by_default = need.defaults.iter().find_map(|d| outputs.iter().find(|o| &o.name == d));
                let only = (outputs.len() == 1).then(|| &outputs[0]);
                by_default.or(only).or_else(|| {
                    mismatches.push(format!(
                        "the model has {} outputs ({}); name the {} output in {} {}",
                        outputs.len(),
                        list(outputs),
                        need.role,
                        key("outputs"),
                        need.role
                    ));
                    None
                })
            }
        };
        let Some(output) = found else { continue };
        if output.dtype.is_none() {
            mismatches.push(format!("output {} is not a tensor", output.name));
        }
        // A rank of 0 means ONNX Runtime does not know it (fully dynamic): checked at run time.
        let rank = output.shape.len();
        if rank > 0 && !need.ranks.contains(&rank) {
            mismatches.push(format!(
                "output {} ({}) has rank {rank}; family {} expects rank {}",
                output.name,
                need.role,
                spec.family.name(),
                need.ranks.iter().map(ToString::to_string).collect::<Vec<_>>().join(" or ")
            ));
        } else if let (Some(last), Some(&found)) = (need.last, output.shape.last())
            && found >= 0
            && found != last
        {
            mismatches.push(format!(
                "output {} ({}) has {found} values on its last axis; family {} expects {last}",
                output.describe(),
                need.role,
                spec.family.name()
            ));
        }
        roles.push((need.role.to_owned(), output.name.clone()));
    }
    if let Family::Nanodet { strides, .. } = &spec.family {
        if outputs.len() != 2 * strides.len() {
            mismatches.push(format!(
                "family nanodet with {} strides expects {} outputs (scores and box bins per stride), the model has {}: {}",
                strides.len(),
                2 * strides.len(),
                outputs.len(),
                list(outputs)
            ));
        }
        roles.extend(outputs.iter().map(|o| (o.name.clone(), o.name.clone())));
    }
    ContractReport { input, roles, mismatches }
}

/// `mocap models check`: one line per model.
#[derive(Debug, Clone)]
pub struct ModelReport {
    pub kind: String,
    pub family: String,
    pub file: PathBuf,
    pub ok: bool,
    pub sha256: Option<String>,
    /// Inputs and outputs as the file declares them.
    pub io: Vec<String>,
    pub mismatches: Vec<String>,
    pub load_ms: f64,
}

impl fmt::Display for ModelReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let status = if self.ok { "ok" } else { "MISMATCH" };
        write!(f, "{:<9} {:<17} {status:<8} {}", self.kind, self.family, self.file.display())?;
        if self.ok {
            write!(f, " ({:.0} ms)", self.load_ms)?;
        }
        for line in &self.io {
            write!(f, "\n    {line}")?;
        }
        for m in &self.mismatches {
            write!(f, "\n    - {m}")?;
        }
        Ok(())
    }
}

/// Loads every model of the manifest and reports how each fits. A runtime that cannot be loaded
/// is an error; a model that does not load or fit is a report with `ok = false`.
pub fn check_models(
    manifest: &Manifest,
    options: &RuntimeOptions,
) -> Result<Vec<ModelReport>, PerceiveError> {
    init_runtime(options)?;
    let mut reports = Vec::new();
    for spec in &manifest.models {
        let mut report = ModelReport {
            kind: spec.kind.name().to_owned(),
            family: spec.family.name().to_owned(),
            file: spec.file.clone(),
            ok: false,
            sha256: None,
            io: Vec::new(),
            mismatches: Vec::new(),
            load_ms: 0.0,
        };
        match sha256_file(&spec.file) {
            Ok(sha) => {
                if let Some(expected) = spec.sha256.as_ref().filter(|e| **e != sha) {
                    report.mismatches.push(format!("sha256 is {sha}, the manifest says {expected}"));
                }
                report.sha256 = Some(sha);
            }
            Err(e) => {
                report.mismatches.push(format!("cannot read the file: {e}"));
                reports.push(report);
                continue;
            }
        }
        match load_session(spec.kind.name(), &spec.file, options) {
            Ok(loaded) => {
                report.load_ms = loaded.load_ms;
                report.io.extend(loaded.inputs.iter().map(|i| format!("in  {}", i.describe())));
                report.io.extend(loaded.outputs.iter().map(|o| format!("out {}", o.describe())));
                report.mismatches.extend(contract(spec, &loaded.inputs, &loaded.outputs).mismatches);
            }
            Err(e) => report.mismatches.push(e.to_string()),
        }
        report.ok = report.mismatches.is_empty();
        reports.push(report);
    }
    Ok(reports)
}
