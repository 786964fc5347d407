//! The optimiser's settings: the schedule, RMSprop's constants and each term's knobs.

use super::super::energy::Weights;
use crate::filter::OneEuroParams;

/// Where the floor under the feet comes from when the cache has depth (without depth it is always
/// the people's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FloorFrom {
    /// The plane under everyone's planted feet (`fit::floor`), as without depth: the depth
    /// network's errors cannot bend it. Where the people give no floor (nobody walks) the feet
    /// meet nothing; the scene cloud is then only an output.
    #[default]
    People,
    /// The paper's: contact and slip against the scene cloud the depth gives, gravity from its
    /// RANSAC plane.
    Scene,
}

#[derive(Debug, Clone, PartialEq)]
pub struct OptimizeConfig {
    pub iterations: usize,
    pub learning_rate: f64,
    /// RMSprop's smoothing of squared gradients.
    pub alpha: f64,
    pub momentum: f64,
    /// The learning rate is multiplied by this after every iteration.
    pub decay: f64,
    pub weights: Weights,
    /// Keypoints below this confidence are left out of the baseline's start, of E_joints and of
    /// the planted-foot detection (the reference: 0.5); a cache whose meta.json has a pose
    /// calibration (README "Association") replaces it with that.
    pub min_confidence: f32,
    /// σ of E_joints' robust loss as a fraction of the person's size in the image
    /// (`energy::joints`, `--robust-2d` sets [`super::super::energy::joints::ROBUST_SCALE`]);
    /// `None`: the reference's plain square, the default (see `energy::joints` for why).
    pub joints_robust_scale: Option<f64>,
    /// Erosion of the person masks before the depth term, mask pixels (the reference: 2).
    pub mask_erode_px: i32,
    /// Re-rasterise the bodies for the depth term every this many iterations; in between the
    /// fragments (which pixels each body covers, by which triangle) are kept while the depths
    /// follow the vertices. Bodies move little per iteration; rasterising is costly.
    pub raster_every: usize,
    /// Frames of one person evaluated together; the unit of parallel work and of memory.
    pub chunk_frames: usize,
    /// Energy II starts at this iteration: the scene cloud is built, contact and slip switch on.
    pub scene_from: usize,
    /// The scene cloud is rebuilt from the current depth ranges every this many iterations.
    pub scene_every: usize,
    /// E_speed's steps measured against each person's distance from the camera (`true`, the fit's)
    /// or in metres (the paper's); see `fit::energy::speed`.
    pub speed_relative: bool,
    /// The temporal term starts here, and its 1€-filtered targets are refreshed every
    /// `temporal_every` iterations after (the reference: 50 and 25).
    pub temporal_from: usize,
    pub temporal_every: usize,
    /// The 1€ filter of the temporal term's targets, on vertex positions in metres (the
    /// reference's: 0.001 Hz, β 0.5, 1 Hz), run forward and backward with a constant step.
    pub temporal_filter: OneEuroParams,
    /// ζ: a body's lowest vertex is in contact when within this of the scene, metres.
    pub contact_zeta_m: f64,
    /// Scene points averaged for the contact target (the reference: 32).
    pub contact_neighbours: usize,
    /// With depth: the floor from the people (the default) or the paper's scene cloud.
    pub floor_from: FloorFrom,
    /// A planted foot is in contact with the floor found from the people when within this of it,
    /// metres (wider than ζ: that floor is estimated, not observed).
    pub floor_zeta_m: f64,
    /// The floor found from the people is refitted to the bodies every `scene_every` iterations
    /// (the default); off, it stays as found at the start and follows only the gauge moves (the
    /// bench variant `fixed-floor`: README "The people's floor's tilt, kept as found").
    pub refit_floor: bool,
    /// With depth, whether those refits may also turn the floor (its tilt and roll) to the fitted
    /// bodies' feet; by default they move only its height and the tilt stays the start's, found
    /// from the rays and the verticals in the image: the fitted bodies lean on the depth map, and
    /// a depth map's spatial errors turned the refitted floor by up to 10° (the bench variant
    /// `refit-tilt`: README "The people's floor's tilt, kept as found").
    pub refit_floor_tilt: bool,
    /// With depth, where the tilt is kept (`refit_floor_tilt` off) and the start's feet settle it
    /// without the image's verticals: at `scene_from`, before the floor first holds the feet, its
    /// normal is found again from the bodies energy I has fitted and everyone is resized on it
    /// (`fit::floor::second_look_normal`); off, the start's normal stays (the bench variant
    /// `one-floor-look`).
    pub second_floor_look: bool,
    /// Where the people's floor at the start reads each planted foot's range: at its frame's own
    /// (the default: as each frame's apparent size placed the body), at its person's range
    /// smoothed over time (`fit::range_smoothing`, the image's verticals at a tenth of their
    /// weight: `fit::floor::START_UPRIGHT_FACTOR`), or both, the smoothed reading where the two
    /// floors disagree (`range_smoothing::start_floor`). The bench variants
    /// `smoothed-start-ranges` and `either-start-ranges` run the other two. The default stays
    /// because neither beat it everywhere: smoothed, the hard scenes' start floors were 2.4° off on
    /// average instead of 3.2° (hard seed 80: 2° instead of 25°), the default generator's 1.3°
    /// instead of 0.9°; either way, family seed 3 over 60 frames went from MRPE 65 to 119 mm
    /// (README "The start's feet at smoothed ranges").
    pub start_ranges: crate::fit::range_smoothing::StartRanges,
    /// Where the people give a floor and the cache has depth, the depth term's weight is
    /// multiplied by this: feet on a floor fix each person's distance along their ray, and the
    /// depth map, whose errors vary across the picture, only refines it (the bench variant
    /// `depth-leads` sets 1: README "The people's floor's tilt, kept as found").
    pub depth_weight_on_people_floor: f64,
    /// The camera's height above the floor when the user knows it, metres; where the floor comes
    /// from the people it replaces the stature prior as the scene's gauge.
    pub camera_height_m: Option<f64>,
    /// Softness of the silhouette's edges, pixels² (see `energy::silhouette`).
    pub silhouette_sigma_px2: f64,
    /// Cell side of the coarser mesh the silhouette term draws, metres: its cost grows with the
    /// triangles (about 0.26 µs each per call), and at the working resolution 8 cm still keeps an
    /// IoU of 0.90 with the full body's outline (0.93 at 6 cm for twice the time).
    pub silhouette_cell_m: f64,
    /// The silhouette term reads every this-many-th video frame, with its weight multiplied to
    /// match: it is the costliest term per frame, and what it fixes beyond the depth and joints
    /// terms — size, shape, the limbs' outline — changes slowly over frames (1 = every frame).
    pub silhouette_frame_stride: usize,
    /// People whose mask covers less than this fraction of the grid sit the silhouette term out
    /// (the reference: 0.5 %).
    pub silhouette_min_area: f64,
    /// Cell side of the decimated mesh the fit poses and renders, metres (see
    /// `crate::body::decimate`); 0 poses and renders the model's full mesh.
    pub mesh_cell_m: f64,
    /// Every person starts at this scale, with the baseline's translations multiplied by it
    /// (the same picture, a scene this much larger): a start whose metric scale is wrong, for
    /// robustness experiments (`mocap bench fit --start-scale`). 1 = the baseline's.
    pub start_scale: f64,
    /// On the GPU: bodies posed per pass (chunks are gathered until they reach it). A pass's
    /// posed vertices and their gradients are held on the CPU in between, about 40 KB per body;
    /// the result does not depend on it.
    pub gpu_bodies_per_pass: usize,
}

