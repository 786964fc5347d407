//! What an energy term is to the optimiser: a name (the `--disable` and weights key, the energy
//! log's column), a default weight, the stage from which it runs, and its value and gradient over
//! one scope — a person-frame, a pair of a person's consecutive frames, a person, or the whole
//! problem. The optimiser (`crate::fit::optimize`) only iterates [`super::TERMS`]; everything a
//! term reads is in the `…At` structures, everything it writes in the `…Gradient` ones.
//!
//! Every term *adds* its value into `value` and its gradient into the gradient buffers: the
//! optimiser sums in a fixed order (chunk by chunk, person by person, term by term), so results
//! do not depend on the thread count.

use glam::DVec3;

use super::depth::RangeGradient;
use crate::body::PosedBody;
use crate::fit::optimize::{IterationState, Problem};
use crate::render::fragments::Fragment;

/// When a term starts contributing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Energy I: from the first iteration.
    EnergyOne,
    /// Energy II: once the static scene (or, without depth, the people's floor) exists, from
    /// `OptimizeConfig::scene_from`.
    EnergyTwo,
    /// Once the temporal targets exist, from `OptimizeConfig::temporal_from`.
    Temporal,
}

/// The scope a term sums over, and its evaluation there.
pub enum Scope<'t> {
    PersonFrame(&'t dyn PersonFrameTerm),
    /// Consecutive video frames (t − 1, t) of one person.
    Pair(&'t dyn PairTerm),
    Person(&'t dyn PersonTerm),
    Global(&'t dyn GlobalTerm),
}

/// One energy term.
pub trait Term: Sync {
    /// The key of `--disable`, of the weights and of the energy log's column.
    fn name(&self) -> &'static str;
    /// The paper's (or the reference's) weight λ; `0` would switch the term off.
    fn default_weight(&self) -> f64;
    fn stage(&self) -> Stage {
        Stage::EnergyOne
    }
    fn scope(&self) -> Scope<'_>;
    /// Where the term knowingly departs from the authors' code, for every result's provenance
    /// (research/reference-implementation.md).
    fn deviations(&self) -> &'static [&'static str] {
        &[]
    }
}

/// The lowest vertex of a posed body along gravity, and whether it stands on the ground (the
/// scene cloud, or without depth the people's floor). Found once per body before the terms run:
/// contact pulls it, slip keeps it still.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Footing {
    /// Index into the posed body's vertices.
    pub vertex: usize,
    /// The mean of the vertex's nearest scene points, when there is a scene.
    pub scene_target: Option<DVec3>,
    pub in_contact: bool,
}

/// What a person-frame term reads.
pub struct FrameAt<'a> {
    pub problem: &'a Problem<'a>,
    pub state: &'a IterationState<'a>,
    pub x: &'a [f64],
    /// The person (index into the problem's people), their frame index, and its video frame.
    pub person: usize,
    pub index: usize,
    pub frame: usize,
    pub body: &'a PosedBody,
    /// Gravity, a unit vector pointing down (the scene's, the people's floor's, or the camera's y).
    pub gravity: DVec3,
    pub footing: Option<Footing>,
    /// The depth fragments kept from the last rasterisation, unless they are to be refreshed.
    pub kept_fragments: Option<&'a [Fragment]>,
}

/// What a person-frame term writes: gradients with respect to the posed body's vertices and
/// joints, and to the frame's depth range.
pub struct FrameGradient<'a> {
    pub vertices: &'a mut [DVec3],
    pub joints: &'a mut [DVec3],
    /// dE/d(z_near, z_far) of this video frame.
    pub range: &'a mut Option<RangeGradient>,
    /// Fragments rasterised afresh this iteration, to keep for the next ones.
    pub fresh_fragments: &'a mut Option<Vec<Fragment>>,
    /// CPU seconds of that rasterisation (reported apart from the term's own time).
    pub raster_seconds: &'a mut f64,
}

pub trait PersonFrameTerm: Sync {
    /// Adds the term's value at one person-frame into `value` and its gradient into `grad`.
    fn add(&self, at: &FrameAt<'_>, weight: f64, value: &mut f64, grad: &mut FrameGradient<'_>);
}

/// What a pair term reads: a person's bodies at consecutive video frames.
pub struct PairAt<'a> {
    pub problem: &'a Problem<'a>,
    pub state: &'a IterationState<'a>,
    pub person: usize,
    /// The later frame's index among the person's frames.
    pub index: usize,
    pub before: &'a PosedBody,
    pub now: &'a PosedBody,
    pub footing_now: Option<Footing>,
}

/// What a pair term writes: gradients with respect to both bodies' vertices and, for a term whose
/// gradient reaches the pose only ([`PairTerm::pose_only`]), the temporal subset's vertices.
pub struct PairGradient<'a> {
    pub before: &'a mut [DVec3],
    pub now: &'a mut [DVec3],
    /// Over the problem's temporal subset of vertices; carried back to θ alone.
    pub pose_only_before: &'a mut [DVec3],
    pub pose_only_now: &'a mut [DVec3],
}

pub trait PairTerm: Sync {
    /// Adds the term's value at one pair into `value` and its gradient into `grad`.
    fn add(&self, at: &PairAt<'_>, weight: f64, value: &mut f64, grad: &mut PairGradient<'_>);
    /// The gradient goes into `pose_only_*` and moves the pose, not shape, scale or translation.
    fn pose_only(&self) -> bool {
        false
    }
}

/// What a person term reads: the state vector, read through the problem's layout.
pub struct PersonAt<'a> {
    pub problem: &'a Problem<'a>,
    pub x: &'a [f64],
    pub person: usize,
}

pub trait PersonTerm: Sync {
    /// Adds the term's value for one person into `value` and dE/dx into `grad` (the state's
    /// layout; only that person's blocks).
    fn add(&self, at: &PersonAt<'_>, weight: f64, value: &mut f64, grad: &mut [f64]);
}

/// What a global term reads.
pub struct GlobalAt<'a> {
    pub problem: &'a Problem<'a>,
    pub x: &'a [f64],
    /// (z_near, z_far) per video frame, metres.
    pub ranges: &'a [(f64, f64)],
}

/// What a global term writes: dE/dx, and dE/d(z_near, z_far) per video frame (carried to the
/// range variables through their softplus by the optimiser).
pub struct GlobalGradient<'a> {
    pub x: &'a mut [f64],
    pub ranges: &'a mut [(f64, f64)],
}

pub trait GlobalTerm: Sync {
    fn add(&self, at: &GlobalAt<'_>, weight: f64, value: &mut f64, grad: &mut GlobalGradient<'_>);
}
