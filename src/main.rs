//! The `mocap` command line. Flags are parsed by clap, resolved into one validated [`Config`]
//! before any work starts, and each job maps its typed library errors to one message and an exit
//! code: 0 success, 1 failure (bad input, I/O), 2 usage error or a stage that has not landed yet.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use mocap::body::{self, BodyModel, BodyParams, JointSet, Vertices};
use mocap::synth::{self, SynthConfig, SynthSummary};
use mocap::video::{
    self, DecodeOptions, Decoder, FrameCountSource, FrameRange, Intrinsics, IntrinsicsSource, IntrinsicsSpec,
    StreamKind, VideoInfo, WorkingSize,
};

/// 3D motion capture of several people from one ordinary video.
///
/// `mocap VIDEO` runs every stage; the subcommands run one stage each.
#[derive(Debug, Parser)]
#[command(name = "mocap", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,

    #[command(flatten)]
    run: RunArgs,

    /// Print only errors (no progress bars, no summaries).
    #[arg(long, short, global = true)]
    quiet: bool,

    /// More detail on stderr: -v info, -vv debug, -vvv also FFmpeg's own warnings.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,

    /// Write into an output directory even when it holds files mocap did not write.
    #[arg(long, global = true)]
    force: bool,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Show a video's streams, size, frame rate, frame count, rotation and assumed intrinsics.
    Info(InfoArgs),
    /// Run the perception models on a video and write the observation cache.
    Perceive(PerceiveArgs),
    /// Solve for people and scene from an observation cache.
    Fit(FitArgs),
    /// Make a synthetic scene with ground truth (observations, optionally a video).
    Synth(SynthArgs),
    /// Run the whole pipeline on a built-in synthetic scene (no downloads needed).
    Demo(DemoArgs),
    /// Check model files against a manifest.
    Models {
        #[command(subcommand)]
        command: ModelsCommand,
    },
    /// Reproducible comparisons on synthetic scenes: baseline, full method and ablations.
    Bench(BenchArgs),
    /// Track the people of an observation cache and print the association summary.
    Associate(AssociateArgs),
    /// Score a result against a synthetic scene's ground truth (gt.json).
    Eval(EvalArgs),
    /// Export a result as files other tools open (capture.npz for Python; glTF, BVH, the overlay
    /// video and the top view are still to come).
    Export(ExportArgs),
    /// Inspect a body model file, or export a posed body.
    Body {
        #[command(subcommand)]
        command: BodyCommand,
    },
}

#[derive(Debug, Args)]
struct AssociateArgs {
    /// The observation cache directory.
    observations: PathBuf,
    /// Also write the tracks for debugging.
    #[arg(long, value_name = "FILE")]
    tracks_json: Option<PathBuf>,
    #[command(flatten)]
    body: BodyModelArg,
}

#[derive(Debug, Args)]
struct ExportArgs {
    /// The result.json written by `mocap fit` or `mocap VIDEO`.
    result: PathBuf,
    /// Formats to write, comma-separated: glb, bvh, npz, topview, overlay (overlay needs --video).
    #[arg(long, value_delimiter = ',', default_value = "glb,bvh,npz,topview")]
    to: Vec<String>,
    /// The video the result was made from (for the overlay).
    #[arg(long)]
    video: Option<PathBuf>,
    /// Leave the scene's points (scene.ply beside the result) out of motion.glb.
    #[arg(long)]
    no_scene: bool,
    /// The directory to write into (default: the result's own directory).
    #[arg(long, short)]
    out: Option<PathBuf>,
    #[command(flatten)]
    body: BodyModelArg,
}

#[derive(Debug, Args)]
struct EvalArgs {
    /// The result.json written by `mocap fit`.
    result: PathBuf,
    /// The truth written by `mocap synth`.
    #[arg(long)]
    gt: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    body: BodyModelArg,
}

