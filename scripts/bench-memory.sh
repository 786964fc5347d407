#!/usr/bin/env bash
# Peak memory of `mocap fit` against the video's length: synthesises the family scene at each
# length, fits it, and prints the peak resident set (VmHWM: everything, file pages of the
# memory-mapped cache included) and the peak anonymous memory (RssAnon, sampled every 50 ms: what
# the process itself holds and the OS cannot page out).
#
#   bash scripts/bench-memory.sh [ITERATIONS] [FRAMES...]      (default: 60 iterations; 300 1200)
#
# 60 iterations are enough for every structure to exist (the scene from 30, the temporal targets
# from 50); memory does not grow with more.
#
# DEVICE=cpu|gpu|auto is the fit's `--device` (default: auto, the CPU where there is no real
# GPU). On Mesa's lavapipe the device's buffers are host memory, so the difference from a cpu run
# is what the GPU path holds (slow: a few minutes for 10 iterations of 300 frames on 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."
iterations=${1:-60}
shift || true
lengths=("$@")
[ ${#lengths[@]} -gt 0 ] || lengths=(300 1200)
# MOCAP=path/to/mocap measures another build (e.g. a copy of an older one).
bin=${MOCAP:-target/release/mocap}
device=${DEVICE:-auto}
[ -n "${MOCAP:-}" ] || cargo build --release --quiet
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# measure CMD..: sets wall, hwm and anon.
source scripts/lib/peak-memory.sh
printf '| frames | fit wall s | peak RSS MB | peak anonymous MB | anonymous KB per frame |\n|---|---|---|---|---|\n'
for frames in "${lengths[@]}"; do
    "$bin" -q synth --out "$work/s$frames" --frames "$frames" >/dev/null
    measure "$bin" -q fit "$work/s$frames/obs" --out "$work/f$frames" --iterations "$iterations" --device "$device"
    printf '| %d | %.1f | %.0f | %.0f | %.0f |\n' "$frames" "$wall" "$(echo "$hwm/1024" | bc -l)" \
        "$(echo "$anon/1024" | bc -l)" "$(echo "$anon/$frames" | bc -l)"
done
