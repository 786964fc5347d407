//! Motion from real captures: DeepMimic's motion-capture clips (walk, run, jump, turns, a spin,
//! two dances), retargeted onto the body model's joints by `scripts/motions/deepmimic_to_smpl.py`
//! and built into the binary from `assets/motions/` (source and licence in its README).
//!
//! A clip gives, at any time, the root's position (metres of the captured humanoid) and 24
//! joint rotations, the first global. Looping clips are chained: each repetition starts where the
//! last one ended, turned by the heading the clip turns, so a walk goes on and a turn goes round
//! (every clip kept loops; the converter keeps no other). Between samples positions are
//! interpolated linearly and rotations along the shortest arc.

use std::sync::OnceLock;

use std::f64::consts::{PI, TAU};

use glam::{DMat3, DQuat, DVec2, DVec3};
use serde::Deserialize;

use crate::body::NUM_POSE_PARAMS;
use crate::body::rotation::{axis_angle, rodrigues};

/// The clips, as `assets/motions/NAME.json`: walk, run, jump, turn_left, turn_right, spin,
/// dance_a, dance_b.
const CLIP_FILES: [&str; 8] = [
    include_str!("../../assets/motions/walk.json"),
    include_str!("../../assets/motions/run.json"),
    include_str!("../../assets/motions/jump.json"),
    include_str!("../../assets/motions/turn_left.json"),
    include_str!("../../assets/motions/turn_right.json"),
    include_str!("../../assets/motions/spin.json"),
    include_str!("../../assets/motions/dance_a.json"),
    include_str!("../../assets/motions/dance_b.json"),
];

#[derive(Debug, Deserialize)]
struct ClipFile {
    format: String,
    name: String,
    leg_m: f64,
    #[serde(rename = "loop")]
    looped: bool,
    times_s: Vec<f64>,
    root_m: Vec<[f64; 3]>,
    pose: Vec<Vec<f64>>,
}

/// One captured clip, ready to sample. Each frame's root is split into its heading (unwrapped
/// over the clip), its place on the ground, its height and its lean (the orientation left after
/// the heading), which takes the first rotation's place in the pose.
#[derive(Debug)]
pub struct Clip {
    pub name: String,
    /// The captured humanoid's hip-to-ankle length: a body with legs k times as long covers
    /// k times the ground.
    pub leg_m: f64,
    times_s: Vec<f64>,
    yaw: Vec<f64>,
    ground: Vec<DVec2>,
    height_m: Vec<f64>,
    rotations: Vec<Vec<DQuat>>,
    /// The heading turned and the ground covered by one repetition, as the horizontal rigid
    /// motion that takes the first frame's root to the last's.
    cycle_yaw: f64,
    cycle_shift: DVec2,
    /// A capture's last frame is not quite its first: per joint the rotation from the last
    /// frame's to the first's (and the height's difference), spread evenly over the cycle so
    /// that repetitions join without a jump.
    seam: Vec<DQuat>,
    seam_height_m: f64,
}

/// A sample of a clip: the root's position and heading on the ground, its height, and the
/// pose whose first rotation is the root's lean (what remains of its orientation after the
/// heading).
#[derive(Debug, Clone)]
pub struct ClipSample {
    pub ground: DVec2,
    pub yaw: f64,
    pub height_m: f64,
    pub pose: Vec<f64>,
}

/// All clips, parsed once.
pub fn clips() -> &'static [Clip] {
    static CLIPS: OnceLock<Vec<Clip>> = OnceLock::new();
    CLIPS.get_or_init(|| {
        CLIP_FILES
            .iter()
            .map(|text| {
                let file: ClipFile = serde_json::from_str(text).expect("assets/motions clips are valid");
                Clip::new(file)
            })
            .collect()
    })
}

/// The clip called `name`.
pub fn clip(name: &str) -> Option<&'static Clip> {
    clips().iter().find(|c| c.name == name)
}

/// Heading of a root orientation: the angle about +y of its forward (+z) axis on the ground.
fn heading(root: &DMat3) -> f64 {
    let forward = *root * DVec3::Z;
    forward.x.atan2(forward.z)
}

impl Clip {
    fn new(file: ClipFile) -> Self {
        assert_eq!(file.format, "mocap-motion-clip");
        assert!(file.looped, "{}: clips are chained, so they must loop", file.name);
        let n = file.times_s.len();
        assert!(n >= 2 && file.root_m.len() == n && file.pose.len() == n);
        let mut yaw: Vec<f64> = Vec::with_capacity(n);
        let mut rotations: Vec<Vec<DQuat>> = Vec::with_capacity(n);
        for p in &file.pose {
            assert_eq!(p.len(), NUM_POSE_PARAMS);
            let mut frame: Vec<DQuat> =
                p.chunks(3).map(|r| DQuat::from_mat3(&rodrigues(DVec3::new(r[0], r[1], r[2])))).collect();
            let global = DMat3::from_quat(frame[0]);
            let mut heading = heading(&global);
            if let Some(&previous) = yaw.last() {
                // Unwrapped: the nearest turn to the previous frame's heading.
                heading = previous + (heading - previous + PI).rem_euclid(TAU) - PI;
            }
            frame[0] = DQuat::from_mat3(&(DMat3::from_rotation_y(-heading) * global));
            yaw.push(heading);
            rotations.push(frame);
        }
        let ground: Vec<DVec2> = file.root_m.iter().map(|p| DVec2::new(p[0], p[2])).collect();
        let height_m: Vec<f64> = file.root_m.iter().map(|p| p[1]).collect();
        let last = n - 1;
        let cycle_yaw = yaw[last] - yaw[0];
        let cycle_shift = ground[last] - rotate(ground[0], cycle_yaw);
        let seam =
            rotations[0].iter().zip(&rotations[last]).map(|(first, end)| *first * end.inverse()).collect();
        Self {
            name: file.name,
            leg_m: file.leg_m,
            times_s: file.times_s,
            seam_height_m: height_m[0] - height_m[last],
            yaw,
            ground,
            height_m,
            rotations,
            cycle_yaw,
            cycle_shift,
            seam,
        }
    }

