//! `mocap bench fit`: the method's comparison tables on synthetic scenes, reproducibly. For each
//! scene and seed a scene is synthesised (at the default noise), associated once, and fitted by
//! every variant — the baseline, the full method, and ablations with one or more terms switched
//! off — and each result is scored against the truth. Everything is seeded: the same command on
//! the same machine and thread count gives the same table. The table itself is
//! [`crate::eval::bench`]'s.
//!
//! `mocap bench associate` ([`run_association`]) is the same scenes associated and scored in the
//! image, without a fit ([`crate::eval::association`]).

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use super::PipelineError;
use crate::associate::{AssociateConfig, associate};
use crate::body::BodyModel;
use crate::eval::association::{AssociationRow, evaluate_tracks};
use crate::eval::bench::BenchRow;
use crate::eval::evaluate;
use crate::fit::{FitConfig, Method, RegressorBetas, fit};
use crate::gpu::DeviceChoice;
use crate::synth::{SynthConfig, Truth, synthesize};

/// One fitted configuration: a name, the terms it switches off, and whether it sees the cache
/// without its depth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Variant {
    pub name: String,
    pub baseline: bool,
    pub disabled: Vec<String>,
    /// The full method on the cache without depth: what a user without a depth model has (the
    /// floor and the sizes from the people, the scale from the stature prior), unlike `no-depth`,
    /// which drops the depth term but keeps the scene the depth gives.
    pub without_depth: bool,
    /// E_joints under the robust loss instead of the reference's plain square.
    pub robust_2d: bool,
    /// The feet against the depth's scene cloud (the paper's) instead of the people's floor.
    pub scene_floor: bool,
    /// The people's floor kept as found at the start, never refitted to the bodies.
    pub fixed_floor: bool,
    /// The people's floor's tilt refitted to the bodies with its height (before issue #14's
    /// hard scenes: `OptimizeConfig::refit_floor_tilt`).
    pub refit_tilt: bool,
    /// The depth term at its full weight on the people's floor, and the floor's tilt refitted: the
    /// depth leads where the feet and the depth disagree (the method before issue #14's hard
    /// scenes).
    pub depth_leads: bool,
    /// E_speed as the paper's, in metres and at its weight (0.05), instead of the fit's (see
    /// `fit::energy::speed`).
    pub paper_speed: bool,
    /// With depth, the people's floor's normal only as found at the start, not looked at again
    /// from the bodies energy I has fitted (`OptimizeConfig::second_floor_look`).
    pub one_floor_look: bool,
    /// Where the people's floor at the start reads the feet's ranges, if not at their frames' own
    /// (`OptimizeConfig::start_ranges`).
    pub start_ranges: Option<crate::fit::range_smoothing::StartRanges>,
}

/// The variant that fits the cache without its depth.
pub const NO_DEPTH_MODEL: &str = "no-depth-model";
/// The full method with E_joints under the robust loss (`--robust-2d`).
pub const ROBUST_2D: &str = "robust-2d";
/// The full method with the feet against the scene cloud (`--floor-from scene`).
pub const SCENE_FLOOR: &str = "scene-floor";
/// The full method with the people's floor kept as found at the start (no refits).
pub const FIXED_FLOOR: &str = "fixed-floor";
/// The full method with the people's floor's tilt refitted to the bodies.
pub const REFIT_TILT: &str = "refit-tilt";
/// The full method with the floor's tilt refitted and the depth at full weight on it.
pub const DEPTH_LEADS: &str = "depth-leads";
/// The full method with the paper's E_speed (in metres, at its weight).
pub const PAPER_SPEED: &str = "paper-speed";
/// The full method with the people's floor's normal only as found at the start.
pub const ONE_FLOOR_LOOK: &str = "one-floor-look";
/// The full method with the start's floor from each foot at its person's smoothed range.
pub const SMOOTHED_START_RANGES: &str = "smoothed-start-ranges";
/// The full method with the start's floor from each foot read both ways, the smoothed reading
/// where the two disagree.
pub const EITHER_START_RANGES: &str = "either-start-ranges";
/// The paper's λ_speed (the fit's is four times it: `fit::energy::speed`).
const PAPER_SPEED_WEIGHT: f64 = 0.05;

