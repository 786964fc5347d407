//! `mocap export` and `export::npz`: a fitted synthetic scene written as capture.npz, read back
//! as a Python user would (the arrays by name), and posed again from those arrays in the world
//! frame: the same joints as the result's, moved into the world.

use glam::DVec3;
use mocap::body::{BodyParams, Vertices};
use mocap::export::world::WorldFrame;
use mocap::export::{ExportError, ExportSources, Format, write_exports};
use mocap::video::{DecodeOptions, Decoder};
use ndarray::{Array0, Array1, Array2, Array3};
use ndarray_npy::NpzReader;

mod common;
use common::{fitted_result, fitted_with_video, model, with_gap};

#[test]
fn capture_npz_poses_the_same_bodies_in_the_world_frame() {
    let model = model();
    let result = fitted_result(&model);
    assert!(!result.people.is_empty());
    let out = tempfile::tempdir().unwrap();
    let written = write_exports(&result, &model, &[Format::Npz], &Default::default(), out.path()).unwrap();
    assert_eq!(written, vec![out.path().join("capture.npz")]);
    let leftovers: Vec<_> = std::fs::read_dir(out.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(leftovers.len(), 1, "no staging directory left behind: {leftovers:?}");

    let mut npz = NpzReader::new(std::fs::File::open(&written[0]).unwrap()).unwrap();
    let ids: Array1<i64> = npz.by_name("ids").unwrap();
    assert_eq!(ids.len(), result.people.len());
    let world = WorldFrame::new(result.floor.as_ref());
    assert!(world.on_floor, "the scene cloud gives a floor");
    let transform: Array2<f64> = npz.by_name("world_from_camera").unwrap();
    let camera = DVec3::new(transform[[0, 3]], transform[[1, 3]], transform[[2, 3]]);
    assert!(camera.distance(world.camera_position()) < 1e-9);
    assert!(
        camera.x.abs() < 1e-9 && camera.z.abs() < 1e-9 && camera.y > 0.5,
        "camera above the origin: {camera}"
    );

    for person in &result.people {
        let name = |what: &str| format!("person_{}/{what}", person.id);
        let poses: Array2<f64> = npz.by_name(&name("poses")).unwrap();
        let trans: Array2<f64> = npz.by_name(&name("trans")).unwrap();
        let betas: Array1<f64> = npz.by_name(&name("betas")).unwrap();
        let scale: Array0<f64> = npz.by_name(&name("scale")).unwrap();
        let frames: Array1<i64> = npz.by_name(&name("frames")).unwrap();
        let joints: Array3<f64> = npz.by_name(&name("joints")).unwrap();
        let count = person.frames.len();
        assert_eq!((poses.dim(), trans.dim(), joints.dim()), ((count, 72), (count, 3), (count, 24, 3)));
        assert_eq!(frames.to_vec(), person.frames.iter().map(|&t| t as i64).collect::<Vec<_>>());
        let observed: Array1<bool> = npz.by_name(&name("observed")).unwrap();
        assert_eq!(observed.to_vec(), person.observed, "the fit flags every frame");
        assert_eq!(betas.to_vec(), person.betas);
        for i in 0..count {
            let pose = poses.row(i).to_vec();
            let params = BodyParams {
                betas: betas.as_slice().unwrap(),
                pose: &pose,
                scale: *scale.first().unwrap(),
                transl: DVec3::new(trans[[i, 0]], trans[[i, 1]], trans[[i, 2]]),
            };
            let posed = model.forward(&params, Vertices::None);
            for (j, p) in posed.joints.iter().enumerate() {
                let expected = world.point(DVec3::from_array(person.joints[i][j]));
                let stored = DVec3::new(joints[[i, j, 0]], joints[[i, j, 1]], joints[[i, j, 2]]);
                assert!(
                    p.distance(expected) < 1e-6,
                    "person {} frame {i} joint {j}: {p} vs {expected}",
                    person.id
                );
                assert!(stored.distance(expected) < 1e-9);
            }
        }
    }
}

#[test]
fn a_result_of_another_body_model_is_refused_before_anything_is_written() {
    let model = model();
    let mut result = fitted_result(&model);
    result.body_model.sha256 = "0".repeat(64);
    let out = tempfile::tempdir().unwrap();
    let err =
        write_exports(&result, &model, &[Format::Npz], &Default::default(), &out.path().join("exports"))
            .unwrap_err();
    assert!(err.to_string().contains("sha256"), "{err}");
    assert!(!out.path().join("exports").exists(), "nothing written");
}

#[test]
fn export_formats_are_parsed_by_name() {
    for format in Format::ALL {
        assert_eq!(Format::parse(format.name()), Ok(format));
    }
    let unknown = Format::parse("fbx").unwrap_err();
    assert!(unknown.contains("unknown") && unknown.contains("glb, bvh, npz, topview, overlay"), "{unknown}");
    assert!(!Format::defaults(false).contains(&Format::Overlay));
    assert_eq!(Format::defaults(true), Format::ALL.to_vec());
}

#[test]
fn the_overlay_draws_every_person_over_their_video_and_the_top_view_their_paths() {
    let model = model();
    let dir = tempfile::tempdir().unwrap();
    let result = fitted_with_video(dir.path(), &model);
    let video = dir.path().join("video.mp4");
    let out = dir.path().join("exports");
    let sources = ExportSources { scene: None, video: Some(&video) };
    write_exports(&result, &model, &[Format::Overlay, Format::Topview], &sources, &out).unwrap();

    let frames = |path: &std::path::Path| -> Vec<image::RgbImage> {
        Decoder::open(path, DecodeOptions::new()).unwrap().map(|f| f.unwrap().image).collect()
    };
    let (original, overlay) = (frames(&video), frames(&out.join("overlay.mp4")));
    assert_eq!(overlay.len(), original.len());
    assert_eq!(overlay[0].dimensions(), original[0].dimensions());
    let info = mocap::video::probe(&out.join("overlay.mp4")).unwrap();
    assert!((info.fps - result.fps).abs() < 1e-6);

    let k = &result.intrinsics;
    let distance = |a: [u8; 3], b: [u8; 3]| {
        a.iter().zip(b).map(|(x, y)| (*x as f64 - y as f64).powi(2)).sum::<f64>().sqrt()
    };
    let mut own_colour_wins = vec![0; result.people.len()];
    let checked = [0, 11, 23];
    for t in checked {
        for (n, person) in result.people.iter().enumerate() {
            let Ok(i) = person.frames.binary_search(&t) else { continue };
            let p = person.joints[i][0];
            let (u, v) = ((k.fx * p[0] / p[2] + k.cx) as u32, (k.fy * p[1] / p[2] + k.cy) as u32);
            let (before, after) = (original[t].get_pixel(u, v).0, overlay[t].get_pixel(u, v).0);
            let colour = mocap::export::palette::person_color(person.id);
            assert!(
                distance(before, after) > 20.0,
                "frame {t}: person {} is drawn at their pelvis",
                person.id
            );
            if distance(after, colour) < distance(before, colour) {
                own_colour_wins[n] += 1;
            }
        }
        // Away from the people and the floor (the top rows: the back wall), the video is as it was.
        let rows = 8 * original[t].width() as usize * 3;
        let change: f64 = original[t].as_raw()[..rows]
            .iter()
            .zip(&overlay[t].as_raw()[..rows])
            .map(|(a, b)| (*a as f64 - *b as f64).abs())
            .sum::<f64>()
            / rows as f64;
        assert!(change < 4.0, "frame {t}: the top rows changed by {change}");
    }
    assert!(
        own_colour_wins.iter().all(|&w| w * 2 >= checked.len()),
        "each person mostly in their colour: {own_colour_wins:?}"
    );

    let topview = image::open(out.join("topview.png")).unwrap().to_rgb8();
    assert_eq!(topview.dimensions(), mocap::export::topview::SIZE);
    let layout = mocap::export::topview::Layout::of(&result);
    let world = WorldFrame::new(result.floor.as_ref());
    for person in &result.people {
        let end = world.point(DVec3::from_array(person.joints.last().unwrap()[0]));
        let (x, y) = layout.pixel(end.x, -end.z);
        let colour = mocap::export::palette::person_color(person.id);
        let near = (-6..=6).flat_map(|dy| (-6..=6).map(move |dx| (dx, dy))).any(|(dx, dy)| {
            let (px, py) = ((x as i64 + dx) as u32, (y as i64 + dy) as u32);
            px < topview.width()
                && py < topview.height()
                && distance(topview.get_pixel(px, py).0, colour) < 40.0
        });
        assert!(near, "person {}'s path ends at pixel ({x:.0}, {y:.0}) in their colour", person.id);
    }
}

#[test]
fn an_overlay_without_its_video_or_on_another_video_writes_nothing() {
    let model = model();
    let result = fitted_result(&model);
    let out = tempfile::tempdir().unwrap();
    let target = out.path().join("exports");
    let none = write_exports(&result, &model, &Format::ALL, &Default::default(), &target).unwrap_err();
    assert!(matches!(none, ExportError::NoVideo), "{none}");
    let other = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/video/square-h264.mp4");
    let sources = ExportSources { scene: None, video: Some(&other) };
    let wrong = write_exports(&result, &model, &Format::ALL, &sources, &target).unwrap_err();
    assert!(wrong.to_string().contains("not the video of this result"), "{wrong}");
    assert!(!target.exists(), "nothing written");
}

/// A GLB file taken apart: its JSON document and binary chunk.
struct Glb {
    doc: serde_json::Value,
    bin: Vec<u8>,
}

impl Glb {
    fn parse(bytes: &[u8]) -> Self {
        let word = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
        assert_eq!(&bytes[0..4], b"glTF");
        assert_eq!((word(4), word(8)), (2, bytes.len()), "version 2 and the whole file's length");
        let json_len = word(12);
        assert_eq!(&bytes[16..20], b"JSON");
        let doc = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
        let at = 20 + json_len;
        let bin_len = word(at);
        assert_eq!(&bytes[at + 4..at + 8], b"BIN\0");
        Self { doc, bin: bytes[at + 8..at + 8 + bin_len].to_vec() }
    }

    /// An accessor's float values, `width` per element.
    fn floats(&self, accessor: usize, width: usize) -> Vec<Vec<f32>> {
        let a = &self.doc["accessors"][accessor];
        assert_eq!(a["componentType"], 5126, "float accessor");
        let view = &self.doc["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
        let start = view["byteOffset"].as_u64().unwrap_or(0) as usize
            + a["byteOffset"].as_u64().unwrap_or(0) as usize;
        let count = a["count"].as_u64().unwrap() as usize;
        (0..count)
            .map(|i| {
                (0..width)
                    .map(|c| {
                        let at = start + 4 * (i * width + c);
                        f32::from_le_bytes(self.bin[at..at + 4].try_into().unwrap())
                    })
                    .collect()
            })
            .collect()
    }

    fn node_index(&self, name: &str) -> usize {
        self.doc["nodes"].as_array().unwrap().iter().position(|n| n["name"] == name).unwrap()
    }

    /// Every node's world matrix at animation sample `k`.
    fn world_matrices(&self, k: usize) -> Vec<glam::Mat4> {
        let nodes = self.doc["nodes"].as_array().unwrap();
        let mut trs: Vec<(glam::Vec3, glam::Quat, glam::Vec3)> = nodes
            .iter()
            .map(|n| {
                let v = |key: &str, default: &[f32]| -> Vec<f32> {
                    n[key]
                        .as_array()
                        .map_or(default.to_vec(), |a| a.iter().map(|x| x.as_f64().unwrap() as f32).collect())
                };
                let (t, r, s) = (
                    v("translation", &[0.0; 3]),
                    v("rotation", &[0.0, 0.0, 0.0, 1.0]),
                    v("scale", &[1.0; 3]),
                );
                (glam::Vec3::from_slice(&t), glam::Quat::from_slice(&r), glam::Vec3::from_slice(&s))
            })
            .collect();
        for animation in self.doc["animations"].as_array().unwrap() {
            for channel in animation["channels"].as_array().unwrap() {
                let sampler = &animation["samplers"][channel["sampler"].as_u64().unwrap() as usize];
                let node = channel["target"]["node"].as_u64().unwrap() as usize;
                let output = sampler["output"].as_u64().unwrap() as usize;
                match channel["target"]["path"].as_str().unwrap() {
                    "translation" => trs[node].0 = glam::Vec3::from_slice(&self.floats(output, 3)[k]),
                    "rotation" => trs[node].1 = glam::Quat::from_slice(&self.floats(output, 4)[k]),
                    "scale" => trs[node].2 = glam::Vec3::from_slice(&self.floats(output, 3)[k]),
                    other => panic!("unexpected channel {other}"),
                }
            }
        }
        let mut parent = vec![None; nodes.len()];
        for (i, n) in nodes.iter().enumerate() {
            for c in n["children"].as_array().into_iter().flatten() {
                parent[c.as_u64().unwrap() as usize] = Some(i);
            }
        }
        fn world(
            i: usize,
            trs: &[(glam::Vec3, glam::Quat, glam::Vec3)],
            parent: &[Option<usize>],
        ) -> glam::Mat4 {
            let local = glam::Mat4::from_scale_rotation_translation(trs[i].2, trs[i].1, trs[i].0);
            parent[i].map_or(local, |p| world(p, trs, parent) * local)
        }
        (0..nodes.len()).map(|i| world(i, &trs, &parent)).collect()
    }
}

#[test]
fn motion_glb_moves_every_skeleton_and_skin_through_the_fitted_frames() {
    let model = model();
    // A person who leaves and comes back: motion.glb must hide them in between.
    let result = with_gap(fitted_result(&model), 1, 8..14);
    let out = tempfile::tempdir().unwrap();
    write_exports(&result, &model, &[Format::Glb], &Default::default(), out.path()).unwrap();
    let glb = Glb::parse(&std::fs::read(out.path().join("motion.glb")).unwrap());
    let world = WorldFrame::new(result.floor.as_ref());
    let frames = result.frames.len();

    let times = glb.floats(glb.doc["animations"][0]["samplers"][0]["input"].as_u64().unwrap() as usize, 1);
    assert_eq!(times.len(), frames, "one sample per video frame");
    assert!((times[5][0] as f64 - 5.0 / result.fps).abs() < 1e-6);

    let flat = model.clone().without_pose_correctives();
    for person in &result.people {
        let root = glb.node_index(&format!("person_{}", person.id));
        let joints: Vec<usize> = glb.doc["skins"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["name"] == format!("person_{}_skeleton", person.id))
            .unwrap()["joints"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j.as_u64().unwrap() as usize)
            .collect();
        for t in 0..frames {
            let matrices = glb.world_matrices(t);
            let visible = matrices[root].to_scale_rotation_translation().0.x;
            let Some(i) = person.frames.iter().position(|&f| f == t) else {
                assert_eq!(visible, 0.0, "person {} hidden at frame {t}", person.id);
                continue;
            };
            assert_eq!(visible, 1.0);
            for (j, &node) in joints.iter().enumerate() {
                let in_glb = matrices[node].w_axis.truncate().as_dvec3();
                let expected = world.point(DVec3::from_array(person.joints[i][j]));
                assert!(
                    in_glb.distance(expected) < 1e-4,
                    "person {} frame {t} joint {j}: {in_glb} vs {expected}",
                    person.id
                );
            }
        }
        // The skin at the person's middle frame is the fitted body (plain LBS) in the world.
        let i = person.frames.len() / 2;
        let matrices = glb.world_matrices(person.frames[i]);
        let body = &glb.doc["nodes"][glb.node_index(&format!("person_{}_body", person.id))];
        let skin = &glb.doc["skins"][body["skin"].as_u64().unwrap() as usize];
        let inverse_binds = glb.floats(skin["inverseBindMatrices"].as_u64().unwrap() as usize, 16);
        let primitive = &glb.doc["meshes"][body["mesh"].as_u64().unwrap() as usize]["primitives"][0];
        let attribute = |name: &str| primitive["attributes"][name].as_u64().unwrap() as usize;
        let positions = glb.floats(attribute("POSITION"), 3);
        let mut weights = glb.floats(attribute("WEIGHTS_0"), 4);
        let ids_accessor = &glb.doc["accessors"][attribute("JOINTS_0")];
        let ids_view = &glb.doc["bufferViews"][ids_accessor["bufferView"].as_u64().unwrap() as usize];
        let mut ids: Vec<Vec<u8>> = glb.bin[ids_view["byteOffset"].as_u64().unwrap() as usize..]
            [..4 * positions.len()]
            .chunks(4)
            .map(<[u8]>::to_vec)
            .collect();
        if primitive["attributes"].get("WEIGHTS_1").is_some() {
            let more = glb.floats(attribute("WEIGHTS_1"), 4);
            let view = &glb.doc["bufferViews"]
                [glb.doc["accessors"][attribute("JOINTS_1")]["bufferView"].as_u64().unwrap() as usize];
            let offset = view["byteOffset"].as_u64().unwrap() as usize;
            for v in 0..positions.len() {
                weights[v].extend(&more[v]);
                ids[v].extend(&glb.bin[offset + 4 * v..offset + 4 * v + 4]);
            }
        }
        let params = BodyParams {
            betas: &person.betas,
            pose: &person.pose[i],
            scale: person.scale,
            transl: DVec3::from_array(person.transl[i]),
        };
        let posed = flat.forward(&params, Vertices::All);
        let mut worst = 0.0f64;
        for v in (0..positions.len()).step_by(37) {
            let rest = glam::Vec3::from_slice(&positions[v]).extend(1.0);
            let mut skinned = glam::Vec4::ZERO;
            for (w, &j) in weights[v].iter().zip(&ids[v]) {
                let j = j as usize;
                skinned += *w * (matrices[joints[j]] * glam::Mat4::from_cols_slice(&inverse_binds[j]) * rest);
            }
            let expected = world.point(posed.vertices[v]);
            worst = worst.max(skinned.truncate().as_dvec3().distance(expected));
        }
        assert!(worst < 1e-4, "person {}: skinned vertices {worst} m from the fitted body", person.id);
    }
}
