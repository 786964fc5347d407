#!/usr/bin/env bash
# One-time, idempotent set-up of a fresh Debian 12 machine for building and testing mocap.
#
#   * Debian packages: FFmpeg's libraries (decoding), the ffmpeg CLI (fixtures, overlay video),
#     clang (bindgen for ffmpeg-sys), Mesa's software Vulkan (GPU parity tests on CPU-only machines);
#   * the ONNX Runtime shared library, taken from the onnxruntime wheel on PyPI (Debian has no
#     package) and unpacked into .local/onnxruntime/ next to this repository.
#
# With --tests it also installs what only the tests need, so the main job's set-up stays small:
#   * Debian's Blender (3.4.1) and python3-numpy, which its glTF importer needs: tests/blender.rs
#     imports the exports into it;
#   * Node.js and the Khronos glTF validator (npm `gltf-validator`, pinned) in .local/gltf-validator.
#
# Only the package registries are contacted. Run it as root (or with sudo available). A second run
# finds everything in place and finishes in seconds.
set -euo pipefail

for_tests=false
for arg in "$@"; do
  case "$arg" in
    --tests) for_tests=true ;;
    *) printf 'setup: unknown option %s (known: --tests)\n' "$arg" >&2; exit 2 ;;
  esac
done

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
ort_version=1.32.0
ort_dir="$repo/.local/onnxruntime"

log() { printf 'setup: %s\n' "$*"; }

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

# --- Debian packages -------------------------------------------------------------------------
apt_packages=(
  pkg-config clang libclang-dev
  libavcodec-dev libavformat-dev libavutil-dev libswscale-dev libswresample-dev libavdevice-dev libavfilter-dev
  ffmpeg
  mesa-vulkan-drivers libvulkan1 libegl1 libegl-mesa0 libgl1-mesa-dri
  unzip python3 python3-venv
)
if $for_tests; then
  apt_packages+=(blender python3-numpy valgrind)
  command -v node >/dev/null 2>&1 || apt_packages+=(nodejs)
  command -v npm >/dev/null 2>&1 || apt_packages+=(npm)
fi
missing=()
for p in "${apt_packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
    missing+=("$p")
  fi
done
if [ ${#missing[@]} -gt 0 ]; then
  log "installing Debian packages: ${missing[*]}"
  as_root apt-get update -qq
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
else
  log "Debian packages present"
fi

# --- ONNX Runtime ----------------------------------------------------------------------------
if [ -f "$ort_dir/libonnxruntime.so.$ort_version" ]; then
  log "onnxruntime $ort_version present in $ort_dir"
else
  log "fetching onnxruntime $ort_version from PyPI"
  python=$(command -v python3 || true)
  if [ -z "$python" ]; then
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-pip >/dev/null
    python=python3
  fi
  tmp=$(mktemp -d)
  trap 'rm -rf "$tmp"' EXIT
  # The wheel for the local Python is fine: the shared library inside is the same for every CPython.
  "$python" -m pip download --quiet --no-deps --only-binary=:all: -d "$tmp" "onnxruntime==$ort_version"
  wheel=$(ls "$tmp"/onnxruntime-*.whl)
  unzip -q -j -o "$wheel" "onnxruntime/capi/libonnxruntime.so.$ort_version" -d "$tmp/lib"
  mkdir -p "$ort_dir"
  # Install under a temporary name and rename, so an interrupted run never leaves a partial library.
  cp "$tmp/lib/libonnxruntime.so.$ort_version" "$ort_dir/.libonnxruntime.so.$ort_version.part"
  mv "$ort_dir/.libonnxruntime.so.$ort_version.part" "$ort_dir/libonnxruntime.so.$ort_version"
fi
ln -sf "libonnxruntime.so.$ort_version" "$ort_dir/libonnxruntime.so"

# --- Python for the data scripts in scripts/ (never on the path of mocap itself) ---------------
# A private venv with numpy, so the scripts' own tests run the same everywhere.
venv="$repo/.local/venv"
numpy_version=2.2.6
if [ -x "$venv/bin/python" ] && "$venv/bin/python" -c "import numpy, sys; sys.exit(numpy.__version__ != '$numpy_version')" 2>/dev/null; then
  log "python venv with numpy $numpy_version present"
else
  log "creating $venv with numpy $numpy_version"
  rm -rf "$venv"
  python3 -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "numpy==$numpy_version"
fi

# --- The glTF validator, for the tests ---------------------------------------------------------
validator_version=2.0.0-dev.3.10
validator_dir="$repo/.local/gltf-validator"
if $for_tests; then
  if [ -f "$validator_dir/node_modules/gltf-validator/package.json" ] &&
    grep -q "\"version\": \"$validator_version\"" "$validator_dir/node_modules/gltf-validator/package.json"; then
    log "gltf-validator $validator_version present"
  else
    log "installing gltf-validator $validator_version from npm into $validator_dir"
    mkdir -p "$validator_dir"
    npm install --silent --no-audit --no-fund --prefix "$validator_dir" "gltf-validator@$validator_version" >/dev/null
  fi
fi

# --- Rust toolchain components used by scripts/test.sh ----------------------------------------
if command -v rustup >/dev/null 2>&1; then
  for c in rustfmt clippy; do
    rustup component list --installed 2>/dev/null | grep -q "^$c" || rustup component add "$c"
  done
fi
command -v cargo >/dev/null 2>&1 || { log "cargo not found: install Rust (rustup) first"; exit 1; }

log "done"
