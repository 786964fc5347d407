//! The energy terms of the fit, one per file: each gives its value and its gradient with respect
//! to what it reads directly (posed joints and vertices, the depth range, the variables), and has
//! a finite-difference test. Weights are the paper's and the reference's (DESIGN §1).

pub mod contact;
pub mod depth;
pub mod floor;
pub mod joints;
pub mod prior;
pub mod range;
pub mod scale;
pub mod silhouette;
pub mod slip;
pub mod speed;
pub mod stature;
pub mod temporal;

/// The weights of the terms; `0` switches a term off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    pub joints: f64,
    pub depth: f64,
    pub smpl: f64,
    pub scale: f64,
    pub speed: f64,
    pub silhouette: f64,
    pub contact: f64,
    pub slip: f64,
    pub temporal: f64,
    pub range: f64,
    /// Without depth: planted feet onto the floor found from the people, nobody below it.
    pub floor: f64,
    /// Without depth: the adults' mean height, the scene's gauge (per person-frame).
    pub stature: f64,
}

impl Default for Weights {
    fn default() -> Self {
        Self {
            joints: 1.0,
            depth: 0.05,
            smpl: 0.002,
            scale: 1e-4,
            speed: 0.05,
            silhouette: 0.1,
            contact: 0.001,
            slip: 0.01,
            temporal: 0.002,
            range: 1.0,
            floor: 0.01,
            stature: 1.0,
        }
    }
}

impl Weights {
    /// The terms' names, as `--disable` and the energy log spell them.
    pub const NAMES: [&'static str; 12] = [
        "joints",
        "depth",
        "silhouette",
        "smpl",
        "scale",
        "speed",
        "contact",
        "slip",
        "temporal",
        "range",
        "floor",
        "stature",
    ];

    /// The weight of the term called `name`.
    pub fn get(&self, name: &str) -> Option<f64> {
        let mut copy = *self;
        copy.get_mut(name).copied()
    }

    /// The weight of the term called `name`, to change it.
    pub fn get_mut(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "joints" => &mut self.joints,
            "depth" => &mut self.depth,
            "silhouette" => &mut self.silhouette,
            "smpl" => &mut self.smpl,
            "scale" => &mut self.scale,
            "speed" => &mut self.speed,
            "contact" => &mut self.contact,
            "slip" => &mut self.slip,
            "temporal" => &mut self.temporal,
            "range" => &mut self.range,
            "floor" => &mut self.floor,
            "stature" => &mut self.stature,
            _ => return None,
        })
    }
}

/// Softplus log(1 + eˣ) and its derivative, computed without overflow.
pub fn softplus(x: f64) -> (f64, f64) {
    let sigmoid = 1.0 / (1.0 + (-x).exp());
    let value = if x > 30.0 { x } else { x.exp().ln_1p() };
    (value, sigmoid)
}