impl Variant {
    /// `baseline`, `full`, `no-depth-model` (the cache without depth), `robust-2d` (E_joints
    /// under the robust loss), `scene-floor` (the feet against the scene cloud), `fixed-floor`
    /// (the people's floor never refitted), `refit-tilt` (its tilt refitted too), `depth-leads`
    /// (its tilt refitted and the depth at full weight on it), `paper-speed` (E_speed at the
    /// paper's weight), `one-floor-look` (the floor's normal only from the start),
    /// `smoothed-start-ranges` or `either-start-ranges` (the start's floor from each foot at its
    /// person's smoothed range, or read both ways, instead of at its own frame's), or
    /// `no-TERM[+TERM]` (the full method without those terms).
    pub fn parse(name: &str) -> Result<Self, String> {
        let variant = |baseline, disabled: Vec<String>| Self {
            name: name.to_owned(),
            baseline,
            disabled,
            without_depth: name == NO_DEPTH_MODEL,
            robust_2d: name == ROBUST_2D,
            scene_floor: name == SCENE_FLOOR,
            fixed_floor: name == FIXED_FLOOR,
            refit_tilt: name == REFIT_TILT,
            depth_leads: name == DEPTH_LEADS,
            paper_speed: name == PAPER_SPEED,
            one_floor_look: name == ONE_FLOOR_LOOK,
            start_ranges: match name {
                SMOOTHED_START_RANGES => Some(crate::fit::range_smoothing::StartRanges::Smoothed),
                EITHER_START_RANGES => Some(crate::fit::range_smoothing::StartRanges::Either),
                _ => None,
            },
        };
        match name {
            "baseline" => Ok(variant(true, Vec::new())),
            "full"
            | NO_DEPTH_MODEL
            | ROBUST_2D
            | SCENE_FLOOR
            | FIXED_FLOOR
            | REFIT_TILT
            | DEPTH_LEADS
            | PAPER_SPEED
            | ONE_FLOOR_LOOK
            | SMOOTHED_START_RANGES
            | EITHER_START_RANGES => Ok(variant(false, Vec::new())),
            _ => {
                let terms = name.strip_prefix("no-").ok_or_else(|| {
                    format!(
                        "variant {name:?}: expected baseline, full, {NO_DEPTH_MODEL}, {ROBUST_2D}, {SCENE_FLOOR}, {FIXED_FLOOR}, {REFIT_TILT}, {DEPTH_LEADS}, {PAPER_SPEED}, {ONE_FLOOR_LOOK}, {SMOOTHED_START_RANGES}, {EITHER_START_RANGES} or no-TERM[+TERM] (e.g. no-depth)"
                    )
                })?;
                let disabled: Vec<String> = terms.split('+').map(str::to_owned).collect();
                let mut weights = crate::fit::energy::Weights::default();
                for term in &disabled {
                    if weights.get_mut(term).is_none() {
                        return Err(format!(
                            "variant {name:?}: no term {term:?}; the terms are {}",
                            crate::fit::energy::names_list()
                        ));
                    }
                }
                Ok(variant(false, disabled))
            }
        }
    }

