//! Loading a body model from an .npz in the SMPL layout (our SMPL converter's output, the open
//! model, or any AMASS-style dense npz): f32 or f64, compressed or not, root parent stored as -1
//! or 4294967295, `posedirs` optional (all-zero counts as absent), the first B columns of
//! `shapedirs` (SMPL v1.1 ships 300).

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use glam::DVec3;
use ndarray::{Array1, Array2, ArrayD, IxDyn};
use ndarray_npy::{NpzReader, ReadNpyError, ReadNpzError};
use sha2::{Digest, Sha256};

use super::BodyError;
use super::model::{BodyModel, NUM_JOINTS, NUM_POSE_FEATURES, Preset, SparseRows};

/// How many shape coefficients to use when the file has more.
pub const DEFAULT_NUM_BETAS: usize = 10;

/// Rows of weights and regressors must sum to one within this.
const ROW_SUM_TOLERANCE: f64 = 1e-3;

impl BodyModel {
    /// Loads and validates a body model file, using up to 10 shape coefficients.
    pub fn load(path: &Path) -> Result<Self, BodyError> {
        Self::load_with_betas(path, DEFAULT_NUM_BETAS)
    }

    pub fn load_with_betas(path: &Path, max_betas: usize) -> Result<Self, BodyError> {
        let mut bytes = Vec::new();
        File::open(path)
            .and_then(|f| BufReader::new(f).read_to_end(&mut bytes))
            .map_err(|source| BodyError::Read { path: path.to_owned(), source })?;
        let sha256 = hex(&Sha256::digest(&bytes));
        let mut npz = NpzReader::new(std::io::Cursor::new(bytes))
            .map_err(|e| BodyError::NotNpz { path: path.to_owned(), reason: e.to_string() })?;
        let names =
            npz.names().map_err(|e| BodyError::NotNpz { path: path.to_owned(), reason: e.to_string() })?;
        let mut file = NpzFile { path, npz, names };

        let v_template = file.floats("v_template")?;
        let num_vertices = shape_of(path, "v_template", &v_template, &[None, Some(3)], "(V, 3)")?[0];
        if num_vertices < 4 {
            return Err(BodyError::BadArray {
                path: path.to_owned(),
                key: "v_template",
                reason: format!("{num_vertices} vertices is not a body"),
            });
        }
        let v = num_vertices;
        let shapedirs = file.floats("shapedirs")?;
        let file_betas = shape_of(path, "shapedirs", &shapedirs, &[Some(v), Some(3), None], "(V, 3, B)")?[2];
        // result.json, the regressors and the presets all carry SMPL's first 10 coefficients: a
        // model with fewer could not hold a regressor's shape, and would drop it silently.
        if file_betas < DEFAULT_NUM_BETAS {
            return Err(BodyError::BadArray {
                path: path.to_owned(),
                key: "shapedirs",
                reason: format!(
                    "has {file_betas} shape directions; mocap needs at least {DEFAULT_NUM_BETAS} (SMPL's first {DEFAULT_NUM_BETAS})"
                ),
            });
        }
        let num_betas = file_betas.min(max_betas);
        if num_betas == 0 {
            return Err(BodyError::BadArray {
                path: path.to_owned(),
                key: "shapedirs",
                reason: "no shape directions were asked for".into(),
            });
        }
        let shapedirs = shapedirs.into_dimensionality::<ndarray::Ix3>().expect("rank checked");
        let shapedirs: Vec<f64> = shapedirs.slice(ndarray::s![.., .., ..num_betas]).iter().copied().collect();

        let posedirs = if file.has("posedirs") {
            let p = file.floats("posedirs")?;
            shape_of(path, "posedirs", &p, &[Some(v), Some(3), Some(NUM_POSE_FEATURES)], "(V, 3, 207)")?;
            // All-zero correctives (the open model keeps them for loaders that infer the type)
            // would only cost time.
            if p.iter().all(|&x| x == 0.0) { None } else { Some(p.iter().copied().collect()) }
        } else {
            None
        };

        let j_regressor = file.floats("J_regressor")?;
        shape_of(path, "J_regressor", &j_regressor, &[Some(NUM_JOINTS), Some(v)], "(24, V)")?;
        let j_regressor = j_regressor.into_dimensionality::<ndarray::Ix2>().expect("rank checked");
        check_row_sums(path, "J_regressor", j_regressor.rows().into_iter().map(|r| r.sum()))?;
        let joint_regressor = SparseRows::from_dense_rows(
            j_regressor.rows().into_iter().map(|r| r.to_slice().expect("standard layout")),
            0.0,
        );

        let weights = file.floats("weights")?;
        shape_of(path, "weights", &weights, &[Some(v), Some(NUM_JOINTS)], "(V, 24)")?;
        let weights = weights.into_dimensionality::<ndarray::Ix2>().expect("rank checked");
        if let Some(index) = weights.iter().position(|&w| w < -1e-6) {
            return Err(BodyError::BadArray {
                path: path.to_owned(),
                key: "weights",
                reason: format!("negative skinning weight at vertex {}", index / NUM_JOINTS),
            });
        }
        check_row_sums(path, "weights", weights.rows().into_iter().map(|r| r.sum()))?;
        let skinning = SparseRows::from_dense_rows(
            weights.rows().into_iter().map(|r| r.to_slice().expect("standard layout")),
            0.0,
        );

        let parents = parents(path, &file.integers("kintree_table")?)?;
        let faces = faces(path, &file.integers("f")?, v)?;

        let name =
            path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "body".into());
        let v_template: Vec<DVec3> =
            v_template.rows().into_iter().map(|r| DVec3::new(r[0], r[1], r[2])).collect();
        let mut model = BodyModel::from_parts(
            name,
            v_template,
            shapedirs,
            num_betas,
            posedirs,
            joint_regressor,
            skinning,
            parents,
            faces,
        );
        model.sha256 = sha256;

