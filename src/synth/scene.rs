//! The named scenes: a room (floor, walls, a box, steps), a camera on a tripod and people of
//! different sizes with their paths. World frame: y up, the floor is y = 0, the camera stands at
//! x = 0, z = 0 looking along +z and tilted down.

use glam::{DMat3, DVec3};

use super::SynthError;
use super::rng::{Purpose, Rng};
use super::view::View;

/// Where a person goes.
#[derive(Debug, Clone)]
pub enum Path {
    /// Walks along the polyline (world x, z) and back, at `speed` m/s.
    Walk { waypoints: Vec<(f64, f64)>, speed: f64 },
    /// Stands at (x, z) facing `yaw` (radians about +y; 0 faces +z, π faces the camera).
    Stand { at: (f64, f64), yaw: f64 },
    /// Performs a captured clip (a name in `assets/motions`), setting out facing `yaw` from
    /// `time_offset_s` into it, the whole performance centred on (x, z).
    Capture { clip: &'static str, at: (f64, f64), yaw: f64, time_offset_s: f64 },
}

#[derive(Debug, Clone)]
pub struct PersonSpec {
    /// A preset of the open body model (`mocap body info` lists them).
    pub preset: &'static str,
    pub path: Path,
    /// Frames into the walk at frame 0, so people are not in step.
    pub phase_offset_m: f64,
    /// The person's standing height, when the scene sets it (the preset's, within ±3 %, when
    /// not).
    pub height_m: Option<f64>,
}

/// A static box-shaped piece of the room, world coordinates.
#[derive(Debug, Clone, Copy)]
pub struct Block {
    pub min: DVec3,
    pub max: DVec3,
    pub colour: [u8; 3],
}

#[derive(Debug, Clone)]
pub struct SceneSpec {
    pub name: &'static str,
    pub people: Vec<PersonSpec>,
    pub blocks: Vec<Block>,
}

/// The camera rig: position in the world, a downward tilt and a roll about the optical axis;
/// OpenCV axes in the camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rig {
    pub height_m: f64,
    pub tilt_deg: f64,
    pub roll_deg: f64,
}

impl Rig {
    pub const DEFAULT: Self = Self { height_m: 1.6, tilt_deg: 12.0, roll_deg: 0.0 };

    pub fn position(&self) -> DVec3 {
        DVec3::new(0.0, self.height_m, 0.0)
    }

    /// World → camera rotation: rows are the camera's x (right), y (down), z (forward) axes in
    /// world coordinates. Looking along +z with y up, the camera's right is world −x.
    pub fn world_to_camera(&self) -> DMat3 {
        let t = self.tilt_deg.to_radians();
        let forward = DVec3::new(0.0, -t.sin(), t.cos());
        let down = DVec3::new(0.0, -t.cos(), -t.sin());
        let right = down.cross(forward);
        let level = DMat3::from_cols(right, down, forward).transpose();
        if self.roll_deg == 0.0 { level } else { DMat3::from_rotation_z(self.roll_deg.to_radians()) * level }
    }

    pub fn to_camera(&self, p: DVec3) -> DVec3 {
        self.world_to_camera() * (p - self.position())
    }
}

pub const SCENE_NAMES: [&str; 4] = ["family", "crowd", "static", "captured"];

fn room() -> Vec<Block> {
    let wall = [200, 195, 185];
    vec![
        // Floor, back wall and side walls: every ray of the camera meets one of them.
        Block { min: DVec3::new(-6.0, -0.1, 0.0), max: DVec3::new(6.0, 0.0, 10.0), colour: [150, 140, 125] },
        Block { min: DVec3::new(-6.0, 0.0, 10.0), max: DVec3::new(6.0, 6.0, 10.2), colour: wall },
        Block { min: DVec3::new(-6.2, 0.0, 0.0), max: DVec3::new(-6.0, 6.0, 10.0), colour: wall },
        Block { min: DVec3::new(6.0, 0.0, 0.0), max: DVec3::new(6.2, 6.0, 10.0), colour: wall },
        // Furniture for depth structure: a box on the left, three steps on the right.
        Block { min: DVec3::new(-3.4, 0.0, 6.5), max: DVec3::new(-2.4, 0.8, 7.5), colour: [120, 90, 60] },
        Block { min: DVec3::new(2.8, 0.0, 7.0), max: DVec3::new(4.2, 0.2, 8.5), colour: [110, 120, 140] },
        Block { min: DVec3::new(2.8, 0.0, 7.5), max: DVec3::new(4.2, 0.4, 8.5), colour: [110, 120, 140] },
        Block { min: DVec3::new(2.8, 0.0, 8.0), max: DVec3::new(4.2, 0.6, 8.5), colour: [110, 120, 140] },
    ]
}

