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
[ ${#targets[@]} -gt 0 ] || targets=(manifest result truth cache_meta cache_detections cache_npy)
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked

work=.local/fuzz
seeds=$(mktemp -d)
trap 'rm -rf "$seeds"' EXIT
cargo run --release --quiet -- synth -q --out "$seeds/scene" --frames 2 --size 64x48
cargo run --release --quiet -- fit "$seeds/scene/obs" --out "$seeds/fit" --iterations 2 -q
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

for target in "${targets[@]}"; do
  echo "fuzz.sh: $target for $seconds s"
  mkdir -p "$work/artifacts/$target"
  cargo +nightly fuzz run --release "$target" "$work/corpus/$target" -- \
    -max_total_time="$seconds" -rss_limit_mb=4096 -timeout=20 -print_final_stats=1 \
    -artifact_prefix="$work/artifacts/$target/" 2>&1 | grep -E "^(stat::|#[0-9]+ +DONE|==[0-9]+==|SUMMARY|artifact)" || true
done
