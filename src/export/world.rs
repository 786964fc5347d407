//! The world frame of every export (DESIGN §3.3): origin on the floor straight below the camera
//! centre, +Y up along the floor's normal, −Z the camera's forward direction laid onto the floor,
//! +X to the right (right-handed, as glTF and Blender after import); metres. Without a floor the
//! world is the camera frame turned upright (x right, y up, z backwards, origin at the camera), so
//! an export still opens the right way up for a level camera.

use glam::{DMat3, DVec3};

use super::Floor;
use crate::body::rotation::{axis_angle, rodrigues};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldFrame {
    /// Rows: the world's X, Y, Z axes in camera coordinates, so `world = rotation · (camera − origin)`.
    pub rotation: DMat3,
    /// The world's origin in camera coordinates (the floor point below the camera).
    pub origin: DVec3,
    /// Whether it came from a floor (else: the camera frame turned upright).
    pub on_floor: bool,
}

impl WorldFrame {
    pub fn new(floor: Option<&Floor>) -> Self {
        let upright = Self {
            rotation: DMat3::from_diagonal(DVec3::new(1.0, -1.0, -1.0)),
            origin: DVec3::ZERO,
            on_floor: false,
        };
        let Some(floor) = floor else { return upright };
        let up = DVec3::from_array(floor.normal);
        if !up.is_finite() || !floor.offset.is_finite() || (up.length() - 1.0).abs() > 1e-6 {
            return upright;
        }
        // Forward on the floor; a camera looking straight down keeps its own "up the image" as forward.
        let forward =
            (DVec3::Z - up * up.z).try_normalize().unwrap_or_else(|| (DVec3::NEG_Y - up * -up.y).normalize());
        let z = -forward;
        let x = up.cross(z);
        Self { rotation: DMat3::from_cols(x, up, z).transpose(), origin: -floor.offset * up, on_floor: true }
    }

    /// A camera-frame point in the world.
    pub fn point(&self, p: DVec3) -> DVec3 {
        self.rotation * (p - self.origin)
    }

    /// The camera centre in the world.
    pub fn camera_position(&self) -> DVec3 {
        self.point(DVec3::ZERO)
    }

    /// The camera's orientation in the world with glTF's camera axes (looking down −Z, +Y up the
    /// image): the columns are the camera's right, up and backward directions in world coordinates.
    pub fn camera_orientation(&self) -> DMat3 {
        self.rotation * DMat3::from_diagonal(DVec3::new(1.0, -1.0, -1.0))
    }

    /// A body's global orientation (axis-angle, camera frame) and translation Γ (the model's
    /// Ṽ = s·v + Γ, the root turning about its rest joint `root_rest` at the body's β) for the
    /// same body placed in the world.
    pub fn body(&self, global: DVec3, transl: DVec3, scale: f64, root_rest: DVec3) -> (DVec3, DVec3) {
        let rotated = axis_angle(&(self.rotation * rodrigues(global)));
        // The pelvis at s·J₀ + Γ must land on its world position.
        let pelvis = self.point(root_rest * scale + transl);
        (rotated, pelvis - root_rest * scale)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn floor(tilt_deg: f64, roll_deg: f64, height: f64) -> Floor {
        let (t, r) = (tilt_deg.to_radians(), roll_deg.to_radians());
        // Up for a level camera is −y; tilting down turns it towards −z, rolling towards +x.
        let up = DVec3::new(r.sin() * t.cos(), -r.cos() * t.cos(), -t.sin()).normalize();
        Floor { normal: up.to_array(), offset: height }
    }

    #[test]
    fn the_floor_is_y_zero_and_the_camera_stands_above_the_origin() {
        let f = floor(20.0, 3.0, 2.5);
        let world = WorldFrame::new(Some(&f));
        let n = DVec3::from_array(f.normal);
        assert!(world.camera_position().distance(DVec3::new(0.0, 2.5, 0.0)) < 1e-12);
        // Points on the floor have y = 0; the rotation is proper.
        let on_floor = world.origin + n.any_orthonormal_vector() * 3.0;
        assert!(world.point(on_floor).y.abs() < 1e-12);
        assert!((world.rotation.determinant() - 1.0).abs() < 1e-12);
        // The camera looks along −Z (and down): its forward axis has no +Z and a negative Y.
        let forward = world.rotation * DVec3::Z;
        assert!(forward.z < 0.0 && forward.y < 0.0 && forward.x.abs() < 1e-12, "{forward}");
        // glTF's camera looks down its −Z: the orientation maps it onto that forward direction.
        assert!((world.camera_orientation() * DVec3::NEG_Z).distance(forward) < 1e-12);
    }

    #[test]
    fn a_body_moved_into_the_world_is_the_same_body() {
        let world = WorldFrame::new(Some(&floor(15.0, -2.0, 1.8)));
        let (global, transl, scale, root) =
            (DVec3::new(2.9, 0.1, -0.2), DVec3::new(0.4, 0.9, 4.0), 1.07, DVec3::new(0.0, -0.22, 0.03));
        let (g, t) = world.body(global, transl, scale, root);
        // A point of the body: s·(R(x − J₀) + J₀) + Γ, in the camera, then in the world.
        let x = DVec3::new(0.1, 0.5, -0.05);
        let camera = (rodrigues(global) * (x - root) + root) * scale + transl;
        let in_world = (rodrigues(g) * (x - root) + root) * scale + t;
        assert!(world.point(camera).distance(in_world) < 1e-9);
    }

    #[test]
    fn without_a_floor_the_camera_frame_stands_upright() {
        let world = WorldFrame::new(None);
        assert!(!world.on_floor);
        assert_eq!(world.point(DVec3::new(1.0, 2.0, 3.0)), DVec3::new(1.0, -2.0, -3.0));
    }
}