/// The scene called `name`; "captured" draws its people from the seed and places them where
/// `view` frames them whole.
pub fn scene(name: &str, seed: u64, view: &View) -> Result<SceneSpec, SynthError> {
    let walk = |points: &[(f64, f64)], speed: f64| Path::Walk { waypoints: points.to_vec(), speed };
    let people = match name {
        // Two adults crossing behind a child who walks across in front of them.
        "family" => vec![
            PersonSpec {
                preset: "adult_male",
                path: walk(&[(-2.0, 5.0), (2.0, 4.0)], 1.1),
                phase_offset_m: 0.0,
                height_m: None,
            },
            PersonSpec {
                preset: "adult_female",
                path: walk(&[(2.0, 5.2), (-2.0, 3.8)], 1.0),
                phase_offset_m: 0.4,
                height_m: None,
            },
            PersonSpec {
                preset: "girl_6y",
                path: walk(&[(-1.2, 2.7), (1.2, 3.0)], 0.7),
                phase_offset_m: 0.8,
                height_m: None,
            },
        ],
        // Five people of all sizes on crossing paths; the toddler stays near the front.
        "crowd" => vec![
            PersonSpec {
                preset: "adult_male",
                path: walk(&[(-2.2, 5.6), (2.2, 6.0)], 1.2),
                phase_offset_m: 0.0,
                height_m: None,
            },
            PersonSpec {
                preset: "adult_female",
                path: walk(&[(2.0, 4.2), (-2.0, 5.2)], 1.0),
                phase_offset_m: 1.0,
                height_m: None,
            },
            PersonSpec {
                preset: "boy_14y",
                path: walk(&[(-1.5, 3.4), (1.6, 5.4)], 1.1),
                phase_offset_m: 0.3,
                height_m: None,
            },
            PersonSpec {
                preset: "child_10y",
                path: walk(&[(1.4, 2.9), (-1.4, 3.6)], 0.9),
                phase_offset_m: 0.6,
                height_m: None,
            },
            PersonSpec {
                preset: "toddler_3y",
                path: walk(&[(-0.7, 2.4), (0.6, 2.6)], 0.5),
                phase_offset_m: 0.2,
                height_m: None,
            },
        ],
        // People standing still at different depths, facing the camera.
        "static" => vec![
            PersonSpec {
                preset: "adult_female",
                path: Path::Stand { at: (-1.0, 4.0), yaw: std::f64::consts::PI },
                phase_offset_m: 0.0,
                height_m: None,
            },
            PersonSpec {
                preset: "boy_6y",
                path: Path::Stand { at: (0.6, 3.0), yaw: std::f64::consts::PI * 0.9 },
                phase_offset_m: 0.0,
                height_m: None,
            },
            PersonSpec {
                preset: "elder_male",
                path: Path::Stand { at: (0.3, 5.6), yaw: std::f64::consts::PI * 1.1 },
                phase_offset_m: 0.0,
                height_m: None,
            },
        ],
        "captured" => captured(seed, view),
        other => {
            return Err(SynthError::UnknownScene { name: other.to_owned(), known: SCENE_NAMES.join(", ") });
        }
    };
    Ok(SceneSpec {
        name: SCENE_NAMES.iter().find(|n| **n == name).copied().unwrap_or("custom"),
        people,
        blocks: room(),
    })
}

