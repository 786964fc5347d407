//! Running a resolved job: each calls the library (the stages through [`mocap::pipeline`]), prints
//! what it made and returns the library's typed error, which [`super::main`] turns into one line
//! and an exit code.

mod body;
mod results;
mod stages;
mod synthetic;
mod video;

use std::process::ExitCode;

use anyhow::Result;

use super::config::{Config, Job};

pub fn run(config: Config) -> Result<ExitCode> {
    let verbosity = config.verbosity;
    match config.job {
        Job::Info(job) => video::info(&job, verbosity),
        Job::BodyInfo { file, json } => body::info(&file, json),
        Job::BodyObj { file, out, shape, pose, decimate } => {
            body::obj(&file, &out, &shape, &pose, decimate, verbosity)
        }
        Job::Associate { observations, tracks_json, body_model } => {
            stages::associate(&observations, tracks_json.as_deref(), &body_model)
        }
        Job::Perceive { video, manifest, out, camera, config } => {
            stages::perceive(&video, &manifest, &out, camera, config, verbosity)
        }
        Job::Capture { video, manifest, out, camera, config, fit, body_model } => {
            stages::capture(&video, &manifest, &out, camera, config, *fit, &body_model, verbosity)
        }
        Job::ModelsCheck { manifest, runtime } => stages::models_check(&manifest, &runtime),
        Job::Fit { observations, out, body_model, config } => {
            stages::fit(&observations, &out, &body_model, &config, verbosity)
        }
        Job::Export { result, formats, out, body_model, no_scene, video } => {
            results::export(&result, &formats, &out, &body_model, no_scene, video.as_deref())
        }
        Job::Eval { result, gt, json, body_model } => results::eval(&result, &gt, json, &body_model),
        Job::Synth { out, config, body_model } => synthetic::synth(&out, &config, &body_model, verbosity),
        Job::Demo { out, config, body_model, device } => {
            synthetic::demo(&out, &config, &body_model, device, verbosity)
        }
        Job::BenchFit { out, config, body_model } => {
            synthetic::bench_fit(&out, &config, &body_model, verbosity)
        }
        Job::BenchSpeed { out, config, body_model } => synthetic::bench_speed(&out, &config, &body_model),
        Job::BenchAssociate { out, config, body_model } => {
            synthetic::bench_associate(&out, &config, &body_model, verbosity)
        }
    }
    .map(|()| ExitCode::SUCCESS)
}