    fn config(&self, bench: &BenchConfig) -> FitConfig {
        let mut config = FitConfig {
            method: if self.baseline { Method::Baseline } else { Method::Full },
            regressor_betas: bench.regressor_betas,
            device: bench.device,
            ..Default::default()
        };
        config.optimize.iterations = bench.iterations;
        config.optimize.start_scale = bench.start_scale;
        if self.scene_floor {
            config.optimize.floor_from = crate::fit::FloorFrom::Scene;
        }
        config.optimize.refit_floor = !self.fixed_floor;
        config.optimize.refit_floor_tilt = self.refit_tilt || self.depth_leads;
        if self.depth_leads {
            config.optimize.depth_weight_on_people_floor = 1.0;
        }
        if self.paper_speed {
            *config.optimize.weights.get_mut("speed").expect("E_speed is a term") = PAPER_SPEED_WEIGHT;
            config.optimize.speed_relative = false;
        }
        config.optimize.second_floor_look = !self.one_floor_look;
        if let Some(ranges) = self.start_ranges {
            config.optimize.start_ranges = ranges;
        }
        if self.robust_2d {
            config.optimize.joints_robust_scale = Some(crate::fit::energy::joints::ROBUST_SCALE);
        }
        for term in &self.disabled {
            if let Some(w) = config.optimize.weights.get_mut(term) {
                *w = 0.0;
            }
        }
        config
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct BenchConfig {
    pub scenes: Vec<String>,
    pub seeds: Vec<u64>,
    pub frames: usize,
    pub iterations: usize,
    pub variants: Vec<Variant>,
    /// Whether the fits start from the regressor's shape (`Ignore`: as with a regressor in
    /// another shape space, e.g. SMPL's with the open body model).
    pub regressor_betas: RegressorBetas,
    /// The full method's start scale (see `OptimizeConfig::start_scale`; the baseline rows are
    /// the baseline's either way): how the variants recover from a start of the wrong size.
    pub start_scale: f64,
    /// Where the full method's fits run.
    pub device: DeviceChoice,
    /// Scenes built like the held-out benchmark (`SynthConfig::hard`).
    pub hard: bool,
    /// The share of keypoints placed confidently wrong (`SynthConfig::outliers`); `None`: the
    /// scene's default (0, or `synth::HARD_OUTLIERS` with `hard`).
    pub outliers: Option<f64>,
    /// Seeds fitted after `seeds` and reported apart: the ones no parameter was chosen on.
    pub held_out: Vec<u64>,
}

impl BenchConfig {
    /// Every seed, the held-out ones last, with whether it is held out.
    fn all_seeds(&self) -> impl Iterator<Item = (u64, bool)> + '_ {
        self.seeds.iter().map(|s| (*s, false)).chain(self.held_out.iter().map(|s| (*s, true)))
    }
}

/// Runs every scene × seed × variant, synthesising into `out` (one subdirectory per scene and
/// seed) and writing every row's metrics to `out/bench.json`; `report` sees each row as it is
/// done. The scenes and bench.json are published together when all rows are done, so an
/// interrupted bench leaves the previous one whole.
pub fn run(
    config: &BenchConfig,
    model: &BodyModel,
    out: &Path,
    report: &mut dyn FnMut(&BenchRow),
) -> Result<Vec<BenchRow>, PipelineError> {
    let write = |path: &Path, source| PipelineError::Write { path: path.to_owned(), source };
    let staging = crate::atomic::Staging::new(out).map_err(|e| write(out, e))?;
    let rows = run_in(config, model, staging.root(), report)?;
    write_rows(&staging.path("bench.json"), &rows)?;
    let mut names: Vec<String> = config
        .scenes
        .iter()
        .flat_map(|scene| config.all_seeds().map(move |(seed, _)| format!("{scene}-{seed}")))
        .collect();
    names.push("bench.json".into());
    staging.publish(&names).map_err(|(path, source)| write(&path, source))?;
    Ok(rows)
}

fn run_in(
    config: &BenchConfig,
    model: &BodyModel,
    work: &Path,
    report: &mut dyn FnMut(&BenchRow),
) -> Result<Vec<BenchRow>, PipelineError> {
    let mut rows = Vec::new();
    for scene in &config.scenes {
        for (seed, held_out) in config.all_seeds() {
            let dir = work.join(format!("{scene}-{seed}"));
            let synth = scene_config(scene, seed, config.frames, config.hard, config.outliers);
            synthesize(&dir, &synth, model)?;
            let obs = crate::observe::read_cache(&dir.join("obs"))?;
            let truth = Truth::read(&dir.join("gt.json"))?;
            let tracks =
                associate(&obs, model, &AssociateConfig::for_fit(&obs.meta, config.regressor_betas))?;
            // The same scene as a user without a depth model has it, associated on its own.
            let depthless = if config.variants.iter().any(|v| v.without_depth) {
                let obs = crate::observe::Observations { depth: None, ..obs.clone() };
                let tracks =
                    associate(&obs, model, &AssociateConfig::for_fit(&obs.meta, config.regressor_betas))?;
                Some((obs, tracks))
            } else {
                None
            };
            for variant in &config.variants {
                let (obs, tracks) = match &depthless {
                    Some((obs, tracks)) if variant.without_depth => (obs, tracks),
                    _ => (&obs, &tracks),
                };
                let started = Instant::now();
                let result = fit(obs, tracks, model, &variant.config(config))?;
                let row = BenchRow {
                    scene: scene.clone(),
                    seed,
                    held_out,
                    variant: variant.name.clone(),
                    seconds: started.elapsed().as_secs_f64(),
                    metrics: evaluate(&result.result, &truth, model),
                };
                report(&row);
                rows.push(row);
            }
        }
    }
    Ok(rows)
}

/// The synthetic scene of one bench row: as `mocap synth`, or as `mocap synth --hard` (its video
/// size drawn from the seed); `outliers` `None` is the scene's default.
fn scene_config(scene: &str, seed: u64, frames: usize, hard: bool, outliers: Option<f64>) -> SynthConfig {
    if hard {
        let mut config = SynthConfig::hard(scene, seed, frames);
        if let Some(share) = outliers {
            config.outliers = share;
        }
        config
    } else {
        SynthConfig {
            scene: scene.to_owned(),
            frames,
            seed,
            outliers: outliers.unwrap_or(0.0),
            ..Default::default()
        }
    }
}

/// `mocap bench associate`: synthetic scenes associated (no fit) and scored in the image
/// ([`crate::eval::association`]).
#[derive(Debug, Clone, PartialEq)]
pub struct AssociationBenchConfig {
    pub scenes: Vec<String>,
    pub seeds: Vec<u64>,
    /// Seeds run after `seeds` and totalled apart: the ones no parameter was chosen on.
    pub held_out: Vec<u64>,
    pub frames: usize,
    pub hard: bool,
    pub outliers: Option<f64>,
}

/// Runs every scene × seed of `config`, synthesising into `out` as [`run`] does and writing the
/// rows to `out/association.json`; `report` sees each row as it is done.
pub fn run_association(
    config: &AssociationBenchConfig,
    model: &BodyModel,
    out: &Path,
    report: &mut dyn FnMut(&AssociationRow),
) -> Result<Vec<AssociationRow>, PipelineError> {
    let write = |path: &Path, source| PipelineError::Write { path: path.to_owned(), source };
    let staging = crate::atomic::Staging::new(out).map_err(|e| write(out, e))?;
    let seeds = || config.seeds.iter().map(|s| (*s, false)).chain(config.held_out.iter().map(|s| (*s, true)));
    let mut rows = Vec::new();
    let mut names = Vec::new();
    for scene in &config.scenes {
        for (seed, held_out) in seeds() {
            let name = format!("{scene}-{seed}");
            let dir = staging.root().join(&name);
            synthesize(&dir, &scene_config(scene, seed, config.frames, config.hard, config.outliers), model)?;
            let obs = crate::observe::read_cache(&dir.join("obs"))?;
            let truth = Truth::read(&dir.join("gt.json"))?;
            let started = Instant::now();
            let tracks = associate(&obs, model, &AssociateConfig::for_cache(&obs.meta))?;
            let seconds = started.elapsed().as_secs_f64();
            let row = AssociationRow {
                scene: scene.clone(),
                seed,
                held_out,
                seconds,
                metrics: evaluate_tracks(&obs, &truth, &tracks),
            };
            report(&row);
            rows.push(row);
            names.push(name);
        }
    }
    write_rows(&staging.path("association.json"), &rows)?;
    names.push("association.json".into());
    staging.publish(&names).map_err(|(path, source)| write(&path, source))?;
    Ok(rows)
}

/// Writes every row's metrics to `path`.
fn write_rows<Row: Serialize>(path: &Path, rows: &[Row]) -> Result<PathBuf, PipelineError> {
    let text = serde_json::to_string_pretty(rows).expect("metrics serialise: numbers and strings only");
    crate::atomic::write(path, text.as_bytes())
        .map_err(|source| PipelineError::Write { path: path.to_owned(), source })?;
    Ok(path.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variants_parse() {
        assert!(Variant::parse("baseline").unwrap().baseline);
        let v = Variant::parse("no-depth+scale").unwrap();
        assert_eq!(v.disabled, ["depth", "scale"]);
        let bench = BenchConfig {
            scenes: vec!["family".into()],
            seeds: vec![1],
            frames: 10,
            iterations: 10,
            variants: vec![v.clone()],
            regressor_betas: RegressorBetas::Ignore,
            start_scale: 1.25,
            device: DeviceChoice::Cpu,
            hard: false,
            outliers: None,
            held_out: vec![7, 8],
        };
        let seeds: Vec<(u64, bool)> = bench.all_seeds().collect();
        assert_eq!(seeds, [(1, false), (7, true), (8, true)]);
        let config = v.config(&bench);
        assert_eq!((config.optimize.iterations, config.optimize.start_scale), (10, 1.25));
        assert_eq!(config.regressor_betas, RegressorBetas::Ignore);
        assert_eq!(config.optimize.weights.get("depth"), Some(0.0));
        assert_eq!(config.optimize.weights.get("scale"), Some(0.0));
        assert_eq!(config.optimize.weights.get("joints"), Some(1.0));
        assert!(Variant::parse("no-colour").unwrap_err().contains("no term"));
        let depthless = Variant::parse(NO_DEPTH_MODEL).unwrap();
        assert!(depthless.without_depth && depthless.disabled.is_empty() && !depthless.baseline);
        assert!(!Variant::parse("no-depth").unwrap().without_depth);
        let robust = Variant::parse(ROBUST_2D).unwrap();
        assert!(robust.robust_2d && robust.disabled.is_empty() && !robust.baseline);
        assert_eq!(
            robust.config(&bench).optimize.joints_robust_scale,
            Some(crate::fit::energy::joints::ROBUST_SCALE)
        );
        assert_eq!(Variant::parse("full").unwrap().config(&bench).optimize.joints_robust_scale, None);
        let paper = Variant::parse(PAPER_SPEED).unwrap().config(&bench).optimize.weights;
        assert_eq!(paper.get("speed"), Some(PAPER_SPEED_WEIGHT));
        assert!(!Variant::parse(PAPER_SPEED).unwrap().config(&bench).optimize.speed_relative);
        assert!(Variant::parse("full").unwrap().config(&bench).optimize.speed_relative);
        assert!(
            Variant::parse("full").unwrap().config(&bench).optimize.weights.get("speed") > paper.get("speed")
        );
        assert!(!Variant::parse(ONE_FLOOR_LOOK).unwrap().config(&bench).optimize.second_floor_look);
        assert!(Variant::parse("full").unwrap().config(&bench).optimize.second_floor_look);
        use crate::fit::range_smoothing::StartRanges;
        let ranges = |name: &str| Variant::parse(name).unwrap().config(&bench).optimize.start_ranges;
        assert_eq!(ranges(SMOOTHED_START_RANGES), StartRanges::Smoothed);
        assert_eq!(ranges(EITHER_START_RANGES), StartRanges::Either);
        assert_eq!(ranges("full"), StartRanges::AsPlaced);
        let scene = Variant::parse(SCENE_FLOOR).unwrap();
        assert_eq!(scene.config(&bench).optimize.floor_from, crate::fit::FloorFrom::Scene);
        assert_eq!(
            Variant::parse("full").unwrap().config(&bench).optimize.floor_from,
            crate::fit::FloorFrom::People
        );
        assert!(!Variant::parse(FIXED_FLOOR).unwrap().config(&bench).optimize.refit_floor);
        let full = Variant::parse("full").unwrap().config(&bench).optimize;
        assert!(full.refit_floor && !full.refit_floor_tilt && full.depth_weight_on_people_floor < 1.0);
        let tilt = Variant::parse(REFIT_TILT).unwrap().config(&bench).optimize;
        assert!(
            tilt.refit_floor_tilt && tilt.depth_weight_on_people_floor == full.depth_weight_on_people_floor
        );
        let leads = Variant::parse(DEPTH_LEADS).unwrap().config(&bench).optimize;
        assert!(leads.refit_floor_tilt && leads.depth_weight_on_people_floor == 1.0);
        assert!(Variant::parse("fast").is_err());
    }
}
