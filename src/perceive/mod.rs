//! Perception: the user's ONNX models, run through ONNX Runtime, turn a video into the four
//! observed modalities of the method (DESIGN.md §1) in the observation cache (§3.1).
//!
//! ```text
//! manifest.toml ─load─▶ Manifest ─┐
//! video ─decode thread─▶ frames ──┴─▶ per frame: detector → pose2d → segment → regressor → depth → appearance ─▶ CacheWriter
//! ```
//!
//! * [`runtime`]: finding and loading libonnxruntime (never a panic), sessions, execution providers;
//! * [`manifest`]: the TOML manifest, every key checked, errors with file:line and key;
//! * [`preprocess`]: letterbox/stretch/crop with an exact inverse ([`preprocess::Affine`]), layouts, dtypes;
//! * [`families`]: one module per model family (decoding into [`crate::observe`] types);
//! * [`appearance`]: each pose's colours (torso and legs), for association to tell people apart;
//! * [`check`]: whether a model file fits its manifest entry (`mocap models check`);
//! * [`driver`]: the `perceive` loop.

pub mod appearance;
pub mod check;
pub mod driver;
mod error;
pub mod families;
pub mod manifest;
pub mod model;
pub mod nms;
pub mod preprocess;
pub mod runtime;
pub mod timing;

use std::io::Read;
use std::path::Path;

pub use check::{ModelReport, check_models};
pub use driver::{PerceiveConfig, PerceiveSummary, perceive};
pub use error::PerceiveError;
pub use manifest::{Kind, Manifest};
pub use runtime::{Device, RuntimeInfo, RuntimeOptions, init_runtime};
pub use timing::ModelTiming;

/// Hex SHA-256 of a file, streamed.
pub fn sha256_file(path: &Path) -> std::io::Result<String> {
    use sha2::{Digest, Sha256};
    let mut file = std::fs::File::open(path)?;
    let mut hasher = Sha256::new();
    let mut buffer = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buffer)?;
        if n == 0 {
            break;
        }
        hasher.update(&buffer[..n]);
    }
    Ok(hasher.finalize().iter().map(|b| format!("{b:02x}")).collect())
}
