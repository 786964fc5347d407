//! How a scene is seen: the camera's rig (height, tilt, roll), its lens and the picture's size.
//!
//! The default view is the one every built-in table was measured with: 1.6 m high, tilted 12°
//! down, no roll, 640×360 at a 60° field of view over the short side. `--hard` scenes draw theirs
//! from the seed instead, over the range of the held-out benchmark: 1.55–3.0 m high; tilted so
//! that a person about 4.5 m away is framed (6–23°, the higher the camera the steeper), ±3° of
//! chance; rolled up to 1° either way; 52–68° of horizontal field of view; 640×360 or 960×540.

use super::rng::{Purpose, Rng};
use super::scene::Rig;
use crate::video::Intrinsics;

/// A scene's camera and picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    pub rig: Rig,
    pub intrinsics: Intrinsics,
    pub width: u32,
    pub height: u32,
}

/// The tallest person a scene frames whole (with the hands over the head some clips raise).
const TALLEST_M: f64 = 2.0;

impl View {
    /// The default rig and lens at a given picture size.
    pub fn standard(width: u32, height: u32) -> Self {
        Self { rig: Rig::DEFAULT, intrinsics: Intrinsics::default_for(width, height), width, height }
    }

    /// The picture size of a `--hard` scene of this seed.
    pub fn drawn_size(seed: u64) -> (u32, u32) {
        let mut rng = Rng::stream(seed, Purpose::View, &[0]);
        if rng.chance(0.5) { (640, 360) } else { (960, 540) }
    }

    /// The rig and lens of a `--hard` scene of this seed, at the picture size given.
    pub fn drawn(seed: u64, width: u32, height: u32) -> Self {
        let mut rng = Rng::stream(seed, Purpose::View, &[1]);
        let height_m = rng.range(1.55, 3.0);
        let hfov = rng.range(52.0, 68.0).to_radians();
        let focal = 0.5 * f64::from(width) / (0.5 * hfov).tan();
        let intrinsics = Intrinsics::from_focal(focal, width, height);
        let roll_deg = rng.range(-1.0, 1.0);
        // Aim at the middle of a person 4.5 m away, then a few degrees of chance; redrawn (at
        // most a few times) until someone can be framed whole somewhere between 2 and 8 m.
        let aim = ((height_m - 0.9) / 4.5).atan().to_degrees();
        let mut view = Self { rig: Rig { height_m, tilt_deg: aim, roll_deg }, intrinsics, width, height };
        for _ in 0..20 {
            let tilt_deg = (aim + 3.0 * rng.normal()).clamp(6.0, 23.0);
            view.rig.tilt_deg = tilt_deg;
            if view.framed_depths().is_some() {
                return view;
            }
        }
        view.rig.tilt_deg = aim.clamp(6.0, 23.0);
        view
    }

    /// Half the vertical field of view, radians.
    fn half_vertical_fov(&self) -> f64 {
        (0.5 * f64::from(self.height) / self.intrinsics.fy).atan()
    }

    /// Half the horizontal field of view, radians.
    pub fn half_horizontal_fov(&self) -> f64 {
        (0.5 * f64::from(self.width) / self.intrinsics.fx).atan()
    }

    /// The distances (metres along the floor, straight ahead) at which a standing person up to
    /// 2 m tall is in the picture from feet to head with 2° to spare, within 2–8 m; `None` when
    /// there are none.
    pub fn framed_depths(&self) -> Option<(f64, f64)> {
        let margin = 2f64.to_radians();
        let (tilt, half) = (self.rig.tilt_deg.to_radians(), self.half_vertical_fov());
        let h = self.rig.height_m;
        // The feet: at most `tilt + half` below the horizon.
        let lowest = tilt + half - margin;
        let mut near: f64 = 2.0;
        let mut far: f64 = 8.0;
        if lowest <= 0.0 {
            return None;
        }
        near = near.max(h / lowest.tan());
        // The head: above the camera it must stay below the picture's top edge, below the camera
        // above it.
        let top = half - tilt - margin;
        if TALLEST_M > h {
            if top <= 0.0 {
                return None;
            }
            near = near.max((TALLEST_M - h) / top.tan());
        } else if top < 0.0 {
            far = far.min((h - TALLEST_M) / (-top).tan());
        }
        (near < far).then_some((near, far))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drawn_views_cover_the_benchmark_range_and_frame_people() {
        let (mut lo_h, mut hi_h, mut lo_t, mut hi_t) = (f64::MAX, 0.0f64, f64::MAX, 0.0f64);
        let mut sizes = std::collections::BTreeSet::new();
        for seed in 0..200 {
            let (w, h) = View::drawn_size(seed);
            sizes.insert((w, h));
            let view = View::drawn(seed, w, h);
            let fov = 2.0 * view.half_horizontal_fov().to_degrees();
            assert!((52.0..68.0).contains(&fov), "seed {seed}: {fov}°");
            assert!(view.rig.roll_deg.abs() <= 1.0 && (6.0..=23.0).contains(&view.rig.tilt_deg));
            assert!(view.framed_depths().is_some(), "seed {seed}: nobody can be framed: {view:?}");
            lo_h = lo_h.min(view.rig.height_m);
            hi_h = hi_h.max(view.rig.height_m);
            lo_t = lo_t.min(view.rig.tilt_deg);
            hi_t = hi_t.max(view.rig.tilt_deg);
        }
        assert!(lo_h < 1.65 && hi_h > 2.9 && lo_t < 8.0 && hi_t > 20.0, "{lo_h} {hi_h} {lo_t} {hi_t}");
        assert_eq!(sizes.len(), 2);
        // The default view's wide lens frames people from 2 m on.
        assert_eq!(View::standard(640, 360).framed_depths(), Some((2.0, 8.0)));
    }
}
