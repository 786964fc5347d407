//! Loading body model files: the SMPL layout in its variants (f32/f64, compressed or not, uint32
//! root, 300 shape columns, zero or absent correctives) and a clear error for each malformed file.

use std::fs::File;
use std::path::Path;

use glam::DVec3;
use ndarray::{Array1, Array2, Array3};
use ndarray_npy::NpzWriter;

use mocap::body::synthetic::{SMPL_PARENTS, synthetic_smpl, uniform};
use mocap::body::{BodyError, BodyModel, BodyParams, NpzPrecision, Vertices};

/// The arrays of a small valid model, to be written with variations.
struct Arrays {
    v_template: Array2<f64>,
    shapedirs: Array3<f64>,
    posedirs: Option<Array3<f64>>,
    j_regressor: Array2<f64>,
    weights: Array2<f64>,
    kintree: Array2<i64>,
    root_as_u32: bool,
    f: Array2<u32>,
}

const V: usize = 60;

impl Arrays {
    fn new() -> Self {
        let r = |s: u64, n: usize| 2.0 * uniform(s, n as u64) - 1.0;
        let mut weights = Array2::<f64>::zeros((V, 24));
        let mut j_regressor = Array2::<f64>::zeros((24, V));
        for v in 0..V {
            weights[[v, v % 24]] = 0.7;
            weights[[v, (v * 7 + 3) % 24]] += 0.3;
        }
        for j in 0..24 {
            j_regressor[[j, j]] = 0.5;
            j_regressor[[j, j + 24]] = 0.5;
        }
        Self {
            v_template: Array2::from_shape_fn((V, 3), |(v, c)| r(1, 3 * v + c)),
            shapedirs: Array3::from_shape_fn((V, 3, 300), |(v, c, b)| 0.01 * r(2, (3 * v + c) * 300 + b)),
            posedirs: Some(Array3::from_shape_fn((V, 3, 207), |(v, c, p)| {
                0.01 * r(3, (3 * v + c) * 207 + p)
            })),
            j_regressor,
            weights,
            kintree: Array2::from_shape_fn(
                (2, 24),
                |(row, j)| if row == 0 { SMPL_PARENTS[j] } else { j as i64 },
            ),
            root_as_u32: true,
            f: Array2::from_shape_fn((V - 2, 3), |(k, c)| (k + c) as u32),
        }
    }

    fn write(&self, path: &Path, f32: bool, compressed: bool) {
        let file = File::create(path).unwrap();
        let mut npz = if compressed { NpzWriter::new_compressed(file) } else { NpzWriter::new(file) };
        macro_rules! floats {
            ($name:expr, $a:expr) => {
                if f32 {
                    npz.add_array($name, &$a.mapv(|x| x as f32)).unwrap()
                } else {
                    npz.add_array($name, &$a).unwrap()
                }
            };
        }
        floats!("v_template", self.v_template);
        floats!("shapedirs", self.shapedirs);
        if let Some(p) = &self.posedirs {
            floats!("posedirs", *p);
        }
        floats!("J_regressor", self.j_regressor);
        floats!("weights", self.weights);
        if self.root_as_u32 {
            npz.add_array("kintree_table", &self.kintree.mapv(|p| p as u32)).unwrap();
        } else {
            npz.add_array("kintree_table", &self.kintree).unwrap();
        }
        npz.add_array("f", &self.f).unwrap();
        npz.finish().unwrap();
    }
}

fn pose_of(seed: u64) -> Vec<f64> {
    (0..72).map(|i| 0.8 * (2.0 * uniform(seed, i) - 1.0)).collect()
}

fn posed(model: &BodyModel, betas: &[f64], pose: &[f64]) -> Vec<DVec3> {
    model.forward(&BodyParams { betas, pose, scale: 1.0, transl: DVec3::ZERO }, Vertices::All).vertices
}

