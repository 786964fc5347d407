//! One loaded model: its session (built once, warmed up), the resolved input and output names,
//! and running a prepared tensor batch into owned, checked outputs.

use std::borrow::Cow;
use std::collections::HashMap;
use std::time::Instant;

use ort::session::SessionInputValue;
use ort::value::{Tensor, TensorElementType};

use super::check::{ContractReport, contract};
use super::families::missed::MissedPeople;
use super::manifest::ModelSpec;
use super::preprocess::{DType, TensorBatch, TensorData};
use super::runtime::{LoadedSession, RuntimeOptions, TensorInfo, load_session};
use super::timing::StageTimes;
use super::{PerceiveError, sha256_file};

/// One output, copied out of ONNX Runtime as f32.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputTensor {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

/// A run's outputs by role (the family's name for them: `keypoints`, `mask`, ...).
pub struct Outputs {
    pub model: String,
    pub frame: usize,
    by_role: HashMap<String, (String, OutputTensor)>,
}

impl Outputs {
    /// The output playing `role`, with its tensor name (for messages).
    pub fn get(&self, role: &str) -> Result<(&str, &OutputTensor), PerceiveError> {
        self.by_role.get(role).map(|(name, t)| (name.as_str(), t)).ok_or_else(|| PerceiveError::Output {
            model: self.model.clone(),
            frame: self.frame,
            output: role.to_owned(),
            reason: "missing from the run's outputs".into(),
        })
    }

    pub fn has(&self, role: &str) -> bool {
        self.by_role.contains_key(role)
    }

    /// An error about one output, naming the model and frame.
    pub fn error(&self, role: &str, reason: impl Into<String>) -> PerceiveError {
        let output = self.by_role.get(role).map_or(role, |(name, _)| name.as_str()).to_owned();
        PerceiveError::Output { model: self.model.clone(), frame: self.frame, output, reason: reason.into() }
    }

    /// The same outputs for the batch items `items` only (in that order), for decoders that read
    /// item i of every output as person i.
    pub fn select(&self, items: &[usize]) -> Result<Self, PerceiveError> {
        let mut by_role = HashMap::with_capacity(self.by_role.len());
        for (role, (name, t)) in &self.by_role {
            let Some((&n, rest)) = t.shape.split_first() else {
                return Err(self.error(role, "has no batch axis"));
            };
            let per_item = rest.iter().product::<usize>();
            if items.iter().any(|&i| i >= n) || t.data.len() != n * per_item {
                return Err(self.error(role, format!("has shape {:?}; items {items:?} asked for", t.shape)));
            }
            let data = items
                .iter()
                .flat_map(|&i| t.data[i * per_item..(i + 1) * per_item].iter().copied())
                .collect();
            let shape = std::iter::once(items.len()).chain(rest.iter().copied()).collect();
            by_role.insert(role.clone(), (name.clone(), OutputTensor { shape, data }));
        }
        Ok(Self { model: self.model.clone(), frame: self.frame, by_role })
    }

    /// Test helper and golden-data entry point: outputs from known tensors.
    pub fn from_tensors(model: &str, frame: usize, tensors: Vec<(&str, OutputTensor)>) -> Self {
        let by_role = tensors.into_iter().map(|(role, t)| (role.to_owned(), (role.to_owned(), t))).collect();
        Self { model: model.to_owned(), frame, by_role }
    }
}

pub struct Model {
    pub spec: ModelSpec,
    pub label: String,
    pub input: TensorInfo,
    /// Role → output tensor name.
    pub roles: Vec<(String, String)>,
    pub sha256: String,
    pub provider: &'static str,
    pub times: StageTimes,
    /// The manifest's `blazepose` regressor reads this (segment) model's runs: same file, same
    /// boxes, so the network runs once per person crop for the mask and the 3D start.
    pub lifts_too: bool,
    /// For a segment model on `pose2d+detector` boxes: the missed people it follows from frame
    /// to frame.
    pub missed: MissedPeople,
    session: ort::session::Session,
}

impl Model {
    /// Loads and checks the model (file, sha256, contract). `warm_up` runs it once on a zero tensor
    /// of its input size, so the first frame's timing is not the allocator's.
    pub fn load(spec: &ModelSpec, options: &RuntimeOptions) -> Result<Self, PerceiveError> {
        Self::load_sharing(spec, None, options)
    }

