#!/usr/bin/env bash
# Fuzzes mocap's readers with cargo-fuzz (libFuzzer; the nightly toolchain), each target for
# SECONDS (default 600), corpora seeded from real inputs: the shipped manifests, and a synthetic
# scene's result.json, gt.json and observation cache made here. Corpora and crashes stay in
# .local/fuzz/ (ignored by git); a crash is printed with the command that reproduces it.
#
#   bash scripts/fuzz.sh [SECONDS] [TARGET ...]
#
# Not part of CI (ten minutes a target is far over its budget).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

seconds=${1:-600}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(manifest result truth cache_meta cache_detections cache_npy body_model video)
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked

work=.local/fuzz
seeds=$(mktemp -d)
trap 'rm -rf "$seeds"' EXIT
# MOCAP=path/to/mocap makes the seeds with another build (e.g. a checkout's that is not this one).
bin=${MOCAP:-target/release/mocap}
[ -n "${MOCAP:-}" ] || cargo build --release --quiet
"$bin" synth -q --out "$seeds/scene" --frames 2 --size 64x48
"$bin" fit "$seeds/scene/obs" --out "$seeds/fit" --iterations 2 -q
seed() { mkdir -p "$work/corpus/$1"; cp "$2" "$work/corpus/$1/seed-$(basename "$2")"; }
for m in models/*.toml models/default/manifest.toml; do seed manifest "$m"; done
seed result "$seeds/fit/result.json"
seed truth "$seeds/scene/gt.json"
seed cache_meta "$seeds/scene/obs/meta.json"
seed cache_detections "$seeds/scene/obs/detections.json"
# cache_npy's input: depth.npy's length (u32, little-endian), depth.npy, masks.npy.
mkdir -p "$work/corpus/cache_npy"
python3 - "$seeds/scene/obs" "$work/corpus/cache_npy/seed-npy" <<'PY'
import struct, sys
obs, out = sys.argv[1], sys.argv[2]
depth, masks = open(f"{obs}/depth.npy", "rb").read(), open(f"{obs}/masks.npy", "rb").read()
open(out, "wb").write(struct.pack("<I", len(depth)) + depth + masks)
PY

# body_model's input: the npz's members, each a key byte, a u32 length and the .npy (see the
# target), from a tiny valid model (30 vertices); and the same model as a raw npz after 0xFF.
mkdir -p "$work/corpus/body_model"
.local/venv/bin/python - "$work/corpus/body_model" <<'PY'
import io, struct, sys
import numpy as np
out, rng = sys.argv[1], np.random.default_rng(0)
v, b = 30, 10
parents = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
one_hot = lambda rows, cols, at: np.eye(cols)[[at(i) for i in range(rows)]]
arrays = {
    "v_template": rng.normal(0, 0.5, (v, 3)),
    "shapedirs": rng.normal(0, 0.02, (v, 3, b)),
    "J_regressor": one_hot(24, v, lambda j: j),
    "weights": one_hot(v, 24, lambda i: i % 24),
    "kintree_table": np.array([parents, list(range(24))], dtype=np.int64),
    "f": np.array([[i, i + 1, i + 2] for i in range(v - 2)], dtype=np.int32),
    "keypoint_regressor": one_hot(17, v, lambda k: k).astype(np.float32),
    "preset_betas": rng.normal(0, 1, (2, b)),
    "preset_heights_m": np.array([1.7, 1.1]),
}
keys = ["v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f",
        "keypoint_regressor", "keypoint_vertex_ids", "vert_sym_idxs", "preset_betas",
        "preset_heights_m", "preset_years", "metadata_json"]
framed = b""
for name, array in arrays.items():
    npy = io.BytesIO()
    np.lib.format.write_array(npy, array)
    framed += bytes([keys.index(name)]) + struct.pack("<I", len(npy.getvalue())) + npy.getvalue()
open(f"{out}/seed-members", "wb").write(framed)
raw = io.BytesIO()
np.savez(raw, **arrays)
open(f"{out}/seed-raw-npz", "wb").write(b"\xff" + raw.getvalue())
PY
# video: the small test videos (every container and codec the fixtures have; not the 400 KB clip).
for f in tests/fixtures/video/square-* tests/fixtures/video/audio-only.m4a; do
  [ -f "$f" ] && seed video "$f"
done

for target in "${targets[@]}"; do
  echo "fuzz.sh: $target for $seconds s"
  mkdir -p "$work/artifacts/$target"
  cargo +nightly fuzz run --release "$target" "$work/corpus/$target" -- \
    -max_total_time="$seconds" -rss_limit_mb=4096 -timeout=20 -print_final_stats=1 \
    -artifact_prefix="$work/artifacts/$target/" 2>&1 | grep -E "^(stat::|#[0-9]+ +DONE|==[0-9]+==|SUMMARY|artifact)" || true
done