#[derive(Debug, Subcommand)]
enum BodyCommand {
    /// Validate a body model file and print its sizes, shape space and presets.
    Info {
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write a posed body as a Wavefront OBJ (in the model's frame: y up, facing +z).
    Obj {
        file: PathBuf,
        #[arg(long, short)]
        out: PathBuf,
        /// A shape preset stored in the model (see `mocap body info`).
        #[arg(long, conflicts_with = "betas")]
        preset: Option<String>,
        /// Shape coefficients, comma-separated (missing ones are 0).
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        betas: Option<Vec<f64>>,
        /// A named pose: tpose, apose, walk, sit, arms_up.
        #[arg(long, default_value = "tpose")]
        pose: String,
        /// Write the coarse render mesh the fit draws instead, with clustering cells of this side
        /// in metres (the fit's default is 0.045).
        #[arg(long, value_name = "CELL_M")]
        decimate: Option<f64>,
    },
}

#[derive(Debug, Args)]
struct RunArgs {
    /// The video to capture (all stages).
    video: Option<PathBuf>,
    /// The model manifest for perception (see models/*.toml); default: the open models in
    /// models/default/.
    #[arg(long, short)]
    models: Option<PathBuf>,
    /// Where to write the results (default: the video's name with .mocap).
    #[arg(long, short)]
    out: Option<PathBuf>,
    #[command(flatten)]
    camera: CameraArgs,
    /// The camera's height above the floor in metres, when you know it (without a depth model
    /// it sets the scene's scale instead of the adults' average stature).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    camera_height: Option<f64>,
}

#[derive(Debug, Args)]
struct CameraArgs {
    /// Focal length in pixels of the original video (square pixels, centred principal point).
    #[arg(long, value_name = "PIXELS", conflicts_with = "intrinsics", value_parser = parse_focal)]
    focal: Option<f64>,
    /// Full intrinsics in pixels of the original video.
    #[arg(long, value_name = "FX,FY,CX,CY")]
    intrinsics: Option<Intrinsics>,
}

#[derive(Debug, Args)]
struct DecodeArgs {
    /// Frames to read, START:END (0-based, END exclusive; either may be left out).
    #[arg(long, value_name = "START:END")]
    frames: Option<FrameRange>,
    /// Read every N-th frame of the range.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    stride: u32,
    /// Working size as a fraction of the video's (e.g. 0.125).
    #[arg(long, value_name = "FRACTION", conflicts_with = "size")]
    scale: Option<f64>,
    /// Working size in pixels.
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    size: Option<(u32, u32)>,
    /// Deliver frames as stored, ignoring the file's display rotation.
    #[arg(long)]
    no_autorotate: bool,
}

#[derive(Debug, Args)]
struct InfoArgs {
    video: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Decode the selected frames and report how many decode cleanly (and how fast).
    #[arg(long)]
    verify: bool,
    #[command(flatten)]
    camera: CameraArgs,
    #[command(flatten)]
    decode: DecodeArgs,
}

#[derive(Debug, Args)]
struct PerceiveArgs {
    video: PathBuf,
    /// The model manifest (TOML; see models/*.toml); default: the open models in models/default/.
    #[arg(long, short)]
    models: Option<PathBuf>,
    /// The observation cache directory to write.
    #[arg(long, short)]
    out: PathBuf,
    /// Depth and mask grids as a fraction of the video size.
    #[arg(long, default_value_t = 0.125)]
    working_scale: f64,
    /// At most this many people per frame and model.
    #[arg(long, default_value_t = 16)]
    max_people: usize,
    #[command(flatten)]
    decode: DecodeArgs,
    #[command(flatten)]
    camera: CameraArgs,
    #[command(flatten)]
    runtime: RuntimeArgs,
    #[command(flatten)]
    body: BodyModelArg,
}

#[derive(Debug, Args)]
struct RuntimeArgs {
    /// The ONNX Runtime library (file or folder); else MOCAP_ORT_LIB, ORT_DYLIB_PATH, .local/onnxruntime.
    #[arg(long, value_name = "PATH")]
    ort_lib: Option<PathBuf>,
    /// Where the models run; gpu uses CUDA when the library has it, else falls back with a warning.
    #[arg(long, value_enum, default_value = "cpu")]
    device: DeviceArg,
    /// ONNX Runtime intra-op threads (default: the cores shared among the models), 1 to 256.
    #[arg(long, value_name = "N", value_parser = parse_threads)]
    threads: Option<usize>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum RegressorBetasArg {
    Auto,
    Use,
    Ignore,
}

impl From<RegressorBetasArg> for mocap::fit::RegressorBetas {
    fn from(arg: RegressorBetasArg) -> Self {
        match arg {
            RegressorBetasArg::Auto => Self::Auto,
            RegressorBetasArg::Use => Self::Use,
            RegressorBetasArg::Ignore => Self::Ignore,
        }
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum DeviceArg {
    Cpu,
    Gpu,
}

impl RuntimeArgs {
    fn options(&self) -> mocap::perceive::RuntimeOptions {
        mocap::perceive::RuntimeOptions {
            ort_lib: self.ort_lib.clone(),
            device: match self.device {
                DeviceArg::Cpu => mocap::perceive::Device::Cpu,
                DeviceArg::Gpu => mocap::perceive::Device::Gpu,
            },
            intra_threads: self.threads,
        }
    }
}

#[derive(Debug, Args)]
struct FitArgs {
    /// The observation cache directory.
    observations: PathBuf,
    /// Where to write result.json.
    #[arg(long, short)]
    out: PathBuf,
    /// The paper's baseline "ROMP + 2D fitting": regressor pose and shape, unit scale, only
    /// translations fitted to the 2D joints.
    #[arg(long)]
    baseline: bool,
    /// Iterations of the full method.
    #[arg(long, default_value_t = 250)]
    iterations: usize,
    /// Write each energy term's value per iteration to this CSV file.
    #[arg(long, value_name = "FILE.csv")]
    log: Option<PathBuf>,
    /// Switch energy terms off (ablations): joints, depth, silhouette, smpl, scale, speed, contact,
    /// slip, temporal, range.
    #[arg(long, value_delimiter = ',', value_name = "TERM[,TERM]")]
    disable: Vec<String>,
    /// Start from the regressor's shape (use), from the body model's mean shape with a N(0, I)
    /// prior (ignore: for a regressor whose shape space is not the body model's), or decide by
    /// the model and the cache's regressor id (auto).
    #[arg(long, value_enum, default_value = "auto")]
    regressor_betas: RegressorBetasArg,
    /// Without depth: the camera's height above the floor in metres, when you know it (it then
    /// sets the scene's scale instead of the adults' average stature).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    camera_height: Option<f64>,
    #[command(flatten)]
    body: BodyModelArg,
}

#[derive(Debug, Args)]
struct SynthArgs {
    /// The directory to write (obs/, gt.json, video.mp4).
    #[arg(long, short)]
    out: PathBuf,
    /// family (two adults and a child), crowd (five people of all sizes), static (standing people).
    #[arg(long, default_value = "family")]
    scene: String,
    #[arg(long, default_value_t = 150)]
    frames: usize,
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Observation noise: 0 = exact, 1 = realistic.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    noise: f64,
    /// Also write a flat-shaded video of the scene.
    #[arg(long)]
    video: bool,
    /// Write no disparity: the cache of a user without a depth model.
    #[arg(long)]
    no_depth: bool,
    /// Video size in pixels.
    #[arg(long, value_name = "WxH", default_value = "640x360", value_parser = parse_size)]
    size: (u32, u32),
    #[command(flatten)]
    body: BodyModelArg,
}

#[derive(Debug, Args)]
struct BodyModelArg {
    /// The body model (.npz, SMPL layout); default: the open body model shipped in models/body/.
    #[arg(long, value_name = "MODEL.npz")]
    body_model: Option<PathBuf>,
}

#[derive(Debug, Args)]
struct DemoArgs {
    /// Where to write the demo's files.
    #[arg(long, short, default_value = "mocap-demo")]
    out: PathBuf,
    #[arg(long, default_value_t = 90)]
    frames: usize,
}

#[derive(Debug, Subcommand)]
enum ModelsCommand {
    /// Load every model of a manifest and check its inputs and outputs.
    Check {
        manifest: PathBuf,
        #[command(flatten)]
        runtime: RuntimeArgs,
    },
}

#[derive(Debug, Args)]
struct BenchArgs {
    #[command(subcommand)]
    command: BenchCommand,
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// Fit synthetic scenes with several methods and seeds; print the metrics as a Markdown table.
    Fit(BenchFitArgs),
}

#[derive(Debug, Args)]
struct BenchFitArgs {
    /// Where the scenes and a bench.json of every row are written.
    #[arg(long, short, default_value = "mocap-bench")]
    out: PathBuf,
    /// Synthetic scenes (family, crowd, static).
    #[arg(long, value_delimiter = ',', default_value = "family,crowd,static")]
    scenes: Vec<String>,
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    seeds: Vec<u64>,
    #[arg(long, default_value_t = 60)]
    frames: usize,
    #[arg(long, default_value_t = 250)]
    iterations: usize,
    /// baseline, full, no-depth-model (the full method on the cache without its depth, as a
    /// user without a depth model has it), or no-TERM[+TERM] for the full method without those
    /// terms.
    #[arg(long, value_delimiter = ',', default_value = "baseline,full,no-depth,no-scale,no-depth-model")]
    variants: Vec<String>,
    /// As `mocap fit --regressor-betas`, for every fit.
    #[arg(long, value_enum, default_value = "auto")]
    regressor_betas: RegressorBetasArg,
    /// Start the full method with everyone this many times their baseline size and distance
    /// (the same picture, the wrong metric scale): how each variant recovers from it.
    #[arg(long, default_value_t = 1.0)]
    start_scale: f64,
}

fn parse_threads(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if (1..=mocap::limits::MAX_THREADS).contains(&n) => Ok(n),
        _ => Err(format!("expected a number of threads from 1 to {}, got {s:?}", mocap::limits::MAX_THREADS)),
    }
}

fn parse_focal(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(f) if f.is_finite() && f > 0.0 && f <= mocap::video::Intrinsics::MAX_PIXELS => Ok(f),
        _ => Err(format!(
            "expected a positive number of pixels up to {:e}, got {s:?}",
            mocap::video::Intrinsics::MAX_PIXELS
        )),
    }
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let parsed = s.split_once(['x', 'X']).and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)));
    match parsed {
        Some((w, h)) if w > 0 && h > 0 => Ok((w, h)),
        _ => Err(format!("expected WIDTHxHEIGHT in pixels, e.g. 480x270, got {s:?}")),
    }
}

