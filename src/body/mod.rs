//! Body models in the SMPL layout: the file, linear blend skinning with analytic gradients, and
//! the joint sets the other stages read.
//!
//! A body is Ṽ = s · LBS(θ, β) + Γ: β shape coefficients, θ 72 axis-angle pose values, s the
//! person's scale, Γ the translation. The model's canonical frame is y-up, facing +z, the body's
//! left at +x (SMPL's); metres.

pub mod decimate;
mod error;
mod file;
pub mod ik;
mod joints;
mod lbs;
mod model;
mod obj;
mod poses;
pub mod rotation;
pub mod synthetic;

pub use decimate::{DEFAULT_CELL_M, RenderMesh, cell_for_target, decimate, decimate_to};
pub use error::BodyError;
pub use file::{DEFAULT_NUM_BETAS, NpzPrecision};
pub use ik::{IkError, IkSolution, IkSolver, Landmarks};
pub use joints::{COCO17_NAMES, JointSet, MUPOTS17_NAMES, PointSource, SMPL_JOINT_NAMES, foot_vertices};
pub(crate) use lbs::{Accumulators, Kinematics};
pub use lbs::{BodyGradient, BodyParams, CHUNK, PosedBody, ShapedRest, Vertices};
pub use model::{BodyModel, NUM_JOINTS, NUM_POSE_FEATURES, NUM_POSE_PARAMS, Preset, SparseRows};
pub use obj::write_obj;
pub use poses::{POSE_NAMES, named_pose};