#[test]
fn smpl_layout_variants_load_alike() {
    let dir = tempfile::tempdir().unwrap();
    let arrays = Arrays::new();
    let betas: Vec<f64> = (0..10).map(|i| 0.5 * (2.0 * uniform(9, i) - 1.0)).collect();
    let pose = pose_of(4);

    let exact = dir.path().join("f64.npz");
    arrays.write(&exact, false, false);
    let reference = BodyModel::load(&exact).unwrap();
    assert_eq!(reference.num_vertices(), V);
    assert_eq!(reference.num_betas(), 10, "the first 10 of 300 shape columns");
    assert!(reference.has_pose_correctives());
    assert_eq!(reference.parents()[0], usize::MAX, "root stored as 4294967295");
    assert_eq!(reference.sha256.len(), 64);
    let expected = posed(&reference, &betas, &pose);

    let compressed = dir.path().join("f32z.npz");
    arrays.write(&compressed, true, true);
    let model = BodyModel::load(&compressed).unwrap();
    let worst = posed(&model, &betas, &pose)
        .iter()
        .zip(&expected)
        .map(|(a, b)| (*a - *b).length())
        .fold(0.0, f64::max);
    assert!(worst < 1e-5, "float32 storage: {worst}");

    let mut signed_root = Arrays::new();
    signed_root.root_as_u32 = false;
    let path = dir.path().join("root-1.npz");
    signed_root.write(&path, false, true);
    assert_eq!(posed(&BodyModel::load(&path).unwrap(), &betas, &pose), expected);

    // All-zero correctives are dropped, absent ones too, and both equal plain LBS.
    let mut zero = Arrays::new();
    zero.posedirs = Some(Array3::zeros((V, 3, 207)));
    let path = dir.path().join("zero-posedirs.npz");
    zero.write(&path, false, false);
    let zero_model = BodyModel::load(&path).unwrap();
    assert!(!zero_model.has_pose_correctives());
    let mut absent = Arrays::new();
    absent.posedirs = None;
    let path = dir.path().join("no-posedirs.npz");
    absent.write(&path, false, false);
    let plain = reference.clone().without_pose_correctives();
    assert_eq!(posed(&BodyModel::load(&path).unwrap(), &betas, &pose), posed(&plain, &betas, &pose));
    assert_eq!(posed(&zero_model, &betas, &pose), posed(&plain, &betas, &pose));

    let few = BodyModel::load_with_betas(&exact, 4).unwrap();
    assert_eq!(few.num_betas(), 4);
}

#[test]
fn written_models_load_back_identically() {
    let dir = tempfile::tempdir().unwrap();
    let model = synthetic_smpl();
    let path = dir.path().join("synthetic.npz");
    model.write_npz(&path, NpzPrecision::F64, true).unwrap();
    let back = BodyModel::load(&path).unwrap();
    let betas = vec![0.3; 10];
    let pose = pose_of(5);
    assert_eq!(posed(&back, &betas, &pose), posed(&model, &betas, &pose));
    assert_eq!(back.faces, model.faces);
}

fn load_error(edit: impl FnOnce(&mut Arrays)) -> BodyError {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.npz");
    let mut arrays = Arrays::new();
    edit(&mut arrays);
    arrays.write(&path, false, true);
    let error = BodyModel::load(&path).unwrap_err();
    assert!(error.to_string().contains("model.npz"), "{error}");
    error
}

