//! `motion.glb`: the capture as one binary glTF 2.0 scene in the world frame of every export
//! (`export::world`: Y up along gravity, the floor at y = 0, metres).
//!
//! - Every person is a skinned mesh: the body model's full mesh at the person's fitted β and scale
//!   (linear blend skinning; the model's pose correctives are not carried, so the surface may differ
//!   from the fit's by millimetres at bent joints while the joints are exact), with its 24-joint
//!   skeleton and inverse bind matrices. The skeleton hangs under a node `person_<id>`.
//! - One animation, `capture`, with a sample per video frame at t = frame / fps: the pelvis's
//!   translation and every joint's rotation (quaternions, linear). Where a person is not in a frame,
//!   their node `person_<id>` has scale 0 (STEP interpolation), which hides them; their pose holds
//!   the nearest frame's so nothing moves while hidden.
//! - The camera, a glTF perspective camera with the video's vertical field of view and aspect
//!   ratio (glTF has no principal point: an off-centre one is not carried) at its pose in the world.
//! - The static scene (scene.ply's points, the floor patch among them) as a POINTS mesh.
//! - Names and colours per person (`export::palette`).

use std::path::Path;

use glam::{DMat3, DQuat, DVec3};
use gltf_json as json;
use json::validation::{Checked::Valid, USize64};

use super::ply::PlyCloud;
use super::world::WorldFrame;
use super::{CaptureResult, ExportError, PersonResult, palette};
use crate::body::rotation::rodrigues;
use crate::body::{BodyModel, NUM_JOINTS, SMPL_JOINT_NAMES};

/// Writes `result` (made with `model`) and, when given, the scene's points to `path`, atomically.
pub fn write_glb(
    path: &Path,
    result: &CaptureResult,
    model: &BodyModel,
    scene: Option<&PlyCloud>,
) -> Result<(), ExportError> {
    let bytes = glb_bytes(result, model, scene);
    crate::atomic::write(path, &bytes).map_err(|source| ExportError::Write { path: path.to_owned(), source })
}

/// The whole file in memory (a capture's glb is megabytes, not gigabytes).
pub fn glb_bytes(result: &CaptureResult, model: &BodyModel, scene: Option<&PlyCloud>) -> Vec<u8> {
    let world = WorldFrame::new(result.floor.as_ref());
    let mut doc = Document::default();
    let frames = video_frames(result);
    let times: Vec<f32> = (0..frames).map(|t| (t as f64 / result.fps) as f32).collect();
    let time_input = (frames > 0).then(|| doc.animation_input(&times));
    let mut animation = json::Animation {
        extensions: None,
        extras: Default::default(),
        channels: Vec::new(),
        name: Some("capture".into()),
        samplers: Vec::new(),
    };
    let mut roots = Vec::new();
    // The skin weights are the model's, the same for everyone: sorted into glTF's sets once.
    let skin = skin_sets(model);
    for person in &result.people {
        let nodes = doc.person(person, model, &skin, &world, frames);
        if let Some(input) = time_input {
            doc.animate_person(&mut animation, input, person, model, &world, frames, &nodes);
        }
        roots.push(nodes.root);
        roots.push(nodes.body);
    }
    roots.push(doc.camera(result, &world));
    if let Some(cloud) = scene.filter(|c| !c.points.is_empty()) {
        roots.push(doc.points(cloud, &world));
    }
    if !animation.channels.is_empty() {
        doc.root.animations.push(animation);
    }
    doc.finish(roots)
}

/// The number of video frames the result covers.
fn video_frames(result: &CaptureResult) -> usize {
    let last = result.people.iter().filter_map(|p| p.frames.last()).map(|&t| t + 1).max().unwrap_or(0);
    result.frames.len().max(last)
}

/// The glTF document being built and its one binary buffer.
#[derive(Default)]
struct Document {
    root: json::Root,
    bin: Vec<u8>,
}

/// The nodes of one person.
struct PersonNodes {
    /// `person_<id>`: the skeleton's parent, whose scale hides the person.
    root: json::Index<json::Node>,
    /// The skinned mesh (at the scene's root, as glTF wants skinned meshes).
    body: json::Index<json::Node>,
    joints: Vec<json::Index<json::Node>>,
}

