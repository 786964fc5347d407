//! The exports as people open them: motion.glb through the Khronos glTF validator, then motion.glb
//! and every person's BVH imported by real Blender (Debian's 3.4.1, headless), whose joints must
//! stand where the result says, frame by frame, and whose animations must span the video.
//!
//! Needs `blender`, `node` and the validator, which `bash scripts/setup.sh --tests` installs (the
//! README's test command runs it); without them these tests fail and say so.

use std::path::Path;
use std::process::Command;

use glam::DVec3;
use mocap::body::SMPL_JOINT_NAMES;
use mocap::export::world::WorldFrame;
use mocap::export::{Format, write_exports};

mod common;
use common::{fitted_result, model, with_gap};

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn run(command: &mut Command, what: &str) -> String {
    let output = command.output().unwrap_or_else(|e| {
        panic!("{what} cannot run ({e}): install it with `bash scripts/setup.sh --tests`")
    });
    let text =
        format!("{}{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    assert!(output.status.success(), "{what} failed:\n{text}");
    text
}

#[test]
fn motion_glb_passes_the_khronos_validator_and_blender_imports_every_export_in_place() {
    let model = model();
    // Person 1 leaves for frames 8..14: Blender must see them hidden there.
    let result = with_gap(fitted_result(&model), 1, 8..14);
    let out = tempfile::tempdir().unwrap();
    write_exports(&result, &model, &[Format::Glb, Format::Bvh], &Default::default(), out.path()).unwrap();
    let glb = out.path().join("motion.glb");

    let report = run(
        Command::new("node").arg(repo().join("scripts/validate-gltf.mjs")).arg(&glb),
        "the glTF validator (node scripts/validate-gltf.mjs)",
    );
    assert!(report.contains("0 errors, 0 warnings"), "{report}");

    let frames = result.frames.len();
    let checked = [0, 5, 10, frames - 1];
    let json = out.path().join("blender.json");
    run(
        Command::new("blender")
            .args(["-b", "--factory-startup", "--python"])
            .arg(repo().join("scripts/blender_check.py"))
            .arg("--")
            .arg(out.path())
            .arg(result.fps.to_string())
            .arg(checked.map(|f| f.to_string()).join(","))
            .arg(&json),
        "blender",
    );
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();

    let world = WorldFrame::new(result.floor.as_ref());
    // Blender's world is Z-up: our (x, y, z) with Y up is its (x, −z, y).
    let in_blender = |p: DVec3| DVec3::new(p.x, -p.z, p.y);
    let camera = &report["camera"]["location"];
    let camera =
        DVec3::new(camera[0].as_f64().unwrap(), camera[1].as_f64().unwrap(), camera[2].as_f64().unwrap());
    assert!(camera.distance(in_blender(world.camera_position())) < 1e-3, "camera at {camera}");

    for person in &result.people {
        let name = format!("person_{}", person.id);
        for (file, first) in [("glb", 0.0), ("bvh", 1.0)] {
            let imported = &report[file][&name];
            assert!(imported.is_object(), "{file}: Blender has no armature {name}: {report:#}");
            let range: Vec<f64> = serde_json::from_value(imported["frame_range"].clone()).unwrap();
            assert_eq!(
                range,
                vec![first, first + frames as f64 - 1.0],
                "{file} {name}: one key per video frame"
            );
            for t in checked {
                let sample = &imported["frames"][t.to_string()];
                let scale = sample["scale"][0].as_f64().unwrap();
                let Some(i) = person.frames.iter().position(|&f| f == t) else {
                    if file == "glb" {
                        assert!(scale.abs() < 1e-6, "{name} is hidden at frame {t} (scale {scale})");
                    }
                    continue;
                };
                if file == "glb" {
                    assert!((scale - 1.0).abs() < 1e-6, "{name} is shown at frame {t}");
                }
                for (j, joint) in SMPL_JOINT_NAMES.iter().enumerate() {
                    let head = &sample["heads"][*joint];
                    let head = DVec3::new(
                        head[0].as_f64().unwrap(),
                        head[1].as_f64().unwrap(),
                        head[2].as_f64().unwrap(),
                    );
                    let expected = in_blender(world.point(DVec3::from_array(person.joints[i][j])));
                    assert!(
                        head.distance(expected) < 0.01,
                        "{file} {name} frame {t} {joint}: Blender {head}, result {expected}"
                    );
                }
            }
        }
    }
}
