//! A synthetic model of SMPL's size (6890 vertices, 207 pose correctives, 10 betas), generated from
//! a counter-based hash so that the Rust tests and benchmarks and the independent numpy reference
//! (`scripts/lbs_reference.py`) build bit-identical arrays without shipping 35 MB of random
//! numbers. The recipe is spelled out in `tests/fixtures/body/synthetic-smpl-spec.md`. It is not a
//! human shape: it exercises every array at full size.

use glam::DVec3;

use super::model::{BodyModel, NUM_JOINTS, NUM_POSE_FEATURES, SparseRows};

pub const SYNTHETIC_VERTICES: usize = 6890;
pub const SYNTHETIC_FACES: usize = 13776;
pub const SYNTHETIC_BETAS: usize = 10;
/// SMPL's kinematic tree.
pub const SMPL_PARENTS: [i64; NUM_JOINTS] =
    [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21];

/// The n-th uniform number in [0, 1) of stream s: a splitmix64 finaliser over a Weyl sequence.
pub fn uniform(stream: u64, n: u64) -> f64 {
    let mut z =
        stream.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add((n + 1).wrapping_mul(0xD1B5_4A32_D192_ED03));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

fn signed(stream: u64, n: u64) -> f64 {
    2.0 * uniform(stream, n) - 1.0
}

/// Builds the synthetic SMPL-size model.
pub fn synthetic_smpl() -> BodyModel {
    let v_count = SYNTHETIC_VERTICES;
    let b = SYNTHETIC_BETAS;
    let p = NUM_POSE_FEATURES;
    let scale = [0.5, 0.9, 0.15];
    let v_template = (0..v_count)
        .map(|v| DVec3::from_array(std::array::from_fn(|c| scale[c] * signed(1, (3 * v + c) as u64))))
        .collect();
    let shapedirs = (0..v_count * 3 * b).map(|i| 0.02 * signed(2, i as u64)).collect();
    let posedirs = (0..v_count * 3 * p).map(|i| 0.01 * signed(3, i as u64)).collect();

    let mut weights = vec![0.0; v_count * NUM_JOINTS];
    for v in 0..v_count {
        for k in 0..4 {
            let j = (uniform(4, (8 * v + 2 * k) as u64) * NUM_JOINTS as f64) as usize;
            weights[v * NUM_JOINTS + j] += uniform(4, (8 * v + 2 * k + 1) as u64) + 0.1;
        }
        normalise(&mut weights[v * NUM_JOINTS..(v + 1) * NUM_JOINTS]);
    }
    let mut regressor = vec![0.0; NUM_JOINTS * v_count];
    for j in 0..NUM_JOINTS {
        for k in 0..8 {
            let i = (uniform(5, (16 * j + 2 * k) as u64) * v_count as f64) as usize;
            regressor[j * v_count + i] += uniform(5, (16 * j + 2 * k + 1) as u64) + 0.1;
        }
        normalise(&mut regressor[j * v_count..(j + 1) * v_count]);
    }
    let faces = (0..SYNTHETIC_FACES)
        .map(|k| [(k % v_count) as u32, ((k + 1) % v_count) as u32, ((k + 2) % v_count) as u32])
        .collect();
    let parents = SMPL_PARENTS.iter().map(|&p| if p < 0 { usize::MAX } else { p as usize }).collect();
    BodyModel::from_parts(
        "synthetic-smpl".into(),
        v_template,
        shapedirs,
        b,
        Some(posedirs),
        SparseRows::from_dense_rows(regressor.chunks(v_count), 0.0),
        SparseRows::from_dense_rows(weights.chunks(NUM_JOINTS), 0.0),
        parents,
        faces,
    )
}

fn normalise(row: &mut [f64]) {
    let sum: f64 = row.iter().sum();
    row.iter_mut().for_each(|w| *w /= sum);
}