impl Default for OptimizeConfig {
    fn default() -> Self {
        Self {
            iterations: 250,
            learning_rate: 0.01,
            alpha: 0.5,
            momentum: 0.9,
            decay: 0.99,
            weights: Weights::default(),
            min_confidence: 0.5,
            joints_robust_scale: None,
            mask_erode_px: 2,
            raster_every: 5,
            chunk_frames: 16,
            scene_from: 30,
            scene_every: 10,
            speed_relative: true,
            temporal_from: 50,
            temporal_every: 25,
            temporal_filter: OneEuroParams { min_cutoff_hz: 0.001, beta: 0.5, d_cutoff_hz: 1.0 },
            contact_zeta_m: 0.2,
            contact_neighbours: 32,
            floor_from: FloorFrom::People,
            floor_zeta_m: 0.5,
            refit_floor: true,
            refit_floor_tilt: false,
            second_floor_look: true,
            start_ranges: crate::fit::range_smoothing::StartRanges::AsPlaced,
            depth_weight_on_people_floor: 0.2,
            camera_height_m: None,
            silhouette_sigma_px2: 1.0,
            silhouette_min_area: 0.005,
            silhouette_cell_m: 0.08,
            silhouette_frame_stride: 3,
            mesh_cell_m: crate::body::decimate::DEFAULT_CELL_M,
            start_scale: 1.0,
            gpu_bodies_per_pass: 2048,
        }
    }
}
