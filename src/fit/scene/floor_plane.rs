//! The floor plane of the scene cloud by RANSAC (step 6 of [`super`]), and the plane type the
//! contact terms and the exports share. Not the floor found from the people's feet without depth:
//! that is `crate::fit::floor`.

use glam::DVec3;

use super::eigen::smallest_eigenvector;

/// The floor by RANSAC: planes through three random points of the cloud, kept when the plane
/// lies below the camera and its upward normal is within `max_tilt_deg` of the camera's up
/// (0, −1, 0); the one with the most points within `inlier_m` wins, refined by least squares on
/// its inliers. Deterministic: a fixed seed and no threads.
#[derive(Debug, Clone, PartialEq)]
pub struct FloorConfig {
    /// Largest angle between the floor's normal and the camera's up, degrees (a camera is rarely
    /// rolled or pitched more than this against the floor).
    pub max_tilt_deg: f64,
    /// Distance from the plane within which a point supports it, metres.
    pub inlier_m: f64,
    /// Number of three-point hypotheses.
    pub hypotheses: usize,
    /// Hypotheses are scored on at most this many points (evenly strided over the cloud); the
    /// winner's inliers are then taken from all points.
    pub score_points: usize,
    /// Fewer inliers than this fraction of the cloud: no floor.
    pub min_inlier_fraction: f64,
    pub seed: u64,
}

impl Default for FloorConfig {
    fn default() -> Self {
        Self {
            max_tilt_deg: 35.0,
            inlier_m: 0.03,
            hypotheses: 256,
            score_points: 4096,
            min_inlier_fraction: 0.05,
            seed: 0x5CE7E,
        }
    }
}

/// A plane n · x + offset = 0 in the camera frame, n unit; as `gt.json`'s floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal pointing up (against gravity), camera frame: about (0, −1, 0) for a level camera.
    pub normal: DVec3,
    /// Metres: the camera's height above the plane when the normal points up.
    pub offset: f64,
}

impl Plane {
    /// Signed distance of `p` above the plane (along the normal), metres.
    pub fn height(&self, p: DVec3) -> f64 {
        self.normal.dot(p) + self.offset
    }

    /// The least-squares plane (total least squares: the centroid and the direction of least
    /// variance), its normal towards camera up; `None` for fewer than three points.
    pub fn fit(points: &[DVec3]) -> Option<Plane> {
        if points.len() < 3 {
            return None;
        }
        let centroid = points.iter().sum::<DVec3>() / points.len() as f64;
        let mut c = [[0.0; 3]; 3];
        for p in points {
            let d = (*p - centroid).to_array();
            for (i, row) in c.iter_mut().enumerate() {
                for (j, v) in row.iter_mut().enumerate() {
                    *v += d[i] * d[j];
                }
            }
        }
        let mut normal = smallest_eigenvector(c);
        if normal.dot(DVec3::NEG_Y) < 0.0 {
            normal = -normal;
        }
        Some(Plane { normal, offset: -normal.dot(centroid) })
    }
}

/// SplitMix64: a tiny deterministic generator for RANSAC's samples.
pub(super) struct SplitMix(pub(super) u64);

impl SplitMix {
    pub(super) fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in 0..n (n > 0), by the multiply-shift method.
    fn below(&mut self, n: usize) -> usize {
        ((u128::from(self.next()) * n as u128) >> 64) as usize
    }
}

/// Step 6: the floor by RANSAC (see [`FloorConfig`]).
pub(super) fn fit_floor(points: &[DVec3], config: &FloorConfig) -> Option<Plane> {
    if points.len() < 3 {
        return None;
    }
    let min_cos = config.max_tilt_deg.to_radians().cos();
    let stride = points.len().div_ceil(config.score_points.max(1));
    let scored: Vec<DVec3> = points.iter().step_by(stride).copied().collect();
    let count = |plane: &Plane, among: &[DVec3]| {
        among.iter().filter(|p| plane.height(**p).abs() < config.inlier_m).count()
    };
    let mut rng = SplitMix(config.seed);
    let mut best: Option<(usize, Plane)> = None;
    for _ in 0..config.hypotheses {
        let [a, b, c] = [0; 3].map(|_| points[rng.below(points.len())]);
        let cross = (b - a).cross(c - a);
        let Some(mut normal) = cross.try_normalize() else { continue };
        if normal.dot(DVec3::NEG_Y) < 0.0 {
            normal = -normal;
        }
        let plane = Plane { normal, offset: -normal.dot(a) };
        // The floor is below the camera: the camera (the origin) is above it.
        if normal.dot(DVec3::NEG_Y) < min_cos || plane.offset <= 0.0 {
            continue;
        }
        let n = count(&plane, &scored);
        if best.is_none_or(|(m, _)| n > m) {
            best = Some((n, plane));
        }
    }
    let (_, mut plane) = best?;
    // Least squares on the inliers, twice: the second pass takes the inliers of the refined plane.
    for _ in 0..2 {
        let inliers: Vec<DVec3> =
            points.iter().filter(|p| plane.height(**p).abs() < config.inlier_m).copied().collect();
        plane = Plane::fit(&inliers)?;
    }
    let support = count(&plane, points) as f64 / points.len() as f64;
    let level = plane.normal.dot(DVec3::NEG_Y) >= min_cos && plane.offset > 0.0;
    (level && support >= config.min_inlier_fraction).then_some(plane)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::scene::SceneConfig;
    use crate::fit::scene::cloud::SceneCloud;
    use crate::fit::scene::test_room::{fit_ranges, synthetic};

    #[test]
    fn the_floor_is_found_within_a_degree_and_a_centimetre() {
        let s = synthetic();
        let cloud = SceneCloud::build(&s.obs, &fit_ranges(&s), &s.k, &SceneConfig::default()).unwrap();
        let floor = cloud.floor_plane().expect("a floor");
        let up = s.rig.world_to_camera() * DVec3::Y;
        let angle = floor.normal.angle_between(up).to_degrees();
        assert!(angle < 1.0, "normal {} vs {up}: {angle}°", floor.normal);
        assert!((floor.offset - s.rig.height_m).abs() < 0.01, "offset {}", floor.offset);
        assert!((cloud.gravity() + floor.normal).length() < 1e-12);
        // The same points give the same plane (fixed seed, no threads).
        let again = SceneCloud::build(&s.obs, &fit_ranges(&s), &s.k, &SceneConfig::default()).unwrap();
        assert_eq!(again.floor_plane(), Some(floor));
    }

    #[test]
    fn a_wall_alone_is_no_floor() {
        let wall: Vec<DVec3> = (0..400)
            .map(|i| DVec3::new((i % 20) as f64 * 0.1 - 1.0, (i / 20) as f64 * 0.1 - 1.0, 5.0))
            .collect();
        assert_eq!(fit_floor(&wall, &FloorConfig::default()), None);
        // The same points as a level floor 1.2 m below the camera.
        let floor: Vec<DVec3> = wall.iter().map(|p| DVec3::new(p.x, 1.2, p.y + 4.0)).collect();
        let plane = fit_floor(&floor, &FloorConfig::default()).unwrap();
        assert!((plane.normal - DVec3::NEG_Y).length() < 1e-9 && (plane.offset - 1.2).abs() < 1e-9);
        // A ceiling (above the camera) is not a floor either.
        let ceiling: Vec<DVec3> = floor.iter().map(|p| DVec3::new(p.x, -1.2, p.z)).collect();
        assert_eq!(fit_floor(&ceiling, &FloorConfig::default()), None);
    }
}