#[test]
fn malformed_files_get_their_own_error() {
    let e = load_error(|a| a.v_template = Array2::zeros((V, 2)));
    assert!(matches!(e, BodyError::Shape { key: "v_template", .. }), "{e}");
    let e = load_error(|a| a.shapedirs = Array3::zeros((V - 1, 3, 10)));
    assert!(matches!(e, BodyError::Shape { key: "shapedirs", .. }), "{e}");
    let e = load_error(|a| a.posedirs = Some(Array3::ones((V, 3, 200))));
    assert!(matches!(e, BodyError::Shape { key: "posedirs", .. }), "{e}");
    // Fewer shape directions than result.json and the regressors carry (10) is refused, not
    // used silently.
    let e = load_error(|a| a.shapedirs = Array3::zeros((V, 3, 5)));
    assert!(
        matches!(&e, BodyError::BadArray { key: "shapedirs", reason, .. } if reason.contains("has 5 shape directions")),
        "{e}"
    );
    let e = load_error(|a| a.shapedirs[[3, 1, 2]] = f64::NAN);
    assert!(matches!(e, BodyError::NonFinite { key: "shapedirs", .. }), "{e}");
    let e = load_error(|a| a.weights[[5, 0]] += 0.5);
    assert!(
        matches!(&e, BodyError::BadArray { key: "weights", reason, .. } if reason.contains("row 5")),
        "{e}"
    );
    let e = load_error(|a| {
        a.weights[[6, 6]] = -0.5;
        a.weights[[6, 7]] += 0.5;
    });
    assert!(
        matches!(&e, BodyError::BadArray { key: "weights", reason, .. } if reason.contains("negative")),
        "{e}"
    );
    let e = load_error(|a| a.j_regressor[[2, 2]] = 3.0);
    assert!(matches!(e, BodyError::BadArray { key: "J_regressor", .. }), "{e}");
    let e = load_error(|a| a.kintree[[0, 5]] = 9);
    assert!(matches!(e, BodyError::Tree { .. }), "{e}");
    let e = load_error(|a| {
        a.kintree[[0, 0]] = 3;
        a.root_as_u32 = false;
    });
    assert!(matches!(e, BodyError::Tree { .. }), "{e}");
    let e = load_error(|a| a.kintree = Array2::zeros((2, 23)));
    assert!(matches!(e, BodyError::Shape { key: "kintree_table", .. }), "{e}");
    let e = load_error(|a| a.f[[4, 1]] = V as u32);
    assert!(matches!(e, BodyError::BadArray { key: "f", .. }), "{e}");
}

#[test]
fn missing_keys_wrong_types_and_non_npz_files() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("partial.npz");
    let mut npz = NpzWriter::new(File::create(&path).unwrap());
    npz.add_array("v_template", &Array2::<f64>::zeros((V, 3))).unwrap();
    npz.finish().unwrap();
    let e = BodyModel::load(&path).unwrap_err();
    assert!(matches!(e, BodyError::MissingKey { key: "shapedirs", .. }), "{e}");

    let path = dir.path().join("ints.npz");
    let mut npz = NpzWriter::new(File::create(&path).unwrap());
    npz.add_array("v_template", &Array2::<i32>::zeros((V, 3))).unwrap();
    npz.finish().unwrap();
    let e = BodyModel::load(&path).unwrap_err();
    assert!(
        matches!(&e, BodyError::BadArray { key: "v_template", reason, .. } if reason.contains("float")),
        "{e}"
    );

    let path = dir.path().join("text.npz");
    std::fs::write(&path, "not a zip").unwrap();
    assert!(matches!(BodyModel::load(&path).unwrap_err(), BodyError::NotNpz { .. }));
    assert!(matches!(BodyModel::load(&dir.path().join("absent.npz")).unwrap_err(), BodyError::Read { .. }));

    let path = dir.path().join("bad-meta.npz");
    let arrays = Arrays::new();
    arrays.write(&path, false, false);
    // Append an invalid metadata_json by rewriting with it.
    let file = File::create(&path).unwrap();
    let mut npz = NpzWriter::new(file);
    npz.add_array("v_template", &arrays.v_template).unwrap();
    npz.add_array("shapedirs", &arrays.shapedirs).unwrap();
    npz.add_array("J_regressor", &arrays.j_regressor).unwrap();
    npz.add_array("weights", &arrays.weights).unwrap();
    npz.add_array("kintree_table", &arrays.kintree).unwrap();
    npz.add_array("f", &arrays.f).unwrap();
    npz.add_array("metadata_json", &Array1::from(b"{not json".to_vec())).unwrap();
    npz.finish().unwrap();
    let e = BodyModel::load(&path).unwrap_err();
    assert!(matches!(e, BodyError::BadArray { key: "metadata_json", .. }), "{e}");
}
