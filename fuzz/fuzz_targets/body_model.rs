//! The body-model loader on arbitrary arrays: an error or a model that can be shaped and posed,
//! never a panic.
//!
//! A zip's CRCs would stop almost every mutation at the archive layer, so the input is the npz's
//! members instead and the target zips them (stored, CRCs right): a sequence of entries, each a
//! key byte (an index into `KEYS`), a little-endian u32 length and that many bytes of `.npy`.
//! An input that starts with 0xFF is the raw file instead, so the archive layer is fuzzed too.
#![no_main]
use std::io::Write;

use libfuzzer_sys::fuzz_target;
use mocap::body::BodyModel;

const KEYS: [&str; 14] = [
    "v_template",
    "shapedirs",
    "posedirs",
    "J_regressor",
    "weights",
    "kintree_table",
    "f",
    "keypoint_regressor",
    "keypoint_vertex_ids",
    "vert_sym_idxs",
    "preset_betas",
    "preset_heights_m",
    "preset_years",
    "metadata_json",
];

fn npz_of(mut bytes: &[u8]) -> Vec<u8> {
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    while let Some((&key, rest)) = bytes.split_first() {
        let Some((length, rest)) = rest.split_first_chunk::<4>() else { break };
        let (member, rest) = rest.split_at((u32::from_le_bytes(*length) as usize).min(rest.len()));
        bytes = rest;
        let name = format!("{}.npy", KEYS[usize::from(key) % KEYS.len()]);
        // A repeated key is a zip error, not the loader's concern.
        if zip.start_file(name, options).is_err() || zip.write_all(member).is_err() {
            break;
        }
    }
    zip.finish().map(|c| c.into_inner()).unwrap_or_default()
}

fuzz_target!(|bytes: &[u8]| {
    let file = match bytes.split_first() {
        Some((0xFF, raw)) => raw.to_vec(),
        _ => npz_of(bytes),
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("body.npz");
    std::fs::write(&path, file).unwrap();
    let Ok(model) = BodyModel::load(&path) else { return };
    // A model the loader accepts must shape and measure without panicking.
    let betas = vec![0.5; model.num_betas()];
    let _ = model.rest_joints(&betas);
    let _ = model.height_with_gradient(&betas);
    for preset in &model.presets {
        let _ = model.height_m(&preset.betas);
    }
});