impl Document {
    /// Appends `data` to the buffer (4-byte aligned) as a view.
    fn view(&mut self, data: &[u8], target: Option<json::buffer::Target>) -> json::Index<json::buffer::View> {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let offset = self.bin.len();
        self.bin.extend_from_slice(data);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64::from(data.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            name: None,
            target: target.map(Valid),
            extensions: None,
            extras: Default::default(),
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn accessor(
        &mut self,
        data: &[u8],
        count: usize,
        component: json::accessor::ComponentType,
        type_: json::accessor::Type,
        normalized: bool,
        bounds: Option<(Vec<f32>, Vec<f32>)>,
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::Accessor> {
        let view = self.view(data, target);
        let (min, max) = match bounds {
            Some((lo, hi)) => (Some(json::Value::from(lo)), Some(json::Value::from(hi))),
            None => (None, None),
        };
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: None,
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(type_),
            min,
            max,
            name: None,
            normalized,
            sparse: None,
        })
    }

    /// Float vectors of `N` components; `bounded` adds the min and max glTF requires of
    /// positions and animation inputs.
    fn floats<const N: usize>(
        &mut self,
        values: &[[f32; N]],
        bounded: bool,
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::Accessor> {
        use json::accessor::Type;
        let type_ = match N {
            1 => Type::Scalar,
            2 => Type::Vec2,
            3 => Type::Vec3,
            4 => Type::Vec4,
            16 => Type::Mat4,
            _ => unreachable!("no glTF accessor type has {N} components"),
        };
        let bounds = bounded.then(|| {
            let mut lo = [f32::INFINITY; N];
            let mut hi = [f32::NEG_INFINITY; N];
            for v in values {
                for c in 0..N {
                    lo[c] = lo[c].min(v[c]);
                    hi[c] = hi[c].max(v[c]);
                }
            }
            (lo.to_vec(), hi.to_vec())
        });
        let bytes: Vec<u8> = values.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        self.accessor(&bytes, values.len(), json::accessor::ComponentType::F32, type_, false, bounds, target)
    }

    /// Four unsigned bytes per element (joint indices; `normalized`: colours).
    fn bytes4(
        &mut self,
        values: &[[u8; 4]],
        normalized: bool,
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::Accessor> {
        use json::accessor::{ComponentType, Type};
        self.accessor(&values.concat(), values.len(), ComponentType::U8, Type::Vec4, normalized, None, target)
    }

    fn animation_input(&mut self, times: &[f32]) -> json::Index<json::Accessor> {
        let values: Vec<[f32; 1]> = times.iter().map(|&t| [t]).collect();
        self.floats(&values, true, None)
    }

    fn material(&mut self, name: String, color: [f32; 3]) -> json::Index<json::Material> {
        self.root.push(json::Material {
            name: Some(name),
            pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                base_color_factor: json::material::PbrBaseColorFactor([color[0], color[1], color[2], 1.0]),
                metallic_factor: json::material::StrengthFactor(0.0),
                roughness_factor: json::material::StrengthFactor(0.7),
                ..Default::default()
            },
            ..Default::default()
        })
    }

    /// The skeleton and the skinned mesh of one person, posed as in their first frame.
    fn person(
        &mut self,
        person: &PersonResult,
        model: &BodyModel,
        skin: &[SkinSet],
        world: &WorldFrame,
        frames: usize,
    ) -> PersonNodes {
        let s = person.scale;
        let rest = model.rest_joints(&person.betas);
        let parents = model.parents();
        let first = FramePose::of(person, 0, world, &rest);
        let visible_at_start = person.frames.first() == Some(&0) || frames == 0;
        let mut joints: Vec<json::Index<json::Node>> = Vec::with_capacity(NUM_JOINTS);
        for j in 0..NUM_JOINTS {
            let translation = match j {
                0 => first.pelvis,
                _ => (rest[j] - rest[parents[j]]) * s,
            };
            let node = self.root.push(json::Node {
                name: Some(SMPL_JOINT_NAMES[j].to_string()),
                translation: Some(translation.as_vec3().to_array()),
                rotation: Some(json::scene::UnitQuaternion(quaternion(first.rotations[j]))),
                ..Default::default()
            });
            if j > 0 {
                let parent = &mut self.root.nodes[joints[parents[j]].value()];
                parent.children.get_or_insert_with(Vec::new).push(node);
            }
            joints.push(node);
        }
        let root = self.root.push(json::Node {
            name: Some(format!("person_{}", person.id)),
            children: Some(vec![joints[0]]),
            scale: (!visible_at_start).then_some([0.0; 3]),
            ..Default::default()
        });

        // The bind pose: the rest mesh at the person's size, every joint at s·J with no rotation.
        let shaped: Vec<DVec3> = model.shaped_vertices(&person.betas).iter().map(|v| *v * s).collect();
        let positions: Vec<[f32; 3]> = shaped.iter().map(|v| v.as_vec3().to_array()).collect();
        let normals: Vec<[f32; 3]> = vertex_normals(&shaped, &model.faces);
        let array_buffer = Some(json::buffer::Target::ArrayBuffer);
        let mut attributes = std::collections::BTreeMap::new();
        attributes
            .insert(Valid(json::mesh::Semantic::Positions), self.floats(&positions, true, array_buffer));
        attributes.insert(Valid(json::mesh::Semantic::Normals), self.floats(&normals, false, array_buffer));
        for (set, (joint_ids, weights)) in skin.iter().enumerate() {
            let set = set as u32;
            let ids = self.bytes4(joint_ids, false, array_buffer);
            attributes.insert(Valid(json::mesh::Semantic::Joints(set)), ids);
            attributes
                .insert(Valid(json::mesh::Semantic::Weights(set)), self.floats(weights, false, array_buffer));
        }
        let faces: Vec<u8> = model.faces.iter().flatten().flat_map(|i| i.to_le_bytes()).collect();
        let indices = self.accessor(
            &faces,
            model.faces.len() * 3,
            json::accessor::ComponentType::U32,
            json::accessor::Type::Scalar,
            false,
            None,
            Some(json::buffer::Target::ElementArrayBuffer),
        );
        let material =
            self.material(format!("person_{}", person.id), palette::person_color_linear(person.id));
        let mesh = self.root.push(json::Mesh {
            extensions: None,
            extras: Default::default(),
            name: Some(format!("person_{}_body", person.id)),
            primitives: vec![json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: Default::default(),
                indices: Some(indices),
                material: Some(material),
                mode: Valid(json::mesh::Mode::Triangles),
                targets: None,
            }],
            weights: None,
        });
        let inverse_binds: Vec<[f32; 16]> =
            rest.iter().map(|j| glam::Mat4::from_translation(-(*j * s).as_vec3()).to_cols_array()).collect();
        let inverse_binds = self.floats(&inverse_binds, false, None);
        let skin = self.root.push(json::Skin {
            extensions: None,
            extras: Default::default(),
            inverse_bind_matrices: Some(inverse_binds),
            joints: joints.clone(),
            name: Some(format!("person_{}_skeleton", person.id)),
            skeleton: Some(root),
        });
        let body = self.root.push(json::Node {
            name: Some(format!("person_{}_body", person.id)),
            mesh: Some(mesh),
            skin: Some(skin),
            ..Default::default()
        });
        PersonNodes { root, body, joints }
    }

    /// One sample per video frame of the person's visibility, pelvis and joint rotations.
    #[allow(clippy::too_many_arguments)]
    fn animate_person(
        &mut self,
        animation: &mut json::Animation,
        input: json::Index<json::Accessor>,
        person: &PersonResult,
        model: &BodyModel,
        world: &WorldFrame,
        frames: usize,
        nodes: &PersonNodes,
    ) {
        let rest = model.rest_joints(&person.betas);
        let mut visible = vec![[0.0f32; 3]; frames];
        for &t in &person.frames {
            visible[t] = [1.0; 3];
        }
        // The person's value at each video frame: their own where they are, else the nearest
        // earlier one (the first before they appear).
        let mut index_at = Vec::with_capacity(frames);
        let mut k = 0;
        for t in 0..frames {
            while k + 1 < person.frames.len() && person.frames[k + 1] <= t {
                k += 1;
            }
            index_at.push(k);
        }
        let poses: Vec<FramePose> =
            (0..person.frames.len()).map(|i| FramePose::of(person, i, world, &rest)).collect();
        let pelvis: Vec<[f32; 3]> = index_at.iter().map(|&i| poses[i].pelvis.as_vec3().to_array()).collect();
        let mut channel = |node, path, output, interpolation| {
            let sampler = json::Index::push(
                &mut animation.samplers,
                json::animation::Sampler {
                    extensions: None,
                    extras: Default::default(),
                    input,
                    interpolation: Valid(interpolation),
                    output,
                },
            );
            animation.channels.push(json::animation::Channel {
                sampler,
                target: json::animation::Target {
                    extensions: None,
                    extras: Default::default(),
                    node,
                    path: Valid(path),
                },
                extensions: None,
                extras: Default::default(),
            });
        };
        use json::animation::{Interpolation, Property};
        let output = self.floats(&visible, false, None);
        channel(nodes.root, Property::Scale, output, Interpolation::Step);
        let output = self.floats(&pelvis, false, None);
        channel(nodes.joints[0], Property::Translation, output, Interpolation::Linear);
        for j in 0..NUM_JOINTS {
            let mut previous: Option<[f32; 4]> = None;
            let rotations: Vec<[f32; 4]> = index_at
                .iter()
                .map(|&i| {
                    let mut q = quaternion(poses[i].rotations[j]);
                    // The shorter way between neighbours: q and −q are the same rotation.
                    if let Some(p) = previous
                        && p.iter().zip(&q).map(|(a, b)| a * b).sum::<f32>() < 0.0
                    {
                        q = q.map(|c| -c);
                    }
                    previous = Some(q);
                    q
                })
                .collect();
            let output = self.floats(&rotations, false, None);
            channel(nodes.joints[j], Property::Rotation, output, Interpolation::Linear);
        }
    }

    /// The video's camera at its pose in the world.
    fn camera(&mut self, result: &CaptureResult, world: &WorldFrame) -> json::Index<json::Node> {
        let k = &result.intrinsics;
        let [width, height] =
            result.image_size.map_or([2.0 * k.cx, 2.0 * k.cy], |[w, h]| [w as f64, h as f64]);
        let camera = self.root.push(json::Camera {
            name: Some("video camera".into()),
            orthographic: None,
            perspective: Some(json::camera::Perspective {
                aspect_ratio: Some(((width / k.fx) / (height / k.fy)) as f32),
                yfov: (2.0 * (height / (2.0 * k.fy)).atan()) as f32,
                zfar: None,
                znear: 0.05,
                extensions: None,
                extras: Default::default(),
            }),
            type_: Valid(json::camera::Type::Perspective),
            extensions: None,
            extras: Default::default(),
        });
        let orientation = DQuat::from_mat3(&world.camera_orientation()).normalize();
        self.root.push(json::Node {
            name: Some("camera".into()),
            camera: Some(camera),
            translation: Some(world.camera_position().as_vec3().to_array()),
            rotation: Some(json::scene::UnitQuaternion(orientation.as_quat().normalize().to_array())),
            ..Default::default()
        })
    }

    /// The static scene as coloured points.
    fn points(&mut self, cloud: &PlyCloud, world: &WorldFrame) -> json::Index<json::Node> {
        let positions: Vec<[f32; 3]> =
            cloud.points.iter().map(|p| world.point(*p).as_vec3().to_array()).collect();
        let array_buffer = Some(json::buffer::Target::ArrayBuffer);
        let mut attributes = std::collections::BTreeMap::new();
        attributes
            .insert(Valid(json::mesh::Semantic::Positions), self.floats(&positions, true, array_buffer));
        if let Some(colors) = &cloud.colors {
            let rgba: Vec<[u8; 4]> = colors.iter().map(|c| [c[0], c[1], c[2], 255]).collect();
            let colors = self.bytes4(&rgba, true, array_buffer);
            attributes.insert(Valid(json::mesh::Semantic::Colors(0)), colors);
        }
        let mesh = self.root.push(json::Mesh {
            extensions: None,
            extras: Default::default(),
            name: Some("scene".into()),
            primitives: vec![json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: Default::default(),
                indices: None,
                material: None,
                mode: Valid(json::mesh::Mode::Points),
                targets: None,
            }],
            weights: None,
        });
        self.root.push(json::Node { name: Some("scene".into()), mesh: Some(mesh), ..Default::default() })
    }

