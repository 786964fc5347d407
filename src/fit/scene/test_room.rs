//! A synthetic room seen by a still camera, with a ball for a person drifting through it: the
//! disparity and masks of an observation cache with known depth, for the scene's tests.

use glam::DVec3;
use ndarray::Array3;

use super::SceneConfig;
use super::floor_plane::SplitMix;
use crate::observe::{FrameDetections, Meta, Observations};
use crate::synth::Rig;
use crate::video::Intrinsics;

pub(super) const W: usize = 160;
pub(super) const H: usize = 90;
pub(super) const T: usize = 30;
/// Sub-samples per pixel side: pixels average the inverse depth of 4 × 4 rays, so a pixel on
/// an object's outline mixes two depths, as a depth network's pixels do.
pub(super) const SUB: usize = 4;
/// The room (world frame: y up, floor y = 0, camera at (0, 1.6, 0) tilted down 12°): the
/// floor, a wall at z = 9 m and a box on the floor, in front of the wall.
pub(super) const WALL_Z: f64 = 9.0;
pub(super) const BOX_MIN: DVec3 = DVec3::new(-1.6, 0.0, 4.0);
pub(super) const BOX_MAX: DVec3 = DVec3::new(-0.6, 0.9, 4.8);
/// A "person": a ball drifting 30 cm sideways over the video, always hiding a core of pixels.
pub(super) const PERSON_RADIUS: f64 = 0.45;

fn person_centre(t: usize) -> DVec3 {
    DVec3::new(-0.15 + 0.3 * t as f64 / (T - 1) as f64, 1.0, 3.0)
}

fn box_hit(c: DVec3, d: DVec3) -> Option<f64> {
    let (mut near, mut far) = (f64::NEG_INFINITY, f64::INFINITY);
    for a in 0..3 {
        if d[a].abs() < 1e-12 {
            if c[a] < BOX_MIN[a] || c[a] > BOX_MAX[a] {
                return None;
            }
            continue;
        }
        let (t1, t2) = ((BOX_MIN[a] - c[a]) / d[a], (BOX_MAX[a] - c[a]) / d[a]);
        near = near.max(t1.min(t2));
        far = far.min(t1.max(t2));
    }
    (far >= near && near > 0.0).then_some(near)
}

fn sphere_hit(c: DVec3, d: DVec3, centre: DVec3, r: f64) -> Option<f64> {
    let oc = c - centre;
    let (a, b, k) = (d.length_squared(), oc.dot(d), oc.length_squared() - r * r);
    let disc = b * b - a * k;
    (disc >= 0.0).then(|| (-b - disc.sqrt()) / a).filter(|s| *s > 0.0)
}

/// Depth along the camera's z of the room along the world ray `d` from `c` (the camera ray
/// has z = 1 in the camera frame, so the ray parameter is the depth).
fn room_depth(c: DVec3, d: DVec3) -> f64 {
    let mut s = f64::INFINITY;
    if d.y < 0.0 {
        s = s.min(-c.y / d.y);
    }
    if d.z > 0.0 {
        s = s.min((WALL_Z - c.z) / d.z);
    }
    box_hit(c, d).map_or(s, |b| s.min(b))
}

/// Distance of a world point from the room's surfaces, metres.
pub(super) fn off_surface(p: DVec3) -> f64 {
    let outside = (BOX_MIN - p).max(p - BOX_MAX).max(DVec3::ZERO).length();
    let inside = (p - BOX_MIN).min(BOX_MAX - p).min_element();
    let to_box = if outside > 0.0 { outside } else { inside };
    p.y.abs().min((p.z - WALL_Z).abs()).min(to_box)
}

pub(super) struct Synthetic {
    pub(super) rig: Rig,
    pub(super) k: Intrinsics,
    pub(super) obs: Observations,
    /// The per-frame ranges the disparity was made with.
    pub(super) ranges: Vec<(f64, f64)>,
    /// [H·W] the room's depth per pixel as a pixel sees it (1 / mean of the rays' 1/z).
    pub(super) room_m: Vec<f64>,
}

pub(super) fn uniform(seed: u64) -> f64 {
    (SplitMix(seed).next() >> 11) as f64 / (1u64 << 53) as f64
}

pub(super) fn synthetic() -> Synthetic {
    let rig = Rig::DEFAULT;
    let k = Intrinsics::default_for(W as u32, H as u32);
    let c = rig.position();
    let to_world = rig.world_to_camera().transpose();
    let rays: Vec<DVec3> = (0..H * W * SUB * SUB)
        .map(|j| {
            let (i, s) = (j / (SUB * SUB), j % (SUB * SUB));
            let x = (i % W) as f64 + ((s % SUB) as f64 + 0.5) / SUB as f64;
            let y = (i / W) as f64 + ((s / SUB) as f64 + 0.5) / SUB as f64;
            to_world * DVec3::new((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0)
        })
        .collect();
    let room: Vec<f64> = rays.iter().map(|d| room_depth(c, *d)).collect();
    let room_m: Vec<f64> =
        room.chunks(SUB * SUB).map(|z| (SUB * SUB) as f64 / z.iter().map(|z| 1.0 / z).sum::<f64>()).collect();
    let ranges: Vec<(f64, f64)> =
        (0..T).map(|t| (1.5 + 0.3 * (0.7 * t as f64).sin(), 11.0 + 1.5 * (0.3 * t as f64).cos())).collect();
    let mut disparity = Array3::<f32>::zeros((T, H, W));
    let mut masks = Array3::<u8>::zeros((T, H, W));
    for t in 0..T {
        let (near, far) = ranges[t];
        for i in 0..H * W {
            let sub = i * SUB * SUB..(i + 1) * SUB * SUB;
            let person = |d: DVec3| sphere_hit(c, d, person_centre(t), PERSON_RADIUS);
            let q = rays[sub.clone()]
                .iter()
                .zip(&room[sub])
                .map(|(d, z)| 1.0 / person(*d).map_or(*z, |p| p.min(*z)))
                .sum::<f64>()
                / (SUB * SUB) as f64;
            // ±0.2 % noise on the inverse depth, different in every frame.
            let q = q * (1.0 + 0.004 * (uniform((t * H * W + i) as u64) - 0.5));
            let d = (q - 1.0 / far) / (1.0 / near - 1.0 / far);
            assert!((0.0..=1.0).contains(&d), "frame {t} pixel {i}: disparity {d} out of range");
            disparity[[t, i / W, i % W]] = d as f32;
            let centre =
                to_world * DVec3::new((i % W) as f64 + 0.5 - k.cx, (i / W) as f64 + 0.5 - k.cy, k.fx);
            masks[[t, i / W, i % W]] = u8::from(person(centre / k.fx).is_some());
        }
    }
    let obs = Observations {
        meta: Meta::new(T, 4 * W as u32, 4 * H as u32, 30.0),
        detections: vec![FrameDetections::default(); T],
        depth: Some(disparity.into()),
        masks: Some(masks.into()),
    };
    Synthetic { rig, k, obs, ranges, room_m }
}

/// The true ranges, except two frames 15 % off (the median ignores them).
pub(super) fn fit_ranges(s: &Synthetic) -> Vec<(f64, f64)> {
    let mut ranges = s.ranges.clone();
    for t in [5, 17] {
        ranges[t] = (ranges[t].0 * 1.15, ranges[t].1 * 1.15);
    }
    ranges
}

pub(super) fn raw() -> SceneConfig {
    SceneConfig { clean_edges: false, ..SceneConfig::default() }
}
