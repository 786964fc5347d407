use std::path::PathBuf;

use thiserror::Error;

use crate::observe::CacheError;
use crate::video::VideoError;

/// Everything perception can refuse or fail at. Messages name the model (by its manifest kind,
/// e.g. `pose2d`), and the file, key, line or frame where one applies.
#[derive(Debug, Error)]
pub enum PerceiveError {
    /// No ONNX Runtime library could be found or loaded.
    #[error(
        "ONNX Runtime: {reason}; hint: run scripts/setup.sh, or point --ort-lib (or MOCAP_ORT_LIB) at libonnxruntime.so"
    )]
    Runtime { reason: String },

    #[error("{}: cannot read the manifest", path.display())]
    ManifestRead {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// A manifest that is not valid TOML or does not fit the schema; `key` is the dotted path.
    #[error("{}:{line}: {key}: {reason}", path.display())]
    Manifest { path: PathBuf, line: usize, key: String, reason: String },

    #[error("model {model} ({}): {reason}", path.display())]
    ModelFile { model: String, path: PathBuf, reason: String },

    /// The session could not be built (corrupt file, unsupported operator, ...).
    #[error("model {model} ({}): ONNX Runtime cannot load it: {reason}", path.display())]
    ModelLoad { model: String, path: PathBuf, reason: String },

    /// The model's real inputs/outputs do not fit what its manifest family expects.
    #[error("model {model}: does not fit family {family}: {}", mismatches.join("; "))]
    Contract { model: String, family: String, mismatches: Vec<String> },

    #[error("model {model}: {}: inference failed: {reason}", frame_label(*frame))]
    Inference { model: String, frame: usize, reason: String },

    /// An output with the wrong shape or non-finite values.
    #[error("model {model}: {}: output {output}: {reason}", frame_label(*frame))]
    Output { model: String, frame: usize, output: String, reason: String },

    #[error(transparent)]
    Video(#[from] VideoError),

    #[error(transparent)]
    Cache(#[from] CacheError),

    #[error("{0}")]
    InvalidOption(String),
}

impl PerceiveError {
    pub(crate) fn runtime(reason: impl Into<String>) -> Self {
        Self::Runtime { reason: reason.into() }
    }
}

/// The frame index of the run each model makes on a blank image before the video (to load and
/// check it): not a frame of the video.
pub const WARM_UP_FRAME: usize = usize::MAX;

fn frame_label(frame: usize) -> String {
    match frame {
        WARM_UP_FRAME => "the warm-up run on a blank image".into(),
        t => format!("frame {t}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_warm_up_run_is_not_named_as_a_frame() {
        let e = PerceiveError::Output {
            model: "depth".into(),
            frame: WARM_UP_FRAME,
            output: "d".into(),
            reason: "NaN".into(),
        };
        assert_eq!(e.to_string(), "model depth: the warm-up run on a blank image: output d: NaN");
        let e = PerceiveError::Inference { model: "depth".into(), frame: 7, reason: "x".into() };
        assert_eq!(e.to_string(), "model depth: frame 7: inference failed: x");
    }
}
