//! The command line as clap parses it: every flag with its help text and the value parsers that
//! reject a malformed value at parse time. [`super::config`] turns these into one validated job.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use mocap::video::{FrameRange, Intrinsics};

/// 3D motion capture of several people from one ordinary video.
///
/// `mocap VIDEO` runs every stage; the subcommands run one stage each.
#[derive(Debug, Parser)]
#[command(name = "mocap", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,

    #[command(flatten)]
    pub run: RunArgs,

    /// Print only errors (no progress bars, no summaries).
    #[arg(long, short, global = true)]
    pub quiet: bool,

    /// More detail on stderr: -v info, -vv debug, -vvv also FFmpeg's own warnings.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,

    /// Write into an output directory even when it holds files mocap did not write.
    #[arg(long, global = true)]
    pub force: bool,
}

#[derive(Debug, Subcommand)]
pub enum Command {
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
    /// Export a result as files other tools open: motion.glb (Blender, game engines), one BVH per
    /// person, capture.npz (Python), the top view and the overlay video.
    Export(ExportArgs),
    /// Inspect a body model file, or export a posed body.
    Body {
        #[command(subcommand)]
        command: BodyCommand,
    },
}

#[derive(Debug, Args)]
pub struct AssociateArgs {
    /// The observation cache directory.
    pub observations: PathBuf,
    /// Also write the tracks for debugging.
    #[arg(long, value_name = "FILE")]
    pub tracks_json: Option<PathBuf>,
    #[command(flatten)]
    pub body: BodyModelArg,
}

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The result.json written by `mocap fit` or `mocap VIDEO`.
    pub result: PathBuf,
    /// Formats to write, comma-separated: glb, bvh, npz, topview, overlay (overlay needs --video).
    #[arg(long, value_delimiter = ',', default_value = "glb,bvh,npz,topview")]
    pub to: Vec<String>,
    /// The video the result was made from (for the overlay).
    #[arg(long)]
    pub video: Option<PathBuf>,
    /// Leave the scene's points (scene.ply beside the result) out of motion.glb.
    #[arg(long)]
    pub no_scene: bool,
    /// The directory to write into (default: the result's own directory).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub body: BodyModelArg,
}

#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The result.json written by `mocap fit`.
    pub result: PathBuf,
    /// The truth written by `mocap synth`.
    #[arg(long)]
    pub gt: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub body: BodyModelArg,
}