/// Everything a run needs, resolved and checked.
#[derive(Debug)]
struct Config {
    verbosity: Verbosity,
    job: Job,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Verbosity {
    Quiet,
    Normal,
    Verbose(u8),
}

#[derive(Debug)]
enum Job {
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
    },
    BenchFit {
        out: PathBuf,
        config: mocap::eval::bench::BenchConfig,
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
enum ShapeChoice {
    Preset(String),
    Betas(Vec<f64>),
}

#[derive(Debug)]
struct InfoJob {
    video: PathBuf,
    json: bool,
    intrinsics: IntrinsicsSpec,
    verify: Option<DecodeOptions>,
}

impl Config {
    fn resolve(cli: Cli) -> Result<Self> {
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
            || run.camera_height.is_some();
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
                config.optimize.iterations = args.iterations;
                config.energy_log = args.log;
                config.regressor_betas = args.regressor_betas.into();
                config.optimize.camera_height_m = check_camera_height(args.camera_height)?;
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
                let config = SynthConfig {
                    scene: args.scene,
                    frames: args.frames,
                    fps: args.fps,
                    seed: args.seed,
                    noise: args.noise,
                    video: args.video,
                    no_depth: args.no_depth,
                    width: args.size.0,
                    height: args.size.1,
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
                Job::Demo { out: args.out, config, body_model }
            }
            Some(Command::Models { command: ModelsCommand::Check { manifest, runtime } }) => {
                require_file(&manifest)?;
                Job::ModelsCheck { manifest, runtime: runtime.options() }
            }
            Some(Command::Bench(BenchArgs { command: BenchCommand::Fit(args) })) => {
                let variants = args
                    .variants
                    .iter()
                    .map(|v| mocap::eval::bench::Variant::parse(v))
                    .collect::<Result<Vec<_>, _>>()
                    .map_err(UsageError)?;
                for scene in &args.scenes {
                    if !mocap::synth::SCENE_NAMES.contains(&scene.as_str()) {
                        bail!(UsageError(format!(
                            "--scenes {scene:?}: the scenes are {}",
                            mocap::synth::SCENE_NAMES.join(", ")
                        )));
                    }
                }
                if args.seeds.is_empty() || args.frames < 2 {
                    bail!(UsageError("mocap bench fit needs a seed and at least 2 frames".into()));
                }
                // A start far from any body's size (1e300) once wrote a row of NaN.
                if !(args.start_scale.is_finite() && args.start_scale > 0.0 && args.start_scale <= 10.0) {
                    bail!(UsageError(format!(
                        "--start-scale {} is not a positive number up to 10 (a size relative to the truth's)",
                        args.start_scale
                    )));
                }
                let config = mocap::eval::bench::BenchConfig {
                    scenes: args.scenes,
                    seeds: args.seeds,
                    frames: args.frames,
                    iterations: args.iterations,
                    variants,
                    regressor_betas: args.regressor_betas.into(),
                    start_scale: args.start_scale,
                };
                let body_model = resolve_body_model(&BodyModelArg { body_model: None })?;
                // bench.json and a `<scene>-<seed>` directory per synthetic scene.
                let bench_output = |name: &str| {
                    name == "bench.json"
                        || name.rsplit_once('-').is_some_and(|(scene, seed)| {
                            mocap::synth::SCENE_NAMES.contains(&scene) && seed.parse::<u64>().is_ok()
                        })
                };
                own_output(&args.out, &bench_output)?;
                Job::BenchFit { out: args.out, config, body_model }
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
                if betas.as_ref().is_some_and(|b| b.iter().any(|x| !x.is_finite())) {
                    bail!(UsageError("--betas must be finite numbers".into()));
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

/// The body model to use: `--body-model`, else `MOCAP_BODY_MODEL`, else the open model found in
/// `models/body/` of the working directory, of the repository the binary was built in (the binary
/// sits in its target/ folder) or of the source tree it was compiled from.
/// `--camera-height`: metres, within what a camera above a floor can be.
fn check_camera_height(height: Option<f64>) -> Result<Option<f64>> {
    match height {
        Some(h) if !(h.is_finite() && (0.1..=1000.0).contains(&h)) => {
            bail!(UsageError(format!("--camera-height {h} is not a camera height in metres (0.1 to 1000)")))
        }
        other => Ok(other),
    }
}

/// The built-in model manifest (the open models shipped in models/default/).
const DEFAULT_MANIFEST: &str = "models/default/manifest.toml";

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

/// An error in what the user asked for, reported with exit code 2 like clap's own.
#[derive(Debug)]
struct UsageError(String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version go to stdout with 0; usage errors to stderr with 2.
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    init_logging(cli.quiet, cli.verbose);
    remove_temporaries_when_stopped();
    match Config::resolve(cli).and_then(run) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("mocap: error: {e:#}");
            ExitCode::from(if e.is::<UsageError>() { 2 } else { 1 })
        }
    }
}

/// On SIGINT or SIGTERM: the run's temporaries (a partial cache, a staging directory, a partial
/// file) are removed and mocap exits 128 + the signal, as a shell reports a process it stopped.
/// Earlier outputs are untouched: nothing is published until it is whole.
fn remove_temporaries_when_stopped() {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM]) else {
        return; // without the handler a stop leaves temporaries the next run removes
    };
    std::thread::spawn(move || {
        if let Some(signal) = signals.forever().next() {
            mocap::atomic::remove_registered_temporaries();
            eprintln!("mocap: stopped by signal {signal}; this run's temporary files are removed");
            std::process::exit(128 + signal);
        }
    });
}

fn init_logging(quiet: bool, verbose: u8) {
    let level = match (quiet, verbose) {
        (true, _) => log::LevelFilter::Error,
        (false, 0) => log::LevelFilter::Warn,
        (false, 1) => log::LevelFilter::Info,
        (false, 2) => log::LevelFilter::Debug,
        (false, _) => log::LevelFilter::Trace,
    };
    env_logger::Builder::new()
        .filter_level(level)
        .format(|out, record| {
            writeln!(out, "mocap: {}: {}", record.level().as_str().to_lowercase(), record.args())
        })
        .init();
    video::set_ffmpeg_log_verbose(verbose >= 3);
}

fn run(config: Config) -> Result<ExitCode> {
    let verbosity = config.verbosity;
    match config.job {
        Job::Info(job) => info(&job, verbosity).map(|()| ExitCode::SUCCESS),
        Job::BodyInfo { file, json } => body_info(&file, json).map(|()| ExitCode::SUCCESS),
        Job::Associate { observations, tracks_json, body_model } => {
            let model = BodyModel::load(&body_model)?;
            let obs = mocap::observe::read_cache(&observations)?;
            let started = Instant::now();
            let tracks = mocap::associate::associate(
                &obs,
                &model,
                &mocap::associate::AssociateConfig::for_cache(&obs.meta),
            )?;
            println!("{} ({:.2} s)", tracks.summary(), started.elapsed().as_secs_f64());
            if let Some(path) = tracks_json {
                tracks.write_json(&path)?;
            }
            Ok(ExitCode::SUCCESS)
        }
        Job::Perceive { video, manifest, out, camera, mut config } => {
            let manifest = mocap::perceive::Manifest::load(&manifest)?;
            if camera != IntrinsicsSpec::Default {
                let info = video::probe(&video)?;
                config.intrinsics = Some(camera.resolve(info.width, info.height).0);
            }
            let summary = mocap::perceive::perceive(&video, &manifest, &out, &config)?;
            if verbosity != Verbosity::Quiet {
                eprintln!("{summary}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Job::Capture { video, manifest, out, camera, mut config, fit, body_model } => {
            let manifest = mocap::perceive::Manifest::load(&manifest)?;
            if camera != IntrinsicsSpec::Default {
                let info = video::probe(&video)?;
                config.intrinsics = Some(camera.resolve(info.width, info.height).0);
            }
            config.body_model = Some(body_model.clone());
            let bar = fit_progress_bar(&fit, verbosity);
            let report = |i: usize, _: &[(&'static str, f64)]| bar.set_position(i as u64 + 1);
            let capture =
                mocap::pipeline::CaptureConfig { perceive: config, fit: *fit, force_perceive: false };
            let done =
                mocap::pipeline::capture(&video, &manifest, &body_model, &out, &capture, Some(&report))?;
            bar.finish_and_clear();
            if verbosity != Verbosity::Quiet {
                if let Some(summary) = &done.perceived {
                    eprintln!("{summary}");
                }
                if let Some(tracks) = &done.tracks {
                    eprintln!("mocap: {}", tracks.summary());
                }
                eprintln!("{done}");
            }
            println!("wrote {} ({} people)", display_paths(&done.written), done.people.len());
            Ok(ExitCode::SUCCESS)
        }
        Job::ModelsCheck { manifest, runtime } => {
            let manifest = mocap::perceive::Manifest::load(&manifest)?;
            let reports = mocap::perceive::check_models(&manifest, &runtime)?;
            for report in &reports {
                println!("{report}");
            }
            let failed = reports.iter().filter(|r| !r.ok).count();
            if failed > 0 {
                bail!("{failed} of {} model(s) do not fit the manifest", reports.len());
            }
            Ok(ExitCode::SUCCESS)
        }
        Job::Fit { observations, out, body_model, config } => {
            let model = BodyModel::load(&body_model)?;
            let obs = mocap::observe::read_cache(&observations)?;
            mocap::fit::check_outputs(&out, &config)?;
            let started = Instant::now();
            let tracks = mocap::associate::associate(
                &obs,
                &model,
                &mocap::associate::AssociateConfig::for_cache(&obs.meta),
            )?;
            let bar = fit_progress_bar(&config, verbosity);
            let report = |i: usize, terms: &[(&'static str, f64)]| {
                bar.set_position(i as u64 + 1);
                let text: Vec<String> = terms.iter().map(|(n, v)| format!("{n} {v:.3e}")).collect();
                bar.set_message(text.join("  "));
            };
            let mut fitted = mocap::fit::fit_with_progress(&obs, &tracks, &model, &config, Some(&report))?;
            bar.finish_and_clear();
            fitted
                .result
                .timings
                .insert("total_s".into(), serde_json::json!(started.elapsed().as_secs_f64()));
            let paths = mocap::pipeline::write_run(&out, &fitted, &model, None)?;
            let result = &fitted.result;
            if verbosity != Verbosity::Quiet {
                eprintln!(
                    "mocap: {}; {} fit of {} people in {:.2} s; wrote {}",
                    tracks.summary(),
                    if config.method == mocap::fit::Method::Baseline { "baseline" } else { "full" },
                    result.people.len(),
                    started.elapsed().as_secs_f64(),
                    display_paths(&paths)
                );
                match fitted.camera_pose() {
                    Some(pose) => eprintln!("mocap: floor: {pose}"),
                    None => eprintln!("mocap: floor: not found"),
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Job::Export { result, formats, out, body_model, no_scene, video } => {
            let model = BodyModel::load(&body_model)?;
            let scene_path = result.with_file_name("scene.ply");
            let result = mocap::export::CaptureResult::read(&result)?;
            // motion.glb carries the scene beside the result unless told not to.
            let scene =
                match no_scene || !formats.contains(&mocap::export::Format::Glb) || !scene_path.is_file() {
                    true => None,
                    false => Some(mocap::export::ply::read_ply(&scene_path)?),
                };
            let sources = mocap::export::ExportSources { scene: scene.as_ref(), video: video.as_deref() };
            let written = mocap::export::write_exports(&result, &model, &formats, &sources, &out)?;
            println!("wrote {}", display_paths(&written));
            Ok(ExitCode::SUCCESS)
        }
        Job::Eval { result, gt, json, body_model } => {
            let model = BodyModel::load(&body_model)?;
            let result = mocap::export::CaptureResult::read(&result)?;
            let truth = synth::Truth::read(&gt)?;
            // A result of another scene or length would be scored against frames it never saw.
            let last = result.people.iter().filter_map(|p| p.frames.last()).max();
            if let Some(&last) = last.filter(|&&t| t >= truth.frames.len()) {
                bail!(
                    "{}: the result has frame {last}, the truth {} only {} frames: not this scene's result",
                    gt.display(),
                    truth.scene,
                    truth.frames.len()
                );
            }
            let metrics = mocap::eval::evaluate(&result, &truth, &model);
            if json {
                println!("{}", serde_json::to_string_pretty(&metrics)?);
            } else {
                print!("{metrics}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Job::Synth { out, config, body_model } => {
            synth(&out, &config, &body_model, verbosity).map(|_| ExitCode::SUCCESS)
        }
        Job::Demo { out, config, body_model } => {
            demo(&out, &config, &body_model, verbosity).map(|()| ExitCode::SUCCESS)
        }
        Job::BenchFit { out, config, body_model } => {
            bench_fit(&out, &config, &body_model, verbosity).map(|()| ExitCode::SUCCESS)
        }
        Job::BodyObj { file, out, shape, pose, decimate } => {
            body_obj(&file, &out, &shape, &pose, decimate, verbosity).map(|()| ExitCode::SUCCESS)
        }
    }
}

fn info(job: &InfoJob, verbosity: Verbosity) -> Result<()> {
    let info = video::probe(&job.video)?;
    let (intrinsics, source) = job.intrinsics.resolve(info.width, info.height);
    let mut verified = job.verify.map(|options| verify(&job.video, &info, options, verbosity));

    let mut out = std::io::stdout().lock();
    if job.json {
        let mut value = serde_json::to_value(&info).context("serialising the video info")?;
        value["intrinsics"] = serde_json::to_value(intrinsics)?;
        value["intrinsics_source"] = serde_json::to_value(source)?;
        if let Some(report) = &verified {
            value["verify"] = serde_json::json!({
                "decoded_frames": report.frames,
                "first_frame": report.first,
                "last_frame": report.last,
                "size": report.size,
                "seconds": report.seconds,
                "error": report.error.as_ref().map(|e| e.to_string()),
            });
        }
        writeln!(out, "{}", serde_json::to_string_pretty(&value)?)?;
    } else {
        write_info_text(&mut out, &info, &intrinsics, source)?;
        if let Some(report) = &verified {
            writeln!(out, "{:<11}{}", "verified", report.summary())?;
        }
    }
    out.flush()?;
    match verified.as_mut().and_then(|report| report.error.take()) {
        Some(error) => Err(error.into()),
        // A verification that decoded nothing verified nothing (a range past the end, say).
        None if verified.as_ref().is_some_and(|r| r.frames == 0) => Err(anyhow::anyhow!(
            "{}: no frame was decoded (the video has {} frames; the range or stride selects none of them)",
            job.video.display(),
            info.frame_count
        )),
        None => Ok(()),
    }
}

fn write_info_text(
    out: &mut impl Write,
    info: &VideoInfo,
    intrinsics: &Intrinsics,
    source: IntrinsicsSource,
) -> std::io::Result<()> {
    let row = |out: &mut dyn Write, key: &str, value: String| writeln!(out, "{key:<11}{value}");
    row(out, "video", info.path.display().to_string())?;
    row(out, "container", format!("{}, {} stream(s)", info.container, info.streams.len()))?;
    for s in &info.streams {
        let detail = match s.kind {
            StreamKind::Video => s.size.map(|(w, h)| format!(" {w}x{h}")).unwrap_or_default(),
            StreamKind::Audio => {
                format!(" {} Hz, {} channel(s)", s.sample_rate.unwrap_or(0), s.channels.unwrap_or(0))
            }
            _ => String::new(),
        };
        let used = if s.index == info.video_stream { "  <- used" } else { "" };
        let kind = format!("{:?}", s.kind).to_lowercase();
        row(out, &format!("  #{}", s.index), format!("{kind} {}{detail}{used}", s.codec))?;
    }
    row(out, "codec", format!("{} ({})", info.codec, info.pixel_format))?;
    let rotated = if info.rotation_deg == 0 {
        String::new()
    } else {
        format!(" (stored {}x{})", info.coded_width, info.coded_height)
    };
    row(out, "size", format!("{}x{}{rotated}", info.width, info.height))?;
    row(
        out,
        "rotation",
        match info.rotation_deg {
            0 => "none".to_owned(),
            r => format!("{r}° counter-clockwise (applied to every frame)"),
        },
    )?;
    row(out, "fps", format!("{:.3}", info.fps))?;
    let counted = match info.frame_count_source {
        FrameCountSource::Container => "from the container",
        FrameCountSource::Counted => "counted: the container keeps no count",
    };
    row(out, "frames", format!("{} ({counted})", info.frame_count))?;
    row(out, "duration", format!("{:.3} s", info.duration_s))?;
    row(out, "time base", format!("{}/{}", info.time_base.0, info.time_base.1))?;
    let (hfov, vfov) = intrinsics.fov_deg(info.width, info.height);
    let from = match source {
        IntrinsicsSource::DefaultFov => "assumed: 60° over the shorter side",
        IntrinsicsSource::User => "given",
    };
    row(out, "intrinsics", format!("{intrinsics} ({from}; field of view {hfov:.1}° x {vfov:.1}°)"))
}

struct VerifyReport {
    /// Frames decoded cleanly.
    frames: usize,
    first: Option<usize>,
    last: Option<usize>,
    size: (u32, u32),
    seconds: f64,
    /// What stopped decoding early, if anything.
    error: Option<video::VideoError>,
}

impl VerifyReport {
    fn summary(&self) -> String {
        let rate = if self.seconds > 0.0 { self.frames as f64 / self.seconds } else { 0.0 };
        let range = match (self.first, self.last) {
            (Some(a), Some(b)) => format!(", frames {a}..={b}"),
            _ => String::new(),
        };
        format!(
            "decoded {} frame(s) at {}x{}{range} in {:.2} s ({rate:.0} fps)",
            self.frames, self.size.0, self.size.1, self.seconds
        )
    }
}

/// Decodes the selected frames with a progress bar; on failure the report says how far it got.
fn verify(path: &Path, info: &VideoInfo, options: DecodeOptions, verbosity: Verbosity) -> VerifyReport {
    let started = Instant::now();
    let mut report =
        VerifyReport { frames: 0, first: None, last: None, size: (0, 0), seconds: 0.0, error: None };
    let decoder = match Decoder::open(path, options) {
        Ok(d) => d,
        Err(e) => {
            report.error = Some(e);
            return report;
        }
    };
    report.size = decoder.output_size();
    let bar = progress_bar(expected_selected(info.frame_count, &options), verbosity);
    for frame in decoder {
        match frame {
            Ok(frame) => {
                report.frames += 1;
                report.first.get_or_insert(frame.index);
                report.last = Some(frame.index);
                bar.inc(1);
            }
            Err(e) => {
                report.error = Some(e);
                break;
            }
        }
    }
    bar.finish_and_clear();
    report.seconds = started.elapsed().as_secs_f64();
    report
}

fn expected_selected(frame_count: u64, options: &DecodeOptions) -> u64 {
    let end = options.range.end.map_or(frame_count, |e| (e as u64).min(frame_count));
    let start = options.range.start as u64;
    if end <= start { 0 } else { (end - start).div_ceil(options.stride as u64) }
}

/// Iterations of the full method, with the current energies.
fn fit_progress_bar(config: &mocap::fit::FitConfig, verbosity: Verbosity) -> ProgressBar {
    if config.method != mocap::fit::Method::Full
        || verbosity == Verbosity::Quiet
        || !std::io::stderr().is_terminal()
    {
        return ProgressBar::hidden();
    }
    let bar =
        ProgressBar::with_draw_target(Some(config.optimize.iterations as u64), ProgressDrawTarget::stderr());
    if let Ok(style) = ProgressStyle::with_template("fitting [{bar:30}] {pos}/{len} it, eta {eta}  {msg}") {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

fn progress_bar(len: u64, verbosity: Verbosity) -> ProgressBar {
    if verbosity == Verbosity::Quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    if let Ok(style) =
        ProgressStyle::with_template("{msg:>8} [{bar:40}] {pos}/{len} frames, {per_sec}, eta {eta}")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message("decoding");
    bar
}

fn body_info(file: &Path, json: bool) -> Result<()> {
    let model = BodyModel::load(file)?;
    let zero = vec![0.0; model.num_betas()];
    let keypoints = match (model.keypoint_regressor(), JointSet::coco17(&model)) {
        (Some(r), _) => format!("own regressor, {} keypoints (COCO-17 first)", r.num_rows()),
        (None, Ok(_)) => "COCO-17 from SMPL joints and named face vertices".to_owned(),
        (None, Err(_)) => "none: COCO-17 unavailable for this model".to_owned(),
    };
    let presets: Vec<_> = model
        .presets
        .iter()
        .map(|p| (p.name.clone(), model.height_m(&p.betas), p.height_m, p.years))
        .collect();
    let mut out = std::io::stdout().lock();
    if json {
        let value = serde_json::json!({
            "file": file,
            "name": model.name,
            "sha256": model.sha256,
            "vertices": model.num_vertices(),
            "triangles": model.faces.len(),
            "joints": body::NUM_JOINTS,
            "betas": model.num_betas(),
            "pose_correctives": model.has_pose_correctives(),
            "skinning_influences": model.skinning().nnz(),
            "keypoints": keypoints,
            "mean_shape_height_m": model.height_m(&zero),
            "presets": presets.iter().map(|(name, h, stored, years)| serde_json::json!({
                "name": name, "height_m": h, "stored_height_m": stored, "years": years,
            })).collect::<Vec<_>>(),
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&value)?)?;
        return Ok(());
    }
    let row = |out: &mut dyn Write, key: &str, value: String| writeln!(out, "{key:<12}{value}");
    row(&mut out, "model", format!("{} ({})", model.name, file.display()))?;
    row(&mut out, "sha256", model.sha256.clone())?;
    row(&mut out, "mesh", format!("{} vertices, {} triangles", model.num_vertices(), model.faces.len()))?;
    row(
        &mut out,
        "skeleton",
        format!(
            "{} joints (SMPL tree), {:.2} skinning influences per vertex",
            body::NUM_JOINTS,
            model.skinning().nnz() as f64 / model.num_vertices() as f64
        ),
    )?;
    row(&mut out, "shape", format!("{} coefficients", model.num_betas()))?;
    let correctives = if model.has_pose_correctives() { "207 pose correctives" } else { "none (plain LBS)" };
    row(&mut out, "correctives", correctives.to_owned())?;
    row(&mut out, "keypoints", keypoints)?;
    row(&mut out, "height", format!("{:.3} m (mean shape, rest pose)", model.height_m(&zero)))?;
    for (name, height, _, years) in &presets {
        let years = years.map(|y| format!(", {y:.0} y")).unwrap_or_default();
        row(&mut out, "preset", format!("{name:<14} {height:.3} m{years}"))?;
    }
    row(&mut out, "valid", "yes".to_owned())?;
    Ok(())
}

fn body_obj(
    file: &Path,
    out: &Path,
    shape: &ShapeChoice,
    pose: &[f64],
    decimate: Option<f64>,
    verbosity: Verbosity,
) -> Result<()> {
    let model = BodyModel::load(file)?;
    let betas = match shape {
        ShapeChoice::Preset(name) => match model.preset(name) {
            Some(p) => p.betas.clone(),
            None => {
                let names: Vec<_> = model.presets.iter().map(|p| p.name.as_str()).collect();
                bail!(UsageError(format!(
                    "{}: no preset {name:?}; it has {}",
                    file.display(),
                    if names.is_empty() { "none".to_owned() } else { names.join(", ") }
                )));
            }
        },
        ShapeChoice::Betas(b) if b.len() > model.num_betas() => {
            bail!(UsageError(format!("{} betas given, the model has {}", b.len(), model.num_betas())))
        }
        ShapeChoice::Betas(b) => b.clone(),
    };
    let params = BodyParams { betas: &betas, pose, scale: 1.0, transl: glam::DVec3::ZERO };
    let mesh =
        decimate.map_or_else(|| body::RenderMesh::full(&model), |cell_m| body::decimate(&model, cell_m));
    let posed = model.forward(&params, Vertices::Subset(&mesh.vertices));
    body::write_obj(out, &posed.vertices, &mesh.faces)?;
    if verbosity != Verbosity::Quiet {
        eprintln!(
            "mocap: wrote {} ({} vertices, {} triangles)",
            out.display(),
            posed.vertices.len(),
            mesh.faces.len()
        );
    }
    Ok(())
}

fn synth(out: &Path, config: &SynthConfig, body_model: &Path, verbosity: Verbosity) -> Result<SynthSummary> {
    let model = BodyModel::load(body_model)?;
    let summary = synth::synthesize(out, config, &model)?;
    if verbosity != Verbosity::Quiet {
        let people: Vec<String> = summary.people.iter().map(|(p, h)| format!("{p} {h:.2} m")).collect();
        eprintln!(
            "mocap: wrote the {:?} scene to {}: {} frames, {} people ({}){} in {:.1} s",
            config.scene,
            out.display(),
            summary.frames,
            summary.people.len(),
            people.join(", "),
            if summary.video.is_some() { ", with video.mp4" } else { "" },
            summary.seconds
        );
    }
    Ok(summary)
}

/// "DIR: a, b, c" when the files share a directory (as a run's outputs do), else the paths.
fn display_paths(paths: &[PathBuf]) -> String {
    let parent = paths.first().and_then(|p| p.parent());
    match parent.filter(|dir| paths.len() > 1 && paths.iter().all(|p| p.parent() == Some(*dir))) {
        Some(dir) => {
            let names: Vec<String> = paths
                .iter()
                .filter_map(|p| p.file_name())
                .map(|n| n.to_string_lossy().into_owned())
                .collect();
            format!("{}: {}", dir.display(), names.join(", "))
        }
        None => paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "),
    }
}

/// `mocap bench fit`: every scene × seed × variant, a row printed as each finishes, the table at
/// the end and every row's metrics in OUT/bench.json.
fn bench_fit(
    out: &Path,
    config: &mocap::eval::bench::BenchConfig,
    body_model: &Path,
    verbosity: Verbosity,
) -> Result<()> {
    let model = BodyModel::load(body_model)?;
    let rows = mocap::eval::bench::run(config, &model, out, &mut |row| {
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
    let json = out.join("bench.json");
    mocap::atomic::write(&json, serde_json::to_string_pretty(&rows)?.as_bytes())
        .with_context(|| format!("{}: cannot write", json.display()))?;
    print!("{}", mocap::eval::bench::markdown(&rows));
    Ok(())
}

/// The built-in default job: a synthetic family scene (no downloads), then every stage that has
/// landed on it.
fn demo(out: &Path, config: &SynthConfig, body_model: &Path, verbosity: Verbosity) -> Result<()> {
    let summary = synth(out, config, body_model, verbosity)?;
    let video = summary.video.as_deref().context("the demo writes a video")?;
    let info = video::probe(video)?;
    println!(
        "demo video {}: {}x{}, {:.0} fps, {} frames",
        video.display(),
        info.width,
        info.height,
        info.fps,
        info.frame_count
    );
    let obs = mocap::observe::read_cache(&out.join("obs"))?;
    let poses: usize = obs.detections.iter().map(|f| f.poses.len()).sum();
    let bodies: usize = obs.detections.iter().map(|f| f.bodies.len()).sum();
    println!(
        "observations {}: {} frames, {poses} 2D poses, {bodies} regressor bodies, depth {:?}, masks {:?}",
        out.join("obs").display(),
        obs.meta.num_frames,
        obs.depth.as_ref().map(|d| <[usize; 3]>::from(d.dim())),
        obs.masks.as_ref().map(|m| <[usize; 3]>::from(m.dim())),
    );
    println!("truth {}", out.join("gt.json").display());

    let model = BodyModel::load(body_model)?;
    let tracks =
        mocap::associate::associate(&obs, &model, &mocap::associate::AssociateConfig::for_cache(&obs.meta))?;
    println!("association: {}", tracks.summary());
    let truth = synth::Truth::read(&out.join("gt.json"))?;
    let mut rows = Vec::new();
    for (name, method) in [("baseline", mocap::fit::Method::Baseline), ("full", mocap::fit::Method::Full)] {
        let started = Instant::now();
        let config = mocap::fit::FitConfig { method, ..Default::default() };
        let fitted = mocap::fit::fit(&obs, &tracks, &model, &config)?;
        // The full fit with every export, the overlay drawn on the demo's own video.
        let paths = match method {
            mocap::fit::Method::Full => {
                mocap::pipeline::write_run(&out.join(name), &fitted, &model, Some(video))?
            }
            mocap::fit::Method::Baseline => mocap::fit::write_outputs(&out.join(name), &fitted)?,
        };
        println!(
            "{name} fit written to {} in {:.1} s",
            display_paths(&paths),
            started.elapsed().as_secs_f64()
        );
        rows.push((name, mocap::eval::evaluate(&fitted.result, &truth, &model)));
    }
    println!("\n{:<30}{:>11}{:>11}", "against the truth", "baseline", "full");
    let line = |label: &str, f: &dyn Fn(&mocap::eval::Metrics) -> f64| {
        println!("{label:<30}{:>11.1}{:>11.1}", f(&rows[0].1), f(&rows[1].1));
    };
    line("MRPE (mm)", &|m| m.mrpe_mm);
    line("MPJPE rel. (mm)", &|m| m.mpjpe_rel_mm);
    line("PCK rel. @150 (%)", &|m| 100.0 * m.pck_rel_150);
    line("root recall @25 (%)", &|m| 100.0 * m.root_recall_25);
    line("root AP @25 (%)", &|m| 100.0 * m.root_ap_25);
    line("e_smooth (mm)", &|m| m.e_smooth_mm);
    for (i, p) in rows[0].1.people.iter().enumerate() {
        let label = format!("height error {} (%)", p.preset);
        line(&label, &|m| m.people[i].height_error_pct);
    }
    println!("(`mocap bench fit` compares over scenes, seeds and ablations)");
    Ok(())
}