/// Who is in a "captured" scene: two adults and one to three others — always a child of
/// 1.10–1.25 m or a toddler of 0.85–0.90 m, then children, toddlers, a teenager or an elder — each
/// performing a captured clip (at most one runner; toddlers walk and turn), their performances
/// centred on spots the view frames whole, at least 1.2 m apart. Walkers and the runner cross the
/// view (heading across it ± 17°); the others face any way.
fn captured(seed: u64, view: &View) -> Vec<PersonSpec> {
    let mut rng = Rng::stream(seed, Purpose::Cast, &[]);
    #[derive(Clone, Copy, PartialEq)]
    enum Kind {
        Man,
        Woman,
        Child,
        Toddler,
        Teenager,
        Elder,
    }
    let count = 3 + (rng.uniform() * 3.0) as usize;
    let mut cast = vec![Kind::Man, Kind::Woman, if rng.chance(0.5) { Kind::Child } else { Kind::Toddler }];
    const OTHERS: [Kind; 5] = [Kind::Child, Kind::Toddler, Kind::Teenager, Kind::Elder, Kind::Woman];
    while cast.len() < count {
        cast.push(OTHERS[(rng.uniform() * OTHERS.len() as f64) as usize % OTHERS.len()]);
    }
    let (near, far) = view.framed_depths().unwrap_or((3.0, 7.0));
    let (near, far) = (near + 0.3, (far - 0.3).max(near + 0.6));
    let half_width = view.half_horizontal_fov().tan() * 0.6;
    let mut spots: Vec<(f64, f64)> = Vec::new();
    let mut runner = false;
    cast.iter()
        .map(|&kind| {
            let (preset, height_m) = match kind {
                Kind::Man => ("adult_male", None),
                Kind::Woman => ("adult_female", None),
                Kind::Child => {
                    (if rng.chance(0.5) { "girl_6y" } else { "boy_6y" }, Some(rng.range(1.10, 1.25)))
                }
                Kind::Toddler => ("toddler_3y", Some(rng.range(0.85, 0.90))),
                Kind::Teenager => ("boy_14y", None),
                Kind::Elder => ("elder_male", None),
            };
            let clips: &[&'static str] = match kind {
                Kind::Toddler => &["walk", "turn_left", "turn_right"],
                Kind::Child => &["walk", "run", "jump", "turn_left", "turn_right"],
                _ => &["walk", "run", "jump", "turn_left", "turn_right", "spin", "dance_a", "dance_b"],
            };
            let mut clip = clips[(rng.uniform() * clips.len() as f64) as usize % clips.len()];
            if clip == "run" && std::mem::replace(&mut runner, true) {
                clip = "walk";
            }
            // A spot at least 1.2 m from the others (the last of 50 tries if none is).
            let mut spot = (0.0, 0.5 * (near + far));
            for _ in 0..50 {
                let z = rng.range(near, far);
                spot = (rng.range(-1.0, 1.0) * half_width * z, z);
                if spots.iter().all(|s| ((s.0 - spot.0).powi(2) + (s.1 - spot.1).powi(2)).sqrt() >= 1.2) {
                    break;
                }
            }
            spots.push(spot);
            let across = if rng.chance(0.5) { 1.0 } else { -1.0 } * std::f64::consts::FRAC_PI_2;
            let yaw = match clip {
                "walk" | "run" => across + 0.3 * rng.normal(),
                _ => rng.range(0.0, std::f64::consts::TAU),
            };
            let start = rng.range(0.0, 4.0);
            PersonSpec {
                preset,
                path: Path::Capture { clip, at: spot, yaw, time_offset_s: start },
                phase_offset_m: 0.0,
                height_m,
            }
        })
        .collect()
}

/// A block as 12 outward-facing triangles (counter-clockwise seen from outside).
pub fn block_mesh(block: &Block) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let (a, b) = (block.min, block.max);
    // Corner i has x from bit 0, y from bit 1, z from bit 2.
    let vertices: Vec<DVec3> = (0..8)
        .map(|i| {
            DVec3::new(
                if i & 1 == 0 { a.x } else { b.x },
                if i & 2 == 0 { a.y } else { b.y },
                if i & 4 == 0 { a.z } else { b.z },
            )
        })
        .collect();
    let quads = [[0, 2, 6, 4], [1, 3, 7, 5], [0, 1, 5, 4], [2, 3, 7, 6], [0, 1, 3, 2], [4, 5, 7, 6]];
    let centre = (a + b) * 0.5;
    let faces = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .map(|[i, j, k]| {
            let (p, q, r) = (vertices[i as usize], vertices[j as usize], vertices[k as usize]);
            // Wind each triangle so its normal points away from the block's centre.
            if (q - p).cross(r - p).dot((p + q + r) / 3.0 - centre) >= 0.0 { [i, j, k] } else { [i, k, j] }
        })
        .collect();
    (vertices, faces)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_looks_forward_and_down_with_opencv_axes() {
        let rig = Rig::DEFAULT;
        let r = rig.world_to_camera();
        // A point straight ahead on the horizon is slightly above the optical axis (y < 0 is up).
        let ahead = rig.to_camera(DVec3::new(0.0, rig.height_m, 10.0));
        assert!(ahead.z > 9.0 && ahead.y < 0.0 && ahead.x.abs() < 1e-12);
        // World −x (the camera's right) maps to camera +x.
        assert!((r * DVec3::NEG_X - DVec3::X).length() < 1e-12);
        // A rotation.
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        // An upright person facing the camera: world orientation R_y(π) becomes about R_x(π).
        let facing = r * DMat3::from_rotation_y(std::f64::consts::PI);
        // Tilting the camera down by t turns the person back by t about the camera x axis.
        let rx = DMat3::from_rotation_x(std::f64::consts::PI + rig.tilt_deg.to_radians());
        assert!((facing - rx).abs_diff_eq(DMat3::ZERO, 1e-12));
    }

    #[test]
    fn block_faces_point_outwards() {
        let block = Block { min: DVec3::ZERO, max: DVec3::new(1.0, 2.0, 3.0), colour: [0; 3] };
        let (v, f) = block_mesh(&block);
        let centre = DVec3::new(0.5, 1.0, 1.5);
        for t in f {
            let [a, b, c] = t.map(|i| v[i as usize]);
            let normal = (b - a).cross(c - a);
            assert!(normal.dot((a + b + c) / 3.0 - centre) > 0.0, "{t:?}");
        }
    }
}