#[derive(Debug, Subcommand)]
pub enum BodyCommand {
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
pub struct RunArgs {
    /// The video to capture (all stages).
    pub video: Option<PathBuf>,
    /// The model manifest for perception (see models/*.toml); default: the open models in
    /// models/default/.
    #[arg(long, short)]
    pub models: Option<PathBuf>,
    /// Where to write the results (default: the video's name with .mocap).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub camera: CameraArgs,
    /// The camera's height above the floor in metres, when you know it: it sets the scene's
    /// scale instead of the adults' average stature (where the floor comes from the people).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub camera_height: Option<f64>,
    /// The 2D keypoint term under a robust (Geman-McClure) loss: for footage whose pose model
    /// often swaps limbs or puts keypoints on the wrong person (see README "Robust 2D term").
    #[arg(long)]
    pub robust_2d: bool,
    /// With a depth model: the floor under the feet from the people's planted feet (people, the
    /// default) or from the depth's scene cloud (scene, the paper's; README "The floor with depth").
    #[arg(long, value_enum, default_value = "people")]
    pub floor_from: FloorFromArg,
    #[command(flatten)]
    pub device: FitDeviceArg,
}

#[derive(Debug, Args)]
pub struct CameraArgs {
    /// Focal length in pixels of the original video (square pixels, centred principal point).
    #[arg(long, value_name = "PIXELS", conflicts_with = "intrinsics", value_parser = parse_focal)]
    pub focal: Option<f64>,
    /// Full intrinsics in pixels of the original video.
    #[arg(long, value_name = "FX,FY,CX,CY")]
    pub intrinsics: Option<Intrinsics>,
}

#[derive(Debug, Args)]
pub struct DecodeArgs {
    /// Frames to read, START:END (0-based, END exclusive; either may be left out).
    #[arg(long, value_name = "START:END")]
    pub frames: Option<FrameRange>,
    /// Read every N-th frame of the range.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub stride: u32,
    /// Working size as a fraction of the video's (e.g. 0.125).
    #[arg(long, value_name = "FRACTION", conflicts_with = "size")]
    pub scale: Option<f64>,
    /// Working size in pixels.
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    /// Deliver frames as stored, ignoring the file's display rotation.
    #[arg(long)]
    pub no_autorotate: bool,
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    pub video: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Decode the selected frames and report how many decode cleanly (and how fast).
    #[arg(long)]
    pub verify: bool,
    #[command(flatten)]
    pub camera: CameraArgs,
    #[command(flatten)]
    pub decode: DecodeArgs,
}

#[derive(Debug, Args)]
pub struct PerceiveArgs {
    pub video: PathBuf,
    /// The model manifest (TOML; see models/*.toml); default: the open models in models/default/.
    #[arg(long, short)]
    pub models: Option<PathBuf>,
    /// The observation cache directory to write.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Depth and mask grids as a fraction of the video size.
    #[arg(long, default_value_t = 0.125)]
    pub working_scale: f64,
    /// At most this many people per frame and model.
    #[arg(long, default_value_t = 16)]
    pub max_people: usize,
    #[command(flatten)]
    pub decode: DecodeArgs,
    #[command(flatten)]
    pub camera: CameraArgs,
    #[command(flatten)]
    pub runtime: RuntimeArgs,
    #[command(flatten)]
    pub body: BodyModelArg,
}

#[derive(Debug, Args)]
pub struct RuntimeArgs {
    /// The ONNX Runtime library (file or folder); else MOCAP_ORT_LIB, ORT_DYLIB_PATH, .local/onnxruntime.
    #[arg(long, value_name = "PATH")]
    pub ort_lib: Option<PathBuf>,
    /// Where the models run; gpu uses CUDA when the library has it, else falls back with a warning.
    #[arg(long, value_enum, default_value = "cpu")]
    pub device: DeviceArg,
    /// ONNX Runtime intra-op threads (default: the cores shared among the models), 1 to 256.
    #[arg(long, value_name = "N", value_parser = parse_threads)]
    pub threads: Option<usize>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum RegressorBetasArg {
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

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FloorFromArg {
    People,
    Scene,
}

impl From<FloorFromArg> for mocap::fit::FloorFrom {
    fn from(arg: FloorFromArg) -> Self {
        match arg {
            FloorFromArg::People => Self::People,
            FloorFromArg::Scene => Self::Scene,
        }
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum DeviceArg {
    Cpu,
    Gpu,
}

#[derive(Debug, Args)]
pub struct FitDeviceArg {
    /// Where the fit's optimisation runs: auto (a real GPU when there is one, else the CPU), cpu,
    /// or gpu (the best adapter, a software one such as lavapipe when there is nothing else).
    #[arg(long = "device", value_name = "DEVICE", value_enum, default_value = "auto")]
    pub fit_device: FitDevice,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum FitDevice {
    Auto,
    Cpu,
    Gpu,
}

impl From<FitDevice> for mocap::gpu::DeviceChoice {
    fn from(arg: FitDevice) -> Self {
        match arg {
            FitDevice::Auto => Self::Auto,
            FitDevice::Cpu => Self::Cpu,
            FitDevice::Gpu => Self::Gpu,
        }
    }
}

impl RuntimeArgs {
    pub fn options(&self) -> mocap::perceive::RuntimeOptions {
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
pub struct FitArgs {
    /// The observation cache directory.
    pub observations: PathBuf,
    /// Where to write result.json.
    #[arg(long, short)]
    pub out: PathBuf,
    /// The paper's baseline "ROMP + 2D fitting": regressor pose and shape, unit scale, only
    /// translations fitted to the 2D joints.
    #[arg(long)]
    pub baseline: bool,
    /// Iterations of the full method.
    #[arg(long, default_value_t = 250)]
    pub iterations: usize,
    /// Write each energy term's value per iteration to this CSV file.
    #[arg(long, value_name = "FILE.csv")]
    pub log: Option<PathBuf>,
    /// Switch energy terms off (ablations); the terms come from the fit's registry.
    #[arg(long, value_delimiter = ',', value_name = "TERM[,TERM]", help = disable_help())]
    pub disable: Vec<String>,
    /// Start from the regressor's shape (use), from the body model's mean shape with a N(0, I)
    /// prior (ignore: for a regressor whose shape space is not the body model's), or decide by
    /// the shape space the cache records for its regressor (auto). Association follows the choice.
    #[arg(long, value_enum, default_value = "auto")]
    pub regressor_betas: RegressorBetasArg,
    /// The camera's height above the floor in metres, when you know it: where the floor comes
    /// from the people (without depth, or with --floor-from people) it sets the scene's scale
    /// instead of the adults' average stature.
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    pub camera_height: Option<f64>,
    /// The 2D keypoint term under a robust (Geman-McClure) loss: for keypoints with many swaps
    /// and wild ones (see README "Robust 2D term").
    #[arg(long)]
    pub robust_2d: bool,
    /// With a depth model: the floor under the feet from the people's planted feet (people, the
    /// default) or from the depth's scene cloud (scene, the paper's; README "The floor with depth").
    #[arg(long, value_enum, default_value = "people")]
    pub floor_from: FloorFromArg,
    #[command(flatten)]
    pub body: BodyModelArg,
    #[command(flatten)]
    pub device: FitDeviceArg,
}

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// The directory to write (obs/, gt.json, video.mp4).
    #[arg(long, short)]
    pub out: PathBuf,
    /// family (two adults and a child), crowd (five people of all sizes), static (standing
    /// people), captured (3-5 people of all ages, drawn from the seed, performing motion capture).
    #[arg(long, default_value = "family")]
    pub scene: String,
    #[arg(long, default_value_t = 150)]
    pub frames: usize,
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Observation noise: 0 = exact, 1 = realistic.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub noise: f64,
    /// Also write a flat-shaded video of the scene.
    #[arg(long)]
    pub video: bool,
    /// The share of visible 2D keypoints placed confidently wrong, 10-30 % of the person's
    /// height away (heavy-tailed detector errors; default 0, with --hard 0.05)
    #[arg(long, value_name = "SHARE")]
    pub outliers: Option<f64>,
    /// Build the scene like the held-out benchmark: camera height, tilt, roll, lens and (unless
    /// --size) picture size drawn from the seed; wandering keypoint errors, bursts of misses and
    /// outliers; a disparity with a spatial error field; a regressor from another shape space
    #[arg(long)]
    pub hard: bool,
    /// Write no disparity: the cache of a user without a depth model.
    #[arg(long)]
    pub no_depth: bool,
    /// Video size in pixels (default 640x360; with --hard drawn from the seed).
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    pub size: Option<(u32, u32)>,
    #[command(flatten)]
    pub body: BodyModelArg,
}

#[derive(Debug, Args)]
pub struct BodyModelArg {
    /// The body model (.npz, SMPL layout); default: the open body model shipped in models/body/.
    #[arg(long, value_name = "MODEL.npz")]
    pub body_model: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Where to write the demo's files.
    #[arg(long, short, default_value = "mocap-demo")]
    pub out: PathBuf,
    #[arg(long, default_value_t = 90)]
    pub frames: usize,
    #[command(flatten)]
    pub device: FitDeviceArg,
}

#[derive(Debug, Subcommand)]
pub enum ModelsCommand {
    /// Load every model of a manifest and check its inputs and outputs.
    Check {
        manifest: PathBuf,
        #[command(flatten)]
        runtime: RuntimeArgs,
    },
}

#[derive(Debug, Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub command: BenchCommand,
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Fit synthetic scenes with several methods and seeds; print the metrics as a Markdown table.
    Fit(BenchFitArgs),
    /// Time the fit on a synthetic scene: CPU milliseconds per iteration for each part (posing,
    /// each term, rasterising, the backward pass) and the wall time, as a Markdown table.
    Speed(BenchSpeedArgs),
    /// Associate synthetic scenes (no fit) and score the tracks against the truth in the image:
    /// identity switches, fragments, the true person-frames covered, as a Markdown table.
    Associate(BenchAssociateArgs),
}

#[derive(Debug, Args)]
pub struct BenchAssociateArgs {
    /// Where the scenes and an association.json of every row are written.
    #[arg(long, short, default_value = "mocap-bench-associate")]
    pub out: PathBuf,
    #[command(flatten)]
    pub scenes: BenchScenesArgs,
    #[arg(long, default_value_t = 150)]
    pub frames: usize,
}

/// The synthetic scenes and seeds of a bench (`mocap bench fit`, `mocap bench associate`).
#[derive(Debug, Args)]
pub struct BenchScenesArgs {
    /// Synthetic scenes (family, crowd, static, captured).
    #[arg(long, value_delimiter = ',', default_value = "family,crowd,static")]
    pub scenes: Vec<String>,
    #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
    pub seeds: Vec<u64>,
    /// Seeds run after --seeds and reported apart, with their own means or totals: the ones no
    /// parameter was chosen on.
    #[arg(long, value_delimiter = ',', value_name = "SEED[,SEED]")]
    pub held_out: Vec<u64>,
    /// Scenes built like the held-out benchmark (as `mocap synth --hard`).
    #[arg(long)]
    pub hard: bool,
    /// The share of visible keypoints placed confidently wrong in every scene, as `mocap synth
    /// --outliers` (default 0, with --hard 0.05): how far swaps and wild keypoints drag a body.
    #[arg(long, value_name = "SHARE")]
    pub outliers: Option<f64>,
}

#[derive(Debug, Args)]
pub struct BenchSpeedArgs {
    /// Where the synthetic scene and speed.json (the table's numbers) are written.
    #[arg(long, short, default_value = "mocap-bench-speed")]
    pub out: PathBuf,
    /// The synthetic scene (family, crowd, static, captured).
    #[arg(long, default_value = "family")]
    pub scene: String,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, default_value_t = 300)]
    pub frames: usize,
    /// The first this many people tracked in the scene are fitted.
    #[arg(long, default_value_t = 3)]
    pub people: usize,
    #[arg(long, default_value_t = 250)]
    pub iterations: usize,
    /// The scene without depth (the floor from the people, as without a depth model).
    #[arg(long)]
    pub no_depth: bool,
    #[command(flatten)]
    pub device: FitDeviceArg,
}

#[derive(Debug, Args)]
pub struct BenchFitArgs {
    /// Where the scenes and a bench.json of every row are written.
    #[arg(long, short, default_value = "mocap-bench")]
    pub out: PathBuf,
    #[command(flatten)]
    pub scenes: BenchScenesArgs,
    #[arg(long, default_value_t = 60)]
    pub frames: usize,
    #[arg(long, default_value_t = 250)]
    pub iterations: usize,
    /// baseline, full, no-depth-model (the full method on the cache without its depth, as a
    /// user without a depth model has it), robust-2d (the full method with --robust-2d),
    /// scene-floor (the full method with --floor-from scene), fixed-floor (the people's floor
    /// kept as found at the start, never refitted to the bodies), refit-tilt (its tilt refitted
    /// to the bodies too), depth-leads (its tilt refitted and the depth term at full weight on
    /// it: the method before issue #14's hard scenes), paper-speed (the paper's E_speed: in
    /// metres, at its weight 0.05, not the fit's relative one at 0.2), one-floor-look (with depth,
    /// the people's floor's normal only as found at the start, not looked at again from the
    /// fitted bodies), smoothed-start-ranges (the people's floor at the start from each foot at
    /// its person's range smoothed over time, not its own frame's), either-start-ranges (read both
    /// ways, the smoothed reading where the two floors disagree), or no-TERM[+TERM] for the full
    /// method without those terms.
    #[arg(long, value_delimiter = ',', default_value = "baseline,full,no-depth,no-scale,no-depth-model")]
    pub variants: Vec<String>,
    /// As `mocap fit --regressor-betas`, for every fit.
    #[arg(long, value_enum, default_value = "auto")]
    pub regressor_betas: RegressorBetasArg,
    /// Start the full method with everyone this many times their baseline size and distance
    /// (the same picture, the wrong metric scale): how each variant recovers from it.
    #[arg(long, default_value_t = 1.0)]
    pub start_scale: f64,
    #[command(flatten)]
    pub device: FitDeviceArg,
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

/// `--disable`'s help, listing the fit's terms as its registry has them.
fn disable_help() -> String {
    format!("Switch energy terms off (ablations): {}", mocap::fit::energy::names_list())
}