    /// As [`load`](Self::load), and when `companion` is given (a model spec whose file and crops
    /// are this one's) its outputs are fetched by every run too, so one run serves both.
    pub fn load_sharing(
        spec: &ModelSpec,
        companion: Option<&ModelSpec>,
        options: &RuntimeOptions,
    ) -> Result<Self, PerceiveError> {
        let label = match companion {
            Some(other) => format!("{}+{}", spec.kind.name(), other.kind.name()),
            None => spec.kind.name().to_owned(),
        };
        let sha256 = sha256_file(&spec.file).map_err(|e| PerceiveError::ModelFile {
            model: label.clone(),
            path: spec.file.clone(),
            reason: format!("cannot read: {e}"),
        })?;
        if let Some(expected) = &spec.sha256
            && *expected != sha256
        {
            return Err(PerceiveError::ModelFile {
                model: label,
                path: spec.file.clone(),
                reason: format!("sha256 is {sha256}, the manifest says {expected}"),
            });
        }
        let LoadedSession { session, inputs, outputs, provider, .. } =
            load_session(&label, &spec.file, options)?;
        let ContractReport { input, mut roles, mut mismatches } = contract(spec, &inputs, &outputs);
        if let Some(other) = companion {
            let report = contract(other, &inputs, &outputs);
            roles.extend(report.roles);
            mismatches.extend(report.mismatches);
        }
        let input = match (input, mismatches.is_empty()) {
            (Some(input), true) => input,
            _ => {
                return Err(PerceiveError::Contract {
                    model: label,
                    family: spec.family.name().to_owned(),
                    mismatches,
                });
            }
        };
        Ok(Self {
            spec: spec.clone(),
            label,
            input,
            roles,
            sha256,
            provider,
            times: StageTimes::default(),
            lifts_too: companion.is_some(),
            missed: MissedPeople::default(),
            session,
        })
    }

    pub fn warm_up(&mut self, width: u32, height: u32) -> Result<(), PerceiveError> {
        let batch = TensorBatch::new(1, width, height, self.spec.input.format.layout);
        self.run(super::error::WARM_UP_FRAME, batch).map(|_| ())
    }

    /// Runs one batch; the time goes to `times.infer`.
    pub fn run(&mut self, frame: usize, batch: TensorBatch) -> Result<Outputs, PerceiveError> {
        let started = Instant::now();
        let (shape, data) = batch.into_dtype(self.spec.input.format.dtype);
        let failed = |reason: String| PerceiveError::Inference { model: self.label.clone(), frame, reason };
        let value: SessionInputValue<'_> = match data {
            TensorData::F32(v) => Tensor::from_array((shape, v)).map(Into::into),
            TensorData::U8(v) => Tensor::from_array((shape, v)).map(Into::into),
            TensorData::I32(v) => Tensor::from_array((shape, v)).map(Into::into),
        }
        .map_err(|e| failed(e.to_string()))?;
        let inputs = vec![(Cow::from(self.input.name.as_str()), value)];
        let outputs = self.session.run(inputs).map_err(|e| failed(e.to_string()))?;
        let mut by_role = HashMap::new();
        for (role, name) in &self.roles {
            let value =
                outputs.get(name.as_str()).ok_or_else(|| failed(format!("no output named {name}")))?;
            let tensor = to_f32(value).map_err(|reason| PerceiveError::Output {
                model: self.label.clone(),
                frame,
                output: name.clone(),
                reason,
            })?;
            if let Some(bad) = tensor.data.iter().position(|v| !v.is_finite()) {
                return Err(PerceiveError::Output {
                    model: self.label.clone(),
                    frame,
                    output: name.clone(),
                    reason: format!(
                        "holds non-finite values (first at flat index {bad}: {})",
                        tensor.data[bad]
                    ),
                });
            }
            by_role.insert(role.clone(), (name.clone(), tensor));
        }
        self.times.infer += started.elapsed();
        Ok(Outputs { model: self.label.clone(), frame, by_role })
    }

    pub fn dtype(&self) -> DType {
        self.spec.input.format.dtype
    }
}

fn to_f32(value: &ort::value::DynValue) -> Result<OutputTensor, String> {
    macro_rules! copy {
        ($t:ty) => {{
            let (shape, data) = value.try_extract_tensor::<$t>().map_err(|e| e.to_string())?;
            let shape = shape.iter().map(|&d| d.max(0) as usize).collect();
            Ok(OutputTensor { shape, data: data.iter().map(|&v| v as f32).collect() })
        }};
    }
    let dtype = value.dtype().tensor_type().ok_or_else(|| "is not a tensor".to_owned())?;
    match dtype {
        TensorElementType::Float32 => copy!(f32),
        TensorElementType::Float64 => copy!(f64),
        TensorElementType::Int64 => copy!(i64),
        TensorElementType::Int32 => copy!(i32),
        TensorElementType::Uint8 => copy!(u8),
        other => Err(format!("has element type {other:?}; expected float32 (or an integer type)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn select_keeps_the_asked_batch_items_of_every_output_in_order() {
        let t = |shape: Vec<usize>| {
            let n = shape.iter().product::<usize>();
            OutputTensor { shape, data: (0..n).map(|v| v as f32).collect() }
        };
        let outputs = Outputs::from_tensors("m", 3, vec![("a", t(vec![3, 2])), ("b", t(vec![3, 1, 2, 1]))]);
        let picked = outputs.select(&[2, 0]).unwrap();
        let (_, a) = picked.get("a").unwrap();
        assert_eq!((a.shape.clone(), a.data.clone()), (vec![2, 2], vec![4.0, 5.0, 0.0, 1.0]));
        let (_, b) = picked.get("b").unwrap();
        assert_eq!((b.shape.clone(), b.data.clone()), (vec![2, 1, 2, 1], vec![4.0, 5.0, 0.0, 1.0]));
        assert_eq!(outputs.select(&[]).unwrap().get("a").unwrap().1.shape, vec![0, 2]);
        let e = outputs.select(&[3]).err().unwrap().to_string();
        assert!(e.contains("items [3]"), "{e}");
    }
}
