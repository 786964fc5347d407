//! The floor as points for `scene.ply`: a regular grid on the fitted plane under where the people
//! went, so a viewer shows the ground they stand on beside (or, without depth, instead of) the
//! scene cloud.

use glam::DVec3;

use super::Floor;

/// Grid step, metres: fine enough to read as a surface in a point viewer.
const SPACING_M: f64 = 0.05;
/// Floor shown beyond the outermost person, metres.
const MARGIN_M: f64 = 0.75;
/// At most this many points: a long walk gets a coarser grid rather than a huge file.
const MAX_POINTS: usize = 250_000;

/// The patch's colour in scene.ply (a neutral grey-blue, apart from the height colours).
pub const FLOOR_COLOR: [u8; 3] = [140, 150, 175];

/// Grid points on `floor` (camera frame, metres) covering the footprint of `around` (e.g. the
/// people's pelvises) projected onto it, plus a margin; empty when `around` is empty or the
/// floor is not a unit normal with finite numbers.
pub fn floor_patch(floor: &Floor, around: &[DVec3]) -> Vec<DVec3> {
    let normal = DVec3::from_array(floor.normal);
    if around.is_empty()
        || !normal.is_finite()
        || !floor.offset.is_finite()
        || (normal.length() - 1.0).abs() > 1e-6
    {
        return Vec::new();
    }
    // In-plane axes: camera x made perpendicular to the normal, and the normal × it.
    let u = (DVec3::X - normal * normal.x).try_normalize().unwrap_or(DVec3::Z);
    let v = normal.cross(u);
    let origin = -floor.offset * normal; // the foot of the camera on the plane
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in around.iter().filter(|p| p.is_finite()) {
        let d = *p - origin;
        for (k, axis) in [u, v].iter().enumerate() {
            lo[k] = lo[k].min(d.dot(*axis) - MARGIN_M);
            hi[k] = hi[k].max(d.dot(*axis) + MARGIN_M);
        }
    }
    if !(lo[0] < hi[0] && lo[1] < hi[1]) {
        return Vec::new();
    }
    let area = (hi[0] - lo[0]) * (hi[1] - lo[1]);
    let spacing = SPACING_M.max((area / MAX_POINTS as f64).sqrt());
    let steps = |k: usize| ((hi[k] - lo[k]) / spacing).floor() as usize + 1;
    let (nu, nv) = (steps(0), steps(1));
    let mut points = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            points.push(origin + u * (lo[0] + i as f64 * spacing) + v * (lo[1] + j as f64 * spacing));
        }
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tilted_floor() -> Floor {
        let tilt = 20f64.to_radians();
        Floor { normal: [0.0, -tilt.cos(), -tilt.sin()], offset: 2.0 }
    }

    #[test]
    fn the_patch_lies_on_the_floor_under_the_people() {
        let floor = tilted_floor();
        let n = DVec3::from_array(floor.normal);
        let people = [DVec3::new(-1.0, 1.0, 4.0), DVec3::new(1.5, 1.2, 7.0)];
        let patch = floor_patch(&floor, &people);
        assert!(patch.len() > 1000, "{} points", patch.len());
        for p in &patch {
            assert!((n.dot(*p) + floor.offset).abs() < 1e-9);
        }
        // Every person stands over the patch: their foot on the plane is within a grid step of it.
        for person in &people {
            let foot = *person - n * (n.dot(*person) + floor.offset);
            let nearest = patch.iter().map(|p| p.distance(foot)).fold(f64::INFINITY, f64::min);
            assert!(nearest < SPACING_M, "{nearest}");
        }
    }

    #[test]
    fn a_huge_footprint_gets_a_coarser_grid_not_more_points() {
        let people = [DVec3::new(-500.0, 1.0, 4.0), DVec3::new(500.0, 1.0, 900.0)];
        let patch = floor_patch(&tilted_floor(), &people);
        assert!(!patch.is_empty() && patch.len() <= MAX_POINTS + 2 * 2000, "{}", patch.len());
    }

    #[test]
    fn nothing_without_people_or_with_a_broken_floor() {
        assert!(floor_patch(&tilted_floor(), &[]).is_empty());
        let bad = Floor { normal: [f64::NAN, -1.0, 0.0], offset: 2.0 };
        assert!(floor_patch(&bad, &[DVec3::new(0.0, 1.0, 4.0)]).is_empty());
    }
}
