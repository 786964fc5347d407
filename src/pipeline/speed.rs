//! `mocap bench speed`: how long the fit takes, per part of an iteration, on a synthetic scene of a
//! chosen size — so that speed claims come with the command that reproduces them.
//!
//! A scene is synthesised (seeded), associated, cut to the first `people` people tracked, and
//! fitted by the full method for a fixed number of iterations. The fit's own timers
//! (`fit::optimize`'s part times: posing, each term, rasterising, the backward pass) are reported
//! per iteration, with the wall time of the iterations and of the whole fit. The parts are CPU
//! seconds summed over the threads, so they add up to more than the wall time on several cores.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use super::PipelineError;
use crate::associate::{AssociateConfig, associate};
use crate::body::BodyModel;
use crate::fit::{FitConfig, Method, fit};
use crate::gpu::DeviceChoice;
use crate::synth::{SynthConfig, synthesize};

#[derive(Debug, Clone, PartialEq)]
pub struct SpeedConfig {
    pub scene: String,
    pub seed: u64,
    pub frames: usize,
    pub people: usize,
    pub iterations: usize,
    /// Fit the cache without its depth (the floor from the people, as without a depth model).
    pub no_depth: bool,
    /// Where the fit runs.
    pub device: DeviceChoice,
}

/// One part of an iteration: its name as the fit's timers have it, and CPU milliseconds per
/// iteration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PartTime {
    pub part: String,
    pub ms_per_iteration: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpeedReport {
    pub scene: String,
    pub seed: u64,
    pub frames: usize,
    pub people: usize,
    pub person_frames: usize,
    pub iterations: usize,
    pub depth: bool,
    pub threads: usize,
    /// Where the fit ran: "cpu" or the GPU adapter and its precision (result.json's provenance).
    pub device: String,
    /// Wall seconds of the iterations alone, and of the whole fit (start, scene, outputs).
    pub iterations_s: f64,
    pub fit_s: f64,
    /// The parts, costliest first.
    pub parts: Vec<PartTime>,
}

/// Synthesises the scene into `work`, fits it and reports the times.
pub fn run(config: &SpeedConfig, model: &BodyModel, work: &Path) -> Result<SpeedReport, PipelineError> {
    let synth = SynthConfig {
        scene: config.scene.clone(),
        frames: config.frames,
        seed: config.seed,
        no_depth: config.no_depth,
        ..Default::default()
    };
    synthesize(work, &synth, model)?;
    let obs = crate::observe::read_cache(&work.join("obs"))?;
    let mut fit_config = FitConfig { method: Method::Full, device: config.device, ..Default::default() };
    fit_config.optimize.iterations = config.iterations;
    let mut tracks =
        associate(&obs, model, &AssociateConfig::for_fit(&obs.meta, fit_config.regressor_betas))?;
    if tracks.people.len() < config.people {
        return Err(PipelineError::TooFewPeople {
            scene: config.scene.clone(),
            seed: config.seed,
            tracked: tracks.people.len(),
            asked: config.people,
        });
    }
    tracks.people.truncate(config.people);
    let started = Instant::now();
    let fitted = fit(&obs, &tracks, model, &fit_config)?;
    let fit_s = started.elapsed().as_secs_f64();
    let seconds = |name: &str| fitted.result.timings.get(name).and_then(serde_json::Value::as_f64);
    let per_iteration = 1e3 / config.iterations.max(1) as f64;
    let mut parts: Vec<PartTime> = fitted
        .result
        .timings
        .iter()
        .filter_map(|(name, value)| {
            let part = name.strip_suffix("_cpu_s")?;
            Some(PartTime { part: part.to_owned(), ms_per_iteration: value.as_f64()? * per_iteration })
        })
        .filter(|p| p.ms_per_iteration > 0.0)
        .collect();
    parts.sort_by(|a, b| b.ms_per_iteration.total_cmp(&a.ms_per_iteration).then(a.part.cmp(&b.part)));
    Ok(SpeedReport {
        scene: config.scene.clone(),
        seed: config.seed,
        frames: config.frames,
        people: config.people,
        person_frames: fitted.result.people.iter().map(|p| p.frames.len()).sum(),
        iterations: config.iterations,
        depth: obs.depth.is_some(),
        threads: rayon::current_num_threads(),
        device: fitted.result.provenance.get("device").and_then(|d| d.as_str()).unwrap_or("cpu").to_owned(),
        iterations_s: seconds("iterations_s").unwrap_or(0.0),
        fit_s,
        parts,
    })
}

/// The report as a Markdown table (parts in CPU ms per iteration), with a heading line that
/// says what was measured.
pub fn markdown(report: &SpeedReport) -> String {
    let mut out = format!(
        "{} seed {}: {} frames × {} people ({} person-frames), {} iterations, {}, {} threads, on {}\n\n",
        report.scene,
        report.seed,
        report.frames,
        report.people,
        report.person_frames,
        report.iterations,
        if report.depth { "with depth" } else { "without depth" },
        report.threads,
        report.device
    );
    if report.device != "cpu" {
        out.push_str(
            "On the GPU, pose, backward, step, footing and the joints and temporal terms are the wall time of the \
             device's calls (upload, kernels, readback).\n\n",
        );
    }
    out.push_str("| part | CPU ms / iteration | share |\n|---|---:|---:|\n");
    let total: f64 = report.parts.iter().map(|p| p.ms_per_iteration).sum();
    for p in &report.parts {
        out.push_str(&format!(
            "| {} | {:.2} | {:.1} % |\n",
            p.part,
            p.ms_per_iteration,
            100.0 * p.ms_per_iteration / total.max(f64::MIN_POSITIVE)
        ));
    }
    out.push_str(&format!("| **all parts (CPU)** | {total:.2} | 100 % |\n"));
    let per_iteration = 1e3 * report.iterations_s / report.iterations.max(1) as f64;
    out.push_str(&format!(
        "\nwall: {:.2} s for the iterations ({per_iteration:.1} ms each), {:.2} s for the whole fit\n",
        report.iterations_s, report.fit_s
    ));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_lists_every_part_and_the_wall_time() {
        let report = SpeedReport {
            scene: "family".into(),
            seed: 1,
            frames: 10,
            people: 2,
            person_frames: 20,
            iterations: 4,
            depth: true,
            threads: 2,
            device: "cpu".into(),
            iterations_s: 2.0,
            fit_s: 3.0,
            parts: vec![
                PartTime { part: "pose".into(), ms_per_iteration: 300.0 },
                PartTime { part: "joints".into(), ms_per_iteration: 100.0 },
            ],
        };
        let table = markdown(&report);
        assert!(table.contains("| pose | 300.00 | 75.0 % |"), "{table}");
        assert!(table.contains("| joints | 100.00 | 25.0 % |"), "{table}");
        assert!(table.contains("| **all parts (CPU)** | 400.00 | 100 % |"), "{table}");
        assert!(
            table.contains("2.00 s for the iterations (500.0 ms each), 3.00 s for the whole fit"),
            "{table}"
        );
        assert!(table.starts_with(
            "family seed 1: 10 frames × 2 people (20 person-frames), 4 iterations, with depth, 2 threads"
        ));
    }
}