    /// One play-through, seconds.
    pub fn duration_s(&self) -> f64 {
        *self.times_s.last().expect("clips have frames")
    }

    /// The clip at `t_s` seconds, relative to its start: ground position and heading relative to
    /// the first frame's (the first frame stands at the origin facing +z).
    pub fn sample(&self, t_s: f64) -> ClipSample {
        let period = self.duration_s();
        let repetitions = (t_s / period).floor().max(0.0);
        let local = t_s - repetitions * period;
        let n = self.times_s.len();
        let i = self.times_s.partition_point(|&t| t <= local).clamp(1, n - 1) - 1;
        let w =
            ((local - self.times_s[i]) / (self.times_s[i + 1] - self.times_s[i]).max(1e-9)).clamp(0.0, 1.0);
        let through = (local / period).clamp(0.0, 1.0);
        let pose: Vec<f64> = self.rotations[i]
            .iter()
            .zip(&self.rotations[i + 1])
            .zip(&self.seam)
            .flat_map(|((a, b), seam)| {
                let q = DQuat::IDENTITY.slerp(*seam, through) * a.slerp(*b, w);
                axis_angle(&DMat3::from_quat(q)).to_array()
            })
            .collect();
        let mut ground = self.ground[i].lerp(self.ground[i + 1], w);
        let mut yaw = self.yaw[i] + w * (self.yaw[i + 1] - self.yaw[i]);
        let height_m =
            self.height_m[i] + w * (self.height_m[i + 1] - self.height_m[i]) + through * self.seam_height_m;
        // Chain the repetitions: k times the cycle's rigid motion.
        for _ in 0..repetitions as usize {
            ground = rotate(ground, self.cycle_yaw) + self.cycle_shift;
            yaw += self.cycle_yaw;
        }
        // Relative to the first frame: its root on the origin, its heading zero.
        ClipSample {
            ground: rotate(ground - self.ground[0], -self.yaw[0]),
            yaw: yaw - self.yaw[0],
            height_m,
            pose,
        }
    }
}

/// A ground point (x, z) turned by `yaw` about +y.
pub fn rotate(v: DVec2, yaw: f64) -> DVec2 {
    // A rotation by `yaw` about +y takes (x, z) to (x cos + z sin, −x sin + z cos).
    let (s, c) = yaw.sin_cos();
    DVec2::new(v.x * c + v.y * s, -v.x * s + v.y * c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_clip_parses_and_starts_at_the_origin_facing_forward() {
        let names = ["walk", "run", "jump", "turn_left", "turn_right", "spin", "dance_a", "dance_b"];
        assert_eq!(clips().len(), names.len());
        for name in names {
            let c = clip(name).unwrap();
            let s = c.sample(0.0);
            assert!(s.ground.length() < 1e-9 && s.yaw.abs() < 1e-9, "{name}: {s:?}");
            assert!((0.5..1.1).contains(&s.height_m), "{name}: pelvis {} m", s.height_m);
            assert!(c.duration_s() > 0.5, "{name}");
        }
    }

    #[test]
    fn the_walk_goes_on_forwards_without_a_jump_between_repetitions() {
        let walk = clip("walk").unwrap();
        let period = walk.duration_s();
        // Five repetitions: about 1 m/s straight ahead (+z), continuous at every seam.
        let end = walk.sample(5.0 * period);
        let speed = end.ground.y / (5.0 * period);
        assert!((0.8..1.3).contains(&speed) && end.ground.x.abs() < 0.25 * end.ground.y, "{end:?}");
        for k in 1..5 {
            let seam = k as f64 * period;
            let (a, b) = (walk.sample(seam - 1e-3), walk.sample(seam + 1e-3));
            assert!((a.ground - b.ground).length() < 0.01, "seam {k}: {:?} {:?}", a.ground, b.ground);
            assert!((a.yaw - b.yaw).abs() < 0.01, "seam {k}");
            let pose_step: f64 = a.pose.iter().zip(&b.pose).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
            assert!(pose_step < 0.05, "seam {k}: a joint jumps {pose_step} rad");
        }
    }

    #[test]
    fn a_turn_goes_round_and_a_run_is_fast() {
        let turn = clip("turn_left").unwrap();
        let later = turn.sample(4.0 * turn.duration_s());
        // Left (towards +x when facing +z) and turning: the heading grows.
        assert!(later.yaw > 1.0 && later.ground.x > 0.5, "{later:?}");
        let run = clip("run").unwrap();
        let fast = run.sample(2.0 * run.duration_s());
        assert!(fast.ground.y / (2.0 * run.duration_s()) > 2.5, "runs: {fast:?}");
    }
}
