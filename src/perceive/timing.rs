//! Per-model stage timings (pre-processing, inference, post-processing), kept separately as usls
//! does, so a slow stage is visible.

use std::fmt;
use std::time::Duration;

use serde::Serialize;

#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    pub pre: Duration,
    pub infer: Duration,
    pub post: Duration,
    /// Session runs (a frame may need several: one per batch of crops).
    pub runs: usize,
}

/// Mean milliseconds per frame for one model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModelTiming {
    pub kind: String,
    pub id: String,
    pub provider: String,
    pub pre_ms: f64,
    pub infer_ms: f64,
    pub post_ms: f64,
    pub runs_per_frame: f64,
}

impl ModelTiming {
    pub fn new(kind: &str, id: &str, provider: &str, times: &StageTimes, frames: usize) -> Self {
        let per = |d: Duration| d.as_secs_f64() * 1e3 / frames.max(1) as f64;
        Self {
            kind: kind.to_owned(),
            id: id.to_owned(),
            provider: provider.to_owned(),
            pre_ms: per(times.pre),
            infer_ms: per(times.infer),
            post_ms: per(times.post),
            runs_per_frame: times.runs as f64 / frames.max(1) as f64,
        }
    }

    pub fn total_ms(&self) -> f64 {
        self.pre_ms + self.infer_ms + self.post_ms
    }
}

impl fmt::Display for ModelTiming {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:<9} {:<22} {:>4}  pre {:>7.2}  infer {:>8.2}  post {:>7.2} ms/frame  ({:.1} runs/frame, {:.1} frames/s alone)",
            self.kind,
            self.id,
            self.provider,
            self.pre_ms,
            self.infer_ms,
            self.post_ms,
            self.runs_per_frame,
            1e3 / self.total_ms().max(1e-9)
        )
    }
}
