//! Jobs on synthetic scenes: `synth` (a scene with its truth), `demo`, `bench fit` and
//! `bench speed`.

use std::path::Path;

use anyhow::Result;

use mocap::body::BodyModel;
use mocap::pipeline::bench::BenchConfig;
use mocap::synth::{SynthConfig, SynthSummary};

use crate::cli::config::Verbosity;

pub fn synth(out: &Path, config: &SynthConfig, body_model: &Path, verbosity: Verbosity) -> Result<()> {
    let model = BodyModel::load(body_model)?;
    let summary = mocap::synth::synthesize(out, config, &model)?;
    report_synthesized(&summary, config, verbosity);
    Ok(())
}

fn report_synthesized(summary: &SynthSummary, config: &SynthConfig, verbosity: Verbosity) {
    if verbosity == Verbosity::Quiet {
        return;
    }
    let people: Vec<String> = summary.people.iter().map(|(p, h)| format!("{p} {h:.2} m")).collect();
    eprintln!(
        "mocap: wrote the {:?} scene to {}: {} frames, {} people ({}){} in {:.1} s",
        config.scene,
        summary.dir.display(),
        summary.frames,
        summary.people.len(),
        people.join(", "),
        if summary.video.is_some() { ", with video.mp4" } else { "" },
        summary.seconds
    );
}

/// The built-in default job: a synthetic family scene (no downloads), then every stage on it.
pub fn demo(
    out: &Path,
    config: &SynthConfig,
    body_model: &Path,
    device: mocap::gpu::DeviceChoice,
    verbosity: Verbosity,
) -> Result<()> {
    let model = BodyModel::load(body_model)?;
    let report = mocap::pipeline::demo::run(out, config, &model, device, &mut |s| {
        report_synthesized(s, config, verbosity)
    })?;
    println!("{report}");
    Ok(())
}

/// `mocap bench fit`: every scene × seed × variant, a row printed as each finishes, the table at
/// the end and every row's metrics in OUT/bench.json.
pub fn bench_fit(out: &Path, config: &BenchConfig, body_model: &Path, verbosity: Verbosity) -> Result<()> {
    let model = BodyModel::load(body_model)?;
    let rows = mocap::pipeline::bench::run(config, &model, out, &mut |row| {
        if verbosity != Verbosity::Quiet {
            eprintln!(
                "mocap: {} seed {} {}: MRPE {:.0} mm, root AP@25 {:.1} %, worst height {:+.1} % ({:.1} s)",
                row.scene,
                row.seed,
                row.variant,
                row.metrics.mrpe_mm,
                100.0 * row.metrics.root_ap_25,
                mocap::eval::bench::worst_height_error(&row.metrics),
                row.seconds
            );
        }
    })?;
    print!("{}", mocap::eval::bench::markdown(&rows));
    Ok(())
}

/// `mocap bench associate`: the scenes synthesised into OUT and associated, a line per row as
/// it is done, then the table.
pub fn bench_associate(
    out: &Path,
    config: &mocap::pipeline::bench::AssociationBenchConfig,
    body_model: &Path,
    verbosity: Verbosity,
) -> Result<()> {
    let model = BodyModel::load(body_model)?;
    let rows = mocap::pipeline::bench::run_association(config, &model, out, &mut |row| {
        if verbosity != Verbosity::Quiet {
            let m = &row.metrics;
            eprintln!(
                "mocap: {} seed {}: {} tracks for {} people, {} identity switches, {} fragments, {:.1} % covered ({:.2} s)",
                row.scene,
                row.seed,
                m.tracks,
                m.true_people,
                m.identity_switches,
                m.fragments,
                100.0 * m.covered(),
                row.seconds
            );
        }
    })?;
    print!("{}", mocap::eval::association::markdown(&rows));
    Ok(())
}

/// `mocap bench speed`: the scene synthesised into OUT, fitted, the table printed and its numbers
/// written to OUT/speed.json.
pub fn bench_speed(
    out: &Path,
    config: &mocap::pipeline::speed::SpeedConfig,
    body_model: &Path,
) -> Result<()> {
    let model = BodyModel::load(body_model)?;
    let report = mocap::pipeline::speed::run(config, &model, out)?;
    let path = out.join("speed.json");
    let text = serde_json::to_string_pretty(&report).expect("numbers and strings only");
    mocap::atomic::write(&path, text.as_bytes())
        .map_err(|source| mocap::pipeline::PipelineError::Write { path: path.clone(), source })?;
    print!("{}", mocap::pipeline::speed::markdown(&report));
    Ok(())
}
