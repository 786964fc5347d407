//! Raw parsed flags resolved into one validated [`Config`] before any work starts: every path
//! checked, every number in range, the output directory known to be mocap's, so a job never fails
//! halfway on something the command line already said.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use mocap::body;
use mocap::synth::SynthConfig;
use mocap::video::{DecodeOptions, IntrinsicsSpec, WorkingSize};

use super::UsageError;
use super::args::*;

/// Everything a run needs, resolved and checked.
#[derive(Debug)]
pub struct Config {
    pub verbosity: Verbosity,
    pub job: Job,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Verbosity {
    Quiet,
    Normal,
    Verbose(u8),
}

#[derive(Debug)]
pub enum Job {
    Info(InfoJob),
    BodyInfo {
        file: PathBuf,
        json: bool,
    },
    Synth {
        out: PathBuf,
        config: SynthConfig,
        body_model: PathBuf,
    },
    Associate {
        observations: PathBuf,
        tracks_json: Option<PathBuf>,
        body_model: PathBuf,
    },
    Fit {
        observations: PathBuf,
        out: PathBuf,
        body_model: PathBuf,
        config: mocap::fit::FitConfig,
    },
    Perceive {
        video: PathBuf,
        manifest: PathBuf,
        out: PathBuf,
        camera: IntrinsicsSpec,
        config: mocap::perceive::PerceiveConfig,
    },
    ModelsCheck {
        manifest: PathBuf,
        runtime: mocap::perceive::RuntimeOptions,
    },
    /// `mocap VIDEO`: perceive, associate, fit.
    Capture {
        video: PathBuf,
        manifest: PathBuf,
        out: PathBuf,
        camera: IntrinsicsSpec,
        config: mocap::perceive::PerceiveConfig,
        fit: Box<mocap::fit::FitConfig>,
        body_model: PathBuf,
    },
    Eval {
        result: PathBuf,
        gt: PathBuf,
        json: bool,
        body_model: PathBuf,
    },
    Export {
        result: PathBuf,
        formats: Vec<mocap::export::Format>,
        out: PathBuf,
        body_model: PathBuf,
        no_scene: bool,
        video: Option<PathBuf>,
    },
    Demo {
        out: PathBuf,
        config: SynthConfig,
        body_model: PathBuf,
        device: mocap::gpu::DeviceChoice,
    },
    BenchFit {
        out: PathBuf,
        config: mocap::pipeline::bench::BenchConfig,
        body_model: PathBuf,
    },
    BenchSpeed {
        out: PathBuf,
        config: mocap::pipeline::speed::SpeedConfig,
        body_model: PathBuf,
    },
    BenchAssociate {
        out: PathBuf,
        config: mocap::pipeline::bench::AssociationBenchConfig,
        body_model: PathBuf,
    },
    BodyObj {
        file: PathBuf,
        out: PathBuf,
        shape: ShapeChoice,
        pose: Vec<f64>,
        decimate: Option<f64>,
    },
}

#[derive(Debug)]
pub enum ShapeChoice {
    Preset(String),
    Betas(Vec<f64>),
}

#[derive(Debug)]
pub struct InfoJob {
    pub video: PathBuf,
    pub json: bool,
    pub intrinsics: IntrinsicsSpec,
    pub verify: Option<DecodeOptions>,
}

impl Config {
    pub fn resolve(cli: Cli) -> Result<Self> {
        let verbosity = match (cli.quiet, cli.verbose) {
            (true, 0) => Verbosity::Quiet,
            (true, _) => bail!(UsageError("--quiet and --verbose contradict each other".into())),
            (false, 0) => Verbosity::Normal,
            (false, n) => Verbosity::Verbose(n),
        };
        let run = &cli.run;
        let run_flags_given = run.video.is_some()
            || run.out.is_some()
            || run.camera.focal.is_some()
            || run.camera.intrinsics.is_some()
            || run.camera_height.is_some()
            || run.robust_2d
            || run.floor_from != FloorFromArg::People;
        if cli.command.is_some() && run_flags_given {
            bail!(UsageError(
                "options given before the subcommand belong to `mocap VIDEO`; put them after the subcommand"
                    .into()
            ));
        }
        // An output directory is mocap's, or empty, unless --force: nothing of the user's is replaced.
        let force = cli.force;
        let own_output = |dir: &Path, ours: &dyn Fn(&str) -> bool| match force {
            true => Ok(()),
            false => mocap::atomic::check_output_dir(dir, ours).map_err(anyhow::Error::msg),
        };
        let synth_output = |name: &str| ["obs", "gt.json", "video.mp4"].contains(&name);
        let job = match cli.command {
            None => match cli.run.video {
                Some(video) => {
                    if !video.exists() && video.extension().is_none() && video.components().count() == 1 {
                        bail!(UsageError(format!(
                            "{:?} is neither a video file nor a subcommand (see mocap --help)",
                            video.display().to_string()
                        )));
                    }
                    require_file(&video)?;
                    let camera = resolve_camera(&cli.run.camera)?;
                    let manifest = resolve_manifest(cli.run.models.as_deref())?;
                    let out = cli.run.out.unwrap_or_else(|| video.with_extension("mocap"));
                    own_output(&out, &mocap::pipeline::is_run_output)?;
                    let config = mocap::perceive::PerceiveConfig {
                        show_progress: verbosity != Verbosity::Quiet,
                        ..Default::default()
                    };
                    let mut fit = mocap::fit::FitConfig::default();
                    fit.optimize.camera_height_m = check_camera_height(cli.run.camera_height)?;
                    fit.optimize.joints_robust_scale = robust_scale(cli.run.robust_2d);
                    fit.optimize.floor_from = cli.run.floor_from.into();
                    fit.device = cli.run.device.fit_device.into();
                    Job::Capture {
                        video,
                        manifest,
                        out,
                        camera,
                        config,
                        fit: Box::new(fit),
                        body_model: resolve_body_model(&BodyModelArg { body_model: None })?,
                    }
                }
                None => {
                    bail!(UsageError("give a video (mocap VIDEO) or a subcommand; see mocap --help".into()))
                }
            },
            Some(Command::Info(args)) => {
                require_file(&args.video)?;
                Job::Info(InfoJob {
                    intrinsics: resolve_camera(&args.camera)?,
                    verify: args.verify.then(|| resolve_decode(&args.decode)).transpose()?,
                    video: args.video,
                    json: args.json,
                })
            }
            Some(Command::Perceive(args)) => {
                require_file(&args.video)?;
                let manifest = resolve_manifest(args.models.as_deref())?;
                if !(args.working_scale > 0.0 && args.working_scale <= 1.0) {
                    bail!(UsageError(format!(
                        "--working-scale must be in (0, 1], got {}",
                        args.working_scale
                    )));
                }
                if args.max_people == 0 {
                    bail!(UsageError("--max-people must be at least 1".into()));
                }
                let config = mocap::perceive::PerceiveConfig {
                    decode: resolve_decode(&args.decode)?,
                    working_scale: args.working_scale,
                    max_people: args.max_people,
                    intrinsics: None,
                    runtime: args.runtime.options(),
                    show_progress: verbosity != Verbosity::Quiet,
                    body_model: Some(resolve_body_model(&args.body)?),
                };
                Job::Perceive {
                    video: args.video,
                    manifest,
                    out: args.out,
                    camera: resolve_camera(&args.camera)?,
                    config,
                }
            }
            Some(Command::Fit(args)) => {
                let mut config = mocap::fit::FitConfig::default();
                if args.baseline {
                    config.method = mocap::fit::Method::Baseline;
                }
                config.optimize.iterations = check_iterations(args.iterations)?;
                config.energy_log = args.log;
                config.device = args.device.fit_device.into();
                config.regressor_betas = args.regressor_betas.into();
                config.optimize.camera_height_m = check_camera_height(args.camera_height)?;
                config.optimize.joints_robust_scale = robust_scale(args.robust_2d);
                config.optimize.floor_from = args.floor_from.into();
                for term in &args.disable {
                    match config.optimize.weights.get_mut(term) {
                        Some(w) => *w = 0.0,
                        None => bail!(UsageError(format!(
                            "--disable {term:?}: the terms are {}",
                            mocap::fit::energy::names_list()
                        ))),
                    }
                }
                own_output(&args.out, &mocap::pipeline::is_run_output)?;
                Job::Fit {
                    body_model: resolve_body_model(&args.body)?,
                    observations: args.observations,
                    out: args.out,
                    config,
                }
            }
            Some(Command::Synth(args)) => {
                let size = match args.size {
                    Some(size) => size,
                    None if args.hard => mocap::synth::View::drawn_size(args.seed),
                    None => (640, 360),
                };
                let config = SynthConfig {
                    scene: args.scene,
                    frames: args.frames,
                    fps: args.fps,
                    seed: args.seed,
                    noise: args.noise,
                    video: args.video,
                    no_depth: args.no_depth,
                    outliers: args.outliers.unwrap_or(if args.hard {
                        mocap::synth::HARD_OUTLIERS
                    } else {
                        0.0
                    }),
                    hard: args.hard,
                    width: size.0,
                    height: size.1,
                    ..SynthConfig::default()
                };
                config.validate().map_err(|e| UsageError(e.to_string()))?;
                own_output(&args.out, &synth_output)?;
                Job::Synth { out: args.out, config, body_model: resolve_body_model(&args.body)? }
            }
            Some(Command::Demo(args)) => {
                let config = SynthConfig { frames: args.frames, video: true, ..SynthConfig::default() };
                config.validate().map_err(|e| UsageError(e.to_string()))?;
                let body_model = resolve_body_model(&BodyModelArg { body_model: None })?;
                own_output(&args.out, &|name| synth_output(name) || name == "baseline" || name == "full")?;
                Job::Demo { out: args.out, config, body_model, device: args.device.fit_device.into() }
            }
            Some(Command::Models { command: ModelsCommand::Check { manifest, runtime } }) => {
                require_file(&manifest)?;
                Job::ModelsCheck { manifest, runtime: runtime.options() }
            }
            Some(Command::Bench(BenchArgs { command: BenchCommand::Fit(args) })) => {
                let variants = args
                    .variants
                    .iter()
                    .map(|v| mocap::pipeline::bench::Variant::parse(v))
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(UsageError)?;
                check_bench_scenes(&args.scenes, args.frames, "fit")?;
                // A start far from any body's size (1e300) once wrote a row of NaN.
                if !(args.start_scale.is_finite() && args.start_scale > 0.0 && args.start_scale <= 10.0) {
                    bail!(UsageError(format!(
                        "--start-scale {} is not a positive number up to 10 (a size relative to the truth's)",
                        args.start_scale
                    )));
                }
                let scenes = args.scenes;
                let config = mocap::pipeline::bench::BenchConfig {
                    scenes: scenes.scenes,
                    seeds: scenes.seeds,
                    frames: args.frames,
                    iterations: check_iterations(args.iterations)?,
                    variants,
                    regressor_betas: args.regressor_betas.into(),
                    start_scale: args.start_scale,
                    device: args.device.fit_device.into(),
                    hard: scenes.hard,
                    outliers: scenes.outliers,
                    held_out: scenes.held_out,
                };
                let body_model = resolve_body_model(&BodyModelArg { body_model: None })?;
                // bench.json and a `<scene>-<seed>` directory per synthetic scene.
                own_output(&args.out, &|name: &str| name == "bench.json" || bench_scene_dir(name))?;
                Job::BenchFit { out: args.out, config, body_model }
            }
            Some(Command::Bench(BenchArgs { command: BenchCommand::Associate(args) })) => {
                check_bench_scenes(&args.scenes, args.frames, "associate")?;
                let scenes = args.scenes;
                let config = mocap::pipeline::bench::AssociationBenchConfig {
                    scenes: scenes.scenes,
                    seeds: scenes.seeds,
                    held_out: scenes.held_out,
                    frames: args.frames,
                    hard: scenes.hard,
                    outliers: scenes.outliers,
                };
                let body_model = resolve_body_model(&BodyModelArg { body_model: None })?;
                own_output(&args.out, &|name: &str| name == "association.json" || bench_scene_dir(name))?;
                Job::BenchAssociate { out: args.out, config, body_model }
            }
            Some(Command::Bench(BenchArgs { command: BenchCommand::Speed(args) })) => {
                if !mocap::synth::SCENE_NAMES.contains(&args.scene.as_str()) {
                    bail!(UsageError(format!(
                        "--scene {:?}: the scenes are {}",
                        args.scene,
                        mocap::synth::SCENE_NAMES.join(", ")
                    )));
                }
                if args.frames < 2 || args.people == 0 {
                    bail!(UsageError("mocap bench speed needs at least 2 frames and 1 person".into()));
                }
                let config = mocap::pipeline::speed::SpeedConfig {
                    scene: args.scene,
                    seed: args.seed,
                    frames: args.frames,
                    people: args.people,
                    iterations: check_iterations(args.iterations)?,
                    no_depth: args.no_depth,
                    device: args.device.fit_device.into(),
                };
                SynthConfig { scene: config.scene.clone(), frames: config.frames, ..SynthConfig::default() }
                    .validate()
                    .map_err(|e| UsageError(e.to_string()))?;
                let body_model = resolve_body_model(&BodyModelArg { body_model: None })?;
                own_output(&args.out, &|name| synth_output(name) || name == "speed.json")?;
                Job::BenchSpeed { out: args.out, config, body_model }
            }
            Some(Command::Associate(args)) => Job::Associate {
                body_model: resolve_body_model(&args.body)?,
                observations: args.observations,
                tracks_json: args.tracks_json,
            },
            Some(Command::Export(args)) => {
                require_file(&args.result)?;
                let formats = args
                    .to
                    .iter()
                    .map(|name| mocap::export::Format::parse(name))
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(UsageError)?;
                let out = match args.out {
                    Some(out) => out,
                    None => args.result.parent().map_or_else(|| PathBuf::from("."), Path::to_path_buf),
                };
                Job::Export {
                    body_model: resolve_body_model(&args.body)?,
                    result: args.result,
                    formats,
                    out,
                    no_scene: args.no_scene,
                    video: args.video,
                }
            }
            Some(Command::Eval(args)) => {
                require_file(&args.result)?;
                require_file(&args.gt)?;
                Job::Eval {
                    body_model: resolve_body_model(&args.body)?,
                    result: args.result,
                    gt: args.gt,
                    json: args.json,
                }
            }
            Some(Command::Body { command: BodyCommand::Info { file, json } }) => {
                require_file(&file)?;
                Job::BodyInfo { file, json }
            }
            Some(Command::Body {
                command: BodyCommand::Obj { file, out, preset, betas, pose, decimate },
            }) => {
                require_file(&file)?;
                let Some(pose) = body::named_pose(&pose) else {
                    bail!(UsageError(format!(
                        "unknown pose {pose:?}; the named poses are {}",
                        body::POSE_NAMES.join(", ")
                    )));
                };
                let limit = mocap::limits::MAX_ABS_BETA;
                if betas.as_ref().is_some_and(|b| b.iter().any(|x| !(x.is_finite() && x.abs() <= limit))) {
                    bail!(UsageError(format!(
                        "--betas must be numbers within ±{limit} (standard deviations)"
                    )));
                }
                let shape = match (preset, betas) {
                    (Some(name), _) => ShapeChoice::Preset(name),
                    (None, betas) => ShapeChoice::Betas(betas.unwrap_or_default()),
                };
                if decimate.is_some_and(|c| !(c.is_finite() && c > 0.0)) {
                    bail!(UsageError("--decimate must be a positive cell size in metres".into()));
                }
                Job::BodyObj { file, out, shape, pose, decimate }
            }
        };
        Ok(Self { verbosity, job })
    }
}

fn require_file(path: &Path) -> Result<()> {
    if !path.exists() {
        bail!("{}: no such file", path.display());
    }
    if !path.is_file() {
        bail!("{}: is not a file", path.display());
    }
    Ok(())
}

/// The scenes, seeds, outliers and frames of `mocap bench fit` or `mocap bench associate` (`bench`).
fn check_bench_scenes(scenes: &BenchScenesArgs, frames: usize, bench: &str) -> Result<()> {
    for scene in &scenes.scenes {
        if !mocap::synth::SCENE_NAMES.contains(&scene.as_str()) {
            bail!(UsageError(format!(
                "--scenes {scene:?}: the scenes are {}",
                mocap::synth::SCENE_NAMES.join(", ")
            )));
        }
    }
    if scenes.seeds.is_empty() || frames < 2 {
        bail!(UsageError(format!("mocap bench {bench} needs a seed and at least 2 frames")));
    }
    if let Some(seed) = scenes.held_out.iter().find(|s| scenes.seeds.contains(s)) {
        bail!(UsageError(format!(
            "--held-out {seed} is also in --seeds: a held-out seed is one not chosen on"
        )));
    }
    if let Some(share) = scenes.outliers.filter(|s| !(s.is_finite() && (0.0..=0.5).contains(s))) {
        bail!(UsageError(format!("--outliers {share} is not a share from 0 to 0.5")));
    }
    Ok(())
}

/// A bench's `<scene>-<seed>` directory of a synthetic scene.
fn bench_scene_dir(name: &str) -> bool {
    name.rsplit_once('-').is_some_and(|(scene, seed)| {
        mocap::synth::SCENE_NAMES.contains(&scene) && seed.parse::<u64>().is_ok()
    })
}

/// `--iterations`: up to `limits::MAX_ITERATIONS`.
fn check_iterations(iterations: usize) -> Result<usize> {
    let max = mocap::limits::MAX_ITERATIONS;
    if iterations > max {
        bail!(UsageError(format!("--iterations {iterations} is more than {max}")));
    }
    Ok(iterations)
}

/// E_joints' robust scale for `--robust-2d`.
fn robust_scale(robust_2d: bool) -> Option<f64> {
    robust_2d.then_some(mocap::fit::energy::joints::ROBUST_SCALE)
}

/// `--camera-height`: metres, within what a camera above a floor can be.
fn check_camera_height(height: Option<f64>) -> Result<Option<f64>> {
    match height {
        Some(h) if !(h.is_finite() && (0.1..=1000.0).contains(&h)) => {
            bail!(UsageError(format!("--camera-height {h:?} is not a camera height in metres (0.1 to 1000)")))
        }
        other => Ok(other),
    }
}

/// The built-in model manifest (the open models shipped in models/default/).
const DEFAULT_MANIFEST: &str = "models/default/manifest.toml";

/// The body model to use: `--body-model`, else `MOCAP_BODY_MODEL`, else the open model found in
/// `models/body/` of the working directory, of the repository the binary was built in (the binary
/// sits in its target/ folder) or of the source tree it was compiled from.
fn resolve_body_model(arg: &BodyModelArg) -> Result<PathBuf> {
    if let Some(path) = &arg.body_model {
        require_file(path)?;
        return Ok(path.clone());
    }
    if let Some(path) = std::env::var_os("MOCAP_BODY_MODEL") {
        let path = PathBuf::from(path);
        require_file(&path).context("MOCAP_BODY_MODEL")?;
        return Ok(path);
    }
    find_shipped("models/body/open-body.npz", "the open body model", "--body-model FILE")
}

/// `--models`, else the built-in default manifest.
fn resolve_manifest(arg: Option<&Path>) -> Result<PathBuf> {
    match arg {
        Some(path) => {
            require_file(path)?;
            Ok(path.to_owned())
        }
        None => find_shipped(DEFAULT_MANIFEST, "the default model manifest", "--models MANIFEST"),
    }
}

/// A file that ships with mocap (`relative` to the repository): in the working directory, next
/// to (or above) the binary, or in the repository this was built from.
fn find_shipped(relative: &str, what: &str, flag: &str) -> Result<PathBuf> {
    let relative = Path::new(relative);
    let mut candidates = vec![relative.to_path_buf()];
    if let Ok(exe) = std::env::current_exe() {
        candidates.extend(exe.ancestors().skip(1).take(4).map(|dir| dir.join(relative)));
    }
    candidates.push(Path::new(env!("CARGO_MANIFEST_DIR")).join(relative));
    candidates
        .into_iter()
        .find(|p| p.is_file())
        .ok_or_else(|| anyhow::anyhow!("{what} ({}) was not found; pass {flag}", relative.display()))
}

fn resolve_camera(args: &CameraArgs) -> Result<IntrinsicsSpec> {
    Ok(match (args.focal, args.intrinsics) {
        (Some(f), _) => IntrinsicsSpec::Focal(f),
        (None, Some(k)) => IntrinsicsSpec::Full(k),
        (None, None) => IntrinsicsSpec::Default,
    })
}

fn resolve_decode(args: &DecodeArgs) -> Result<DecodeOptions> {
    let options = DecodeOptions {
        range: args.frames.unwrap_or_default(),
        stride: args.stride as usize,
        size: match (args.scale, args.size) {
            (Some(s), _) => WorkingSize::Scale(s),
            (None, Some((w, h))) => WorkingSize::Exact(w, h),
            (None, None) => WorkingSize::Original,
        },
        ignore_rotation: args.no_autorotate,
    };
    options.validate().map_err(|e| UsageError(e.to_string()))?;
    Ok(options)
}
