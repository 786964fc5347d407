//! The energy terms of the fit, one per file: each gives its value and its gradient with respect
//! to what it reads directly (posed joints and vertices, the depth range, the variables), and has
//! a finite-difference test. Weights are the paper's and the reference's (DESIGN §1) but E_speed's,
//! four times the paper's, scaled with the frame rate, on steps measured against each person's
//! distance (see [`speed`]).

pub mod contact;
pub mod depth;
pub mod floor;
pub mod joints;
pub mod prior;
pub mod range;
pub mod scale;
pub mod shape;
pub mod silhouette;
pub mod slip;
pub mod speed;
pub mod stature;
pub mod temporal;
mod term;

pub use term::{
    Footing, FrameAt, FrameGradient, GlobalAt, GlobalGradient, GlobalTerm, PairAt, PairGradient, PairTerm,
    PersonAt, PersonFrameTerm, PersonTerm, Scope, Stage, Term,
};

/// Every term of the fit, in the order of the energy log's columns; within each scope, the order
/// in which they are evaluated and their gradients summed. Adding a term: its file, and a line here.
pub static TERMS: &[&dyn Term] = &[
    &joints::Joints,
    &depth::Depth,
    &silhouette::Silhouette,
    &prior::SmplPrior,
    &shape::ShapePrior,
    &scale::Scale,
    &speed::Speed,
    &contact::Contact,
    &slip::Slip,
    &temporal::Temporal,
    &range::Range,
    &floor::Floor,
    &stature::Stature,
];

/// The terms' names, as `--disable`, the weights and the energy log spell them.
pub fn names() -> impl Iterator<Item = &'static str> {
    TERMS.iter().map(|t| t.name())
}

/// The terms' names as a list for messages and help: "joints, depth, …".
pub fn names_list() -> String {
    names().collect::<Vec<_>>().join(", ")
}

/// The weight of every term of [`TERMS`]; `0` switches a term off.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    /// In `TERMS` order.
    values: Vec<f64>,
}

impl Default for Weights {
    fn default() -> Self {
        Self { values: TERMS.iter().map(|t| t.default_weight()).collect() }
    }
}

impl Weights {
    /// The weight of the term called `name`.
    pub fn get(&self, name: &str) -> Option<f64> {
        TERMS.iter().position(|t| t.name() == name).map(|k| self.values[k])
    }

    /// The weight of the term called `name`, to change it.
    pub fn get_mut(&mut self, name: &str) -> Option<&mut f64> {
        TERMS.iter().position(|t| t.name() == name).map(|k| &mut self.values[k])
    }

    /// The weight of `TERMS[k]`.
    pub fn at(&self, k: usize) -> f64 {
        self.values[k]
    }

    /// (name, weight) in `TERMS` order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, f64)> + '_ {
        names().zip(self.values.iter().copied())
    }
}

/// Softplus log(1 + eˣ) and its derivative, computed without overflow.
pub fn softplus(x: f64) -> (f64, f64) {
    let sigmoid = 1.0 / (1.0 + (-x).exp());
    let value = if x > 30.0 { x } else { x.exp().ln_1p() };
    (value, sigmoid)
}
