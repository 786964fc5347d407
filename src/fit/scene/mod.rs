//! The static scene as one point cloud (DESIGN §1 "Scene"; research/reference-implementation.md
//! §4.2 and §2.9): each frame's background depth in metres, a per-pixel median over time, cleaned
//! of depth discontinuities and back-projected through the depth grid's camera. The contact and
//! slip terms pull feet onto it, and its floor plane gives gravity.
//!
//! Per frame t and depth-grid pixel (u, v), eq. 3 turns the normalised disparity d ∈ [0, 1]
//! (1 = nearest) into metric depth D along the optical axis:
//!
//! ```text
//! 1/D = d · (1/z_near,t − 1/z_far,t) + 1/z_far,t
//! ```
//!
//! [`SceneCloud::build`] runs these steps:
//! 1. **Background samples** ([`Background`]): (t, u, v) counts when no person covers the pixel
//!    after every person of frame t is dilated by [`SceneConfig::person_dilation_px`] mask pixels
//!    (mask edges and the blur of the depth network at a person's outline stay out); masks on
//!    another grid are sampled at depth-pixel centres. This depends on the masks only, so a fit
//!    that rebuilds the cloud as its depth ranges change makes it once ([`SceneCloud::from_background`]).
//! 2. **Temporal median** of D over a pixel's background samples. Pixels never seen as
//!    background are holes (`seen = false`). The median, not the mean, because the per-frame
//!    ranges disagree while the fit runs and the depth network is wrong now and then.
//! 3. **Edge cleanup**: pixels on depth discontinuities are dropped (see [`SceneConfig`]): a
//!    pixel whose depth differs from a 4-neighbour's by a large ratio, or whose inverse depth no
//!    plane through either pair of its neighbours explains, then a dilation of those by
//!    [`SceneConfig::edge_erosion_px`]. Such "flying pixels" mix the depths of a near and a far
//!    surface and would put points in mid-air, where a foot would be pulled onto them.
//! 4. **Hole filling** of the map only (`depth_m`): every pixel not kept gets the median of the
//!    kept (or already filled) pixels in a [`SceneConfig::fill_window_px`] window, repeated until
//!    the map is full. The cloud gets only pixels really seen, as the reference's.
//! 5. **Back-projection** of the kept pixels: X = D · K⁻¹ [u + 0.5, v + 0.5, 1]ᵀ (pixel centres),
//!    camera frame, metres.
//! 6. A **k-d tree** over the points for the contact term's nearest-neighbour queries, and the
//!    **floor plane** by RANSAC ([`FloorConfig`]).
//!
//! Differences to the reference: it back-projects edge pixels too, with their depth replaced by
//! the hole filler's (which puts them on whichever surface dominates the 7×7 window); here they
//! are left out. Its edge test is a Sobel magnitude against 3× the image's mean, a threshold that
//! moves with the image's content and that large gradients on a plane seen at a grazing angle (a
//! far floor) pass as readily as an outline; here the residual test spares planes at any angle
//! and the step test has a fixed meaning (a depth ratio between neighbours). It searches the
//! cloud by brute force; a k-d tree here.
//!
//! One file per step: `background` (steps 1 and 2), `dilate`, `depth_cleanup` (steps 3 and 4),
//! `cloud` (the cloud put together, step 5), `nearest` (the k-d tree's queries) and
//! `floor_plane` (RANSAC, step 6), with `eigen` for the plane fits.

mod background;
mod cloud;
mod depth_cleanup;
mod dilate;
mod eigen;
mod floor_plane;
mod nearest;
#[cfg(test)]
mod test_room;

pub use background::Background;
pub use cloud::SceneCloud;
pub(crate) use eigen::{smallest_eigenvector, symmetric_eigenvalues};
pub use floor_plane::{FloorConfig, Plane};

/// How the cloud is made. Pixel sizes are in pixels of the grid named.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneConfig {
    /// Radius of the square dilation of every person's mask before the rest counts as background,
    /// mask pixels: 2 = a 5 × 5 window, the paper's and the reference's (which erodes the
    /// background mask by as much).
    pub person_dilation_px: usize,
    /// Remove pixels on depth discontinuities (step 3). Off only to see what it removes.
    pub clean_edges: bool,
    /// A pixel is on a discontinuity when |ln D − ln D'| > this for one of its 4-neighbours D'
    /// (0.15: depths more than 16 % apart). A floor seen at a grazing angle changes its log depth
    /// by about z / (h · f) per pixel (camera height h, focal f in grid pixels): 0.15 keeps it up
    /// to 19 m for a camera 1.6 m high on a 160 × 90 grid at 60° (f = 78 px).
    pub edge_step: f64,
    /// A pixel is on a discontinuity when, along x or along y, neither pair of neighbours on one
    /// side extrapolates linearly to its inverse depth within this fraction of it. Inverse depth
    /// is exactly linear in (u, v) over any plane, so planes at any angle and the creases where
    /// two planes meet pass, while a pixel that mixes a near and a far surface fails even when
    /// the step is small. 0.03 catches a half-mixed pixel between depths 6 % apart.
    pub edge_residual: f64,
    /// Radius of the square dilation of the discontinuity pixels before they are removed, depth
    /// pixels (1 = 3 × 3: the neighbours of a mixed pixel often carry some of the other surface).
    pub edge_erosion_px: usize,
    /// Side of the window whose kept pixels fill a hole (odd; the reference: 7).
    pub fill_window_px: usize,
    /// The per-pixel temporal median reads at most this many frames, evenly spread over the
    /// video: a static background needs no more, and the samples (8 bytes per pixel-frame) are
    /// the largest thing the scene holds, so without a cap they would grow with the video.
    pub background_frames: usize,
    /// Number of nearest scene points the contact term averages (the reference: 32); see
    /// [`SceneCloud::nearest_mean`].
    pub k_nearest: usize,
    pub floor: FloorConfig,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            person_dilation_px: 2,
            clean_edges: true,
            edge_step: 0.15,
            edge_residual: 0.03,
            edge_erosion_px: 1,
            fill_window_px: 7,
            background_frames: 128,
            k_nearest: 32,
            floor: FloorConfig::default(),
        }
    }
}