        // Optional extras of the open model.
        if file.has("metadata_json") {
            let bytes: Array1<u8> = file.array("metadata_json")?;
            let text = String::from_utf8(bytes.to_vec()).map_err(|_| BodyError::BadArray {
                path: path.to_owned(),
                key: "metadata_json",
                reason: "is not UTF-8".into(),
            })?;
            model.metadata = serde_json::from_str(&text).map_err(|e| BodyError::BadArray {
                path: path.to_owned(),
                key: "metadata_json",
                reason: format!("is not JSON: {e}"),
            })?;
            if let Some(name) = model.metadata.get("name").and_then(|n| n.as_str()) {
                model.name = name.to_owned();
            }
        }
        let names_of = |key: &str| -> Vec<String> {
            model.metadata.get(key).and_then(|v| v.as_array()).map_or_else(Vec::new, |a| {
                a.iter().map(|n| n.as_str().unwrap_or_default().to_owned()).collect()
            })
        };
        let keypoint_names = names_of("keypoint_names");
        let preset_names = names_of("preset_names");

        if file.has("keypoint_regressor") {
            let k = file.floats("keypoint_regressor")?;
            let rows = shape_of(path, "keypoint_regressor", &k, &[None, Some(v)], "(K, V)")?[0];
            if rows < 17 {
                return Err(BodyError::BadArray {
                    path: path.to_owned(),
                    key: "keypoint_regressor",
                    reason: format!("has {rows} keypoints; COCO-17 needs at least 17"),
                });
            }
            let k = k.into_dimensionality::<ndarray::Ix2>().expect("rank checked");
            check_row_sums(path, "keypoint_regressor", k.rows().into_iter().map(|r| r.sum()))?;
            model.keypoint_regressor = Some(SparseRows::from_dense_rows(
                k.rows().into_iter().map(|r| r.to_slice().expect("standard")),
                0.0,
            ));
        }
        model.keypoint_names = keypoint_names;
        if file.has("keypoint_vertex_ids") {
            model.keypoint_vertex_ids =
                Some(vertex_ids(path, "keypoint_vertex_ids", &file.integers("keypoint_vertex_ids")?, v)?);
        }
        if file.has("vert_sym_idxs") {
            let ids = vertex_ids(path, "vert_sym_idxs", &file.integers("vert_sym_idxs")?, v)?;
            if ids.len() != v {
                return Err(BodyError::Shape {
                    path: path.to_owned(),
                    key: "vert_sym_idxs",
                    found: vec![ids.len()],
                    expected: "(V,)".into(),
                });
            }
            model.symmetry = Some(ids);
        }
        if file.has("preset_betas") {
            let betas = file.floats("preset_betas")?;
            let shape = shape_of(path, "preset_betas", &betas, &[None, None], "(P, B)")?;
            let betas = betas.into_dimensionality::<ndarray::Ix2>().expect("rank checked");
            let heights = file.optional_floats("preset_heights_m")?;
            let years = file.optional_floats("preset_years")?;
            for p in 0..shape[0] {
                let mut row: Vec<f64> = betas.row(p).iter().copied().take(num_betas).collect();
                row.resize(num_betas, 0.0);
                model.presets.push(Preset {
                    name: preset_names.get(p).cloned().unwrap_or_else(|| format!("preset_{p}")),
                    betas: row,
                    height_m: heights.as_ref().and_then(|h| h.get(p).copied()),
                    years: years.as_ref().and_then(|y| y.get(p).copied()),
                });
            }
        }
        Ok(model)
    }
}

