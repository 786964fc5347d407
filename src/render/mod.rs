//! The rendering primitives, side by side: each is one kernel that the fit, the exports and the
//! synthetic scenes call, and each will get a GPU (wgpu/WGSL) twin of the same name next to its
//! CPU one, so this list is the table of kernels and their twins.
//!
//! | primitive | file | what it computes |
//! |---|---|---|
//! | z-buffer raster | [`raster`] | per pixel the nearest triangle's depth, mesh label and triangle |
//! | depth fragments | [`fragments`] | one body's covered pixels with triangle and barycentric weights |
//! | mesh edges | [`edges`] | a mesh's edge table with the triangles on each edge (once per mesh) |
//! | outline | [`outline`] | the projected mesh's outline as edge pieces, and hard coverage |
//! | distance band | [`distance`] | per pixel near the outline its nearest piece and squared distance; the way back to the vertices |
//! | soft silhouette | [`soft_silhouette`] | α = S(δ d² / σ) from the distance band |
//!
//! Conventions shared by all: camera frame OpenCV (x right, y down, z forward), metres; pixel
//! (i, j) has its centre at (i + 0.5, j + 0.5) on the grid the intrinsics are for.

pub mod distance;
pub mod edges;
pub mod fragments;
pub mod outline;
mod pixels;
pub mod raster;
pub mod soft_silhouette;
#[cfg(test)]
pub(crate) mod test_meshes;