    /// The GLB container: a 12-byte header, the JSON chunk (space-padded) and the BIN chunk.
    fn finish(mut self, roots: Vec<json::Index<json::Node>>) -> Vec<u8> {
        let scene = self.root.push(json::Scene {
            extensions: None,
            extras: Default::default(),
            name: Some("capture".into()),
            nodes: roots,
        });
        self.root.scene = Some(scene);
        self.root.asset = json::Asset {
            generator: Some(format!("mocap {}", env!("CARGO_PKG_VERSION"))),
            version: "2.0".into(),
            ..Default::default()
        };
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        if !self.bin.is_empty() {
            self.root.buffers.push(json::Buffer {
                byte_length: USize64::from(self.bin.len()),
                name: None,
                uri: None,
                extensions: None,
                extras: Default::default(),
            });
        }
        let mut text = self.root.to_vec().expect("a glTF document always serialises");
        while !text.len().is_multiple_of(4) {
            text.push(b' ');
        }
        let bin_chunk = if self.bin.is_empty() { 0 } else { 8 + self.bin.len() };
        let total = 12 + 8 + text.len() + bin_chunk;
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(text.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&text);
        if !self.bin.is_empty() {
            out.extend_from_slice(&(self.bin.len() as u32).to_le_bytes());
            out.extend_from_slice(b"BIN\0");
            out.extend_from_slice(&self.bin);
        }
        out
    }
}