struct NpzFile<'a> {
    path: &'a Path,
    npz: NpzReader<std::io::Cursor<Vec<u8>>>,
    names: Vec<String>,
}

impl NpzFile<'_> {
    fn has(&self, key: &str) -> bool {
        self.names.iter().any(|n| n == key)
    }

    fn require(&self, key: &'static str) -> Result<(), BodyError> {
        if self.has(key) { Ok(()) } else { Err(BodyError::MissingKey { path: self.path.to_owned(), key }) }
    }

    fn array<T: ndarray_npy::ReadableElement, D: ndarray::Dimension>(
        &mut self,
        key: &'static str,
    ) -> Result<ndarray::Array<T, D>, BodyError> {
        self.require(key)?;
        self.npz.by_name(key).map_err(|e| self.error(key, e))
    }

    fn error(&self, key: &'static str, e: ReadNpzError) -> BodyError {
        BodyError::BadArray { path: self.path.to_owned(), key, reason: e.to_string() }
    }

    /// A float array of any rank as f64 (stored as float64 or float32), checked finite.
    fn floats(&mut self, key: &'static str) -> Result<ArrayD<f64>, BodyError> {
        self.require(key)?;
        let array = match self.npz.by_name::<ndarray::OwnedRepr<f64>, IxDyn>(key) {
            Ok(a) => a,
            Err(ReadNpzError::Npy(ReadNpyError::WrongDescriptor(_))) => self
                .npz
                .by_name::<ndarray::OwnedRepr<f32>, IxDyn>(key)
                .map_err(|e| match e {
                    ReadNpzError::Npy(ReadNpyError::WrongDescriptor(d)) => BodyError::BadArray {
                        path: self.path.to_owned(),
                        key,
                        reason: format!("element type {d} is not float32 or float64"),
                    },
                    other => self.error(key, other),
                })?
                .mapv(f64::from),
            Err(e) => return Err(self.error(key, e)),
        };
        let array = array.as_standard_layout().into_owned();
        if let Some(index) = array.iter().position(|x| !x.is_finite()) {
            return Err(BodyError::NonFinite { path: self.path.to_owned(), key, index });
        }
        Ok(array)
    }

    fn optional_floats(&mut self, key: &'static str) -> Result<Option<Vec<f64>>, BodyError> {
        if !self.has(key) {
            return Ok(None);
        }
        Ok(Some(self.floats(key)?.iter().copied().collect()))
    }

    /// An integer array of any signed or unsigned width, as i64 (uint32 4294967295 stays as is).
    fn integers(&mut self, key: &'static str) -> Result<ArrayD<i64>, BodyError> {
        self.require(key)?;
        macro_rules! attempt {
            ($t:ty) => {
                match self.npz.by_name::<ndarray::OwnedRepr<$t>, IxDyn>(key) {
                    Ok(a) => return Ok(a.mapv(|x| x as i64).as_standard_layout().into_owned()),
                    Err(ReadNpzError::Npy(ReadNpyError::WrongDescriptor(_))) => {}
                    Err(e) => return Err(self.error(key, e)),
                }
            };
        }
        attempt!(i64);
        attempt!(i32);
        attempt!(u32);
        attempt!(u64);
        attempt!(u16);
        attempt!(i16);
        attempt!(u8);
        Err(BodyError::BadArray { path: self.path.to_owned(), key, reason: "is not an integer array".into() })
    }
}

