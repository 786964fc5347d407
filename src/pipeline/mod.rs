//! The stages chained, once, for every driver: the CLI's `mocap VIDEO` and `mocap fit`, the demo
//! and `mocap bench fit` all call these functions, so a change to how the stages connect lands in
//! one place.
//!
//! * [`capture`]: `mocap VIDEO`, video → perceive → associate → fit → export, with the
//!   observation cache reused when nothing it was made from has changed;
//! * [`fit`]: `mocap fit`, an observation cache → associate → fit → the run's files;
//! * [`outputs`]: a run's files written and published together;
//! * [`demo`]: the built-in synthetic scene fitted by the baseline and the full method;
//! * [`bench`]: `mocap bench fit`, synthetic scenes × seeds × variants scored against the truth;
//! * [`speed`]: `mocap bench speed`, the fit's time per part of an iteration on a scene of a chosen size.

pub mod bench;
pub mod capture;
pub mod demo;
pub mod fit;
pub mod outputs;
pub mod speed;

use std::path::PathBuf;

pub use capture::{CaptureConfig, CaptureReport, INPUTS_KEY, capture, check_capture_manifest, inputs_key};
pub use fit::{FitRun, fit_cache};
pub use outputs::{display_paths, is_run_output, write_run};

use crate::associate::AssociateError;
use crate::body::BodyError;
use crate::fit::FitError;
use crate::observe::CacheError;
use crate::perceive::PerceiveError;

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Perceive(#[from] PerceiveError),
    #[error(transparent)]
    Cache(#[from] CacheError),
    #[error(transparent)]
    Associate(#[from] AssociateError),
    #[error(transparent)]
    Fit(#[from] FitError),
    #[error(transparent)]
    Body(#[from] BodyError),
    #[error(transparent)]
    Export(#[from] crate::export::ExportError),
    #[error(transparent)]
    Synth(#[from] crate::synth::SynthError),
    #[error(transparent)]
    Video(#[from] crate::video::VideoError),
    #[error("{}: {reason}", path.display())]
    Input { path: PathBuf, reason: String },
    /// The manifest cannot give what the fit starts from; said before any frame is decoded.
    #[error("{}: {reason}", path.display())]
    Manifest { path: PathBuf, reason: String },
    /// `mocap bench speed` asked for more people than its scene tracks.
    #[error("the {scene:?} scene tracks {tracked} people at seed {seed}; --people {asked} asks for more")]
    TooFewPeople { scene: String, seed: u64, tracked: usize, asked: usize },
    #[error("{}: cannot write", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}