/// One frame of a person in the world: the pelvis position and each joint's local rotation
/// (the root's in the world).
struct FramePose {
    pelvis: DVec3,
    rotations: Vec<DMat3>,
}

impl FramePose {
    fn of(person: &PersonResult, i: usize, world: &WorldFrame, rest: &[DVec3]) -> Self {
        let Some(pose) = person.pose.get(i) else {
            return Self { pelvis: DVec3::ZERO, rotations: vec![DMat3::IDENTITY; NUM_JOINTS] };
        };
        let axis = |j: usize| DVec3::new(pose[3 * j], pose[3 * j + 1], pose[3 * j + 2]);
        let (global, transl) =
            world.body(axis(0), DVec3::from_array(person.transl[i]), person.scale, rest[0]);
        let mut rotations: Vec<DMat3> = (0..NUM_JOINTS).map(|j| rodrigues(axis(j))).collect();
        rotations[0] = rodrigues(global);
        Self { pelvis: rest[0] * person.scale + transl, rotations }
    }
}

fn quaternion(m: DMat3) -> [f32; 4] {
    DQuat::from_mat3(&m).normalize().as_quat().normalize().to_array()
}

/// Area-weighted unit vertex normals (the up direction for a vertex no face touches).
fn vertex_normals(vertices: &[DVec3], faces: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut sums = vec![DVec3::ZERO; vertices.len()];
    for f in faces {
        let [a, b, c] = f.map(|i| vertices[i as usize]);
        let n = (b - a).cross(c - a);
        for &i in f {
            sums[i as usize] += n;
        }
    }
    sums.iter().map(|n| n.try_normalize().unwrap_or(DVec3::Y).as_vec3().normalize().to_array()).collect()
}