/// Checks the rank and the given sizes; returns the shape.
fn shape_of<T>(
    path: &Path,
    key: &'static str,
    array: &ArrayD<T>,
    expected: &[Option<usize>],
    text: &str,
) -> Result<Vec<usize>, BodyError> {
    let shape = array.shape().to_vec();
    let fits =
        shape.len() == expected.len() && shape.iter().zip(expected).all(|(s, e)| e.is_none_or(|e| e == *s));
    if fits {
        Ok(shape)
    } else {
        Err(BodyError::Shape { path: path.to_owned(), key, found: shape, expected: text.to_owned() })
    }
}

fn check_row_sums(path: &Path, key: &'static str, sums: impl Iterator<Item = f64>) -> Result<(), BodyError> {
    for (row, sum) in sums.enumerate() {
        if (sum - 1.0).abs() > ROW_SUM_TOLERANCE {
            return Err(BodyError::BadArray {
                path: path.to_owned(),
                key,
                reason: format!("row {row} sums to {sum:.6}, not 1"),
            });
        }
    }
    Ok(())
}

fn parents(path: &Path, table: &ArrayD<i64>) -> Result<Vec<usize>, BodyError> {
    let tree_error = |reason: String| BodyError::Tree { path: path.to_owned(), reason };
    if table.shape() != [2, NUM_JOINTS] {
        return Err(BodyError::Shape {
            path: path.to_owned(),
            key: "kintree_table",
            found: table.shape().to_vec(),
            expected: "(2, 24)".into(),
        });
    }
    let table: Array2<i64> = table.clone().into_dimensionality().expect("rank checked");
    (0..NUM_JOINTS)
        .map(|j| {
            if table[[1, j]] != j as i64 {
                return Err(tree_error(format!(
                    "row 1 must list the joints 0..23 in order, found {} at {j}",
                    table[[1, j]]
                )));
            }
            let parent = table[[0, j]];
            match (j, parent) {
                (0, -1 | 4294967295) => Ok(usize::MAX),
                (0, p) => Err(tree_error(format!("the root's parent must be -1 (or 4294967295), found {p}"))),
                (j, p) if (0..j as i64).contains(&p) => Ok(p as usize),
                (j, p) => Err(tree_error(format!(
                    "joint {j} has parent {p}; parents must come before their children"
                ))),
            }
        })
        .collect()
}

fn faces(path: &Path, f: &ArrayD<i64>, num_vertices: usize) -> Result<Vec<[u32; 3]>, BodyError> {
    if f.ndim() != 2 || f.shape()[1] != 3 {
        return Err(BodyError::Shape {
            path: path.to_owned(),
            key: "f",
            found: f.shape().to_vec(),
            expected: "(F, 3)".into(),
        });
    }
    let f: Array2<i64> = f.clone().into_dimensionality().expect("rank checked");
    f.rows()
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            let mut tri = [0u32; 3];
            for (k, &vid) in r.iter().enumerate() {
                if !(0..num_vertices as i64).contains(&vid) {
                    return Err(BodyError::BadArray {
                        path: path.to_owned(),
                        key: "f",
                        reason: format!("triangle {i} names vertex {vid}, the model has {num_vertices}"),
                    });
                }
                tri[k] = vid as u32;
            }
            Ok(tri)
        })
        .collect()
}

fn vertex_ids(
    path: &Path,
    key: &'static str,
    ids: &ArrayD<i64>,
    num_vertices: usize,
) -> Result<Vec<u32>, BodyError> {
    ids.iter()
        .map(|&i| {
            if (0..num_vertices as i64).contains(&i) {
                Ok(i as u32)
            } else {
                Err(BodyError::BadArray {
                    path: path.to_owned(),
                    key,
                    reason: format!("vertex id {i} is outside 0..{num_vertices}"),
                })
            }
        })
        .collect()
}

pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Element type for [`BodyModel::write_npz`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NpzPrecision {
    F32,
    F64,
}

impl BodyModel {
    /// Writes the SMPL-layout arrays (dense, as numpy loaders expect them) to an .npz. The root's
    /// parent is written as -1. Used to hand a generated model to other tools, and by the tests.
    pub fn write_npz(&self, path: &Path, precision: NpzPrecision, compressed: bool) -> Result<(), BodyError> {
        use ndarray::Array3;
        use ndarray_npy::NpzWriter;

        let v = self.num_vertices();
        let b = self.num_betas;
        let write_error = |e: ndarray_npy::WriteNpzError| BodyError::Write {
            path: path.to_owned(),
            source: std::io::Error::other(e.to_string()),
        };
        let file = File::create(path).map_err(|source| BodyError::Write { path: path.to_owned(), source })?;
        let mut npz = if compressed { NpzWriter::new_compressed(file) } else { NpzWriter::new(file) };

        let template = Array2::from_shape_fn((v, 3), |(i, c)| self.v_template[i][c]);
        let shapedirs = Array3::from_shape_vec((v, 3, b), self.shapedirs.clone()).expect("sizes match");
        let mut regressor = Array2::<f64>::zeros((NUM_JOINTS, v));
        for j in 0..NUM_JOINTS {
            for (i, w) in self.joint_regressor.row(j) {
                regressor[[j, i]] = w;
            }
        }
        let mut weights = Array2::<f64>::zeros((v, NUM_JOINTS));
        for i in 0..v {
            for (j, w) in self.skinning.row(i) {
                weights[[i, j]] = w;
            }
        }
        let kintree = Array2::from_shape_fn((2, NUM_JOINTS), |(r, j)| match (r, self.parents[j]) {
            (0, usize::MAX) => -1i64,
            (0, p) => p as i64,
            _ => j as i64,
        });
        let faces = Array2::from_shape_fn((self.faces.len(), 3), |(i, k)| self.faces[i][k]);
        let posedirs = self
            .posedirs
            .as_ref()
            .map(|p| Array3::from_shape_vec((v, 3, NUM_POSE_FEATURES), p.clone()).expect("sizes match"));

        macro_rules! floats {
            ($name:expr, $array:expr) => {
                match precision {
                    NpzPrecision::F64 => npz.add_array($name, &$array),
                    NpzPrecision::F32 => npz.add_array($name, &$array.mapv(|x| x as f32)),
                }
                .map_err(write_error)?
            };
        }
        floats!("v_template", template);
        floats!("shapedirs", shapedirs);
        if let Some(p) = posedirs {
            floats!("posedirs", p);
        }
        floats!("J_regressor", regressor);
        floats!("weights", weights);
        npz.add_array("kintree_table", &kintree).map_err(write_error)?;
        npz.add_array("f", &faces).map_err(write_error)?;
        npz.finish().map_err(write_error)?;
        Ok(())
    }
}