/// One of glTF's JOINTS_n/WEIGHTS_n pairs: four (joint, weight) slots per vertex.
type SkinSet = (Vec<[u8; 4]>, Vec<[f32; 4]>);

/// The model's skinning as glTF's sets of four (joint, weight) pairs per vertex: as many sets as
/// the most influenced vertex needs, unused slots joint 0 with weight 0, the weights summing to 1.
fn skin_sets(model: &BodyModel) -> Vec<SkinSet> {
    let skinning = model.skinning();
    let influences: Vec<Vec<(usize, f64)>> = (0..skinning.num_rows())
        .map(|v| {
            let mut row: Vec<(usize, f64)> = skinning.row(v).filter(|(_, w)| *w > 0.0).collect();
            row.sort_by(|a, b| b.1.total_cmp(&a.1));
            let total: f64 = row.iter().map(|(_, w)| w).sum();
            row.iter_mut().for_each(|(_, w)| *w /= total);
            row
        })
        .collect();
    let sets = influences.iter().map(|r| r.len().div_ceil(4)).max().unwrap_or(1).max(1);
    let mut out = vec![(Vec::with_capacity(influences.len()), Vec::with_capacity(influences.len())); sets];
    for row in &influences {
        let mut weights = vec![0.0f32; sets * 4];
        let mut ids = vec![0u8; sets * 4];
        for (slot, (j, w)) in row.iter().enumerate() {
            ids[slot] = *j as u8;
            weights[slot] = *w as f32;
        }
        // Float32 sums drift: the largest weight takes the remainder so the sum is 1 in f32.
        let rest: f32 = weights[1..].iter().sum();
        weights[0] = 1.0 - rest;
        for (set, (set_ids, set_weights)) in out.iter_mut().enumerate() {
            set_ids.push(ids[set * 4..set * 4 + 4].try_into().expect("four slots"));
            set_weights.push(weights[set * 4..set * 4 + 4].try_into().expect("four slots"));
        }
    }
    out
}
