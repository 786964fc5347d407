#!/usr/bin/env bash
# Soak test: long synthetic scenes through synth, associate and fit, with each stage's peak memory
# against the video's length. Prints a Markdown table and fails (exit 1) when memory is not flat:
# when a stage's peak anonymous memory per frame at the longest length is more than 25 % above
# its value at the shortest (a stage that holds something per frame is linear, and that is
# allowed; anything growing faster, or a leak per frame, is not).
#
#   bash scripts/soak.sh [ITERATIONS] [FRAMES...]     (default: 60 iterations; 1000 5000 10000)
#
# Peak RSS is the kernel's high-water mark (VmHWM: file pages of the memory-mapped cache
# included); peak anonymous memory (RssAnon, sampled every 50 ms) is what the process itself
# holds. 60 iterations are enough for every structure of the fit to exist (the scene from
# iteration 30, the temporal targets from 50). Scenes are 320x180 with masks and depth.
# Takes about 25 minutes on 2 cores at the default lengths; not part of CI.
set -euo pipefail
cd "$(dirname "$0")/.."
iterations=${1:-60}
shift || true
lengths=("$@")
[ ${#lengths[@]} -gt 0 ] || lengths=(1000 5000 10000)
# MOCAP=path/to/mocap measures another build.
bin=${MOCAP:-target/release/mocap}
[ -n "${MOCAP:-}" ] || cargo build --release --quiet
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# measure CMD..: sets wall, hwm and anon.
source scripts/lib/peak-memory.sh

declare -A first_per_frame
failed=0
printf '| stage | frames | wall s | peak RSS MB | peak anonymous MB | anonymous KB per frame |\n|---|---|---|---|---|---|\n'
for frames in "${lengths[@]}"; do
    scene="$work/s$frames"
    for stage in synth associate fit; do
        case $stage in
            synth) measure "$bin" -q synth --out "$scene" --frames "$frames" --size 320x180 ;;
            associate) measure "$bin" -q associate "$scene/obs" >/dev/null ;;
            fit) measure "$bin" -q fit "$scene/obs" --out "$work/f$frames" --iterations "$iterations" ;;
        esac
        per_frame=$(echo "$anon/$frames" | bc -l)
        printf '| %s | %d | %.1f | %.0f | %.0f | %.1f |\n' "$stage" "$frames" "$wall" \
            "$(echo "$hwm/1024" | bc -l)" "$(echo "$anon/1024" | bc -l)" "$per_frame"
        if [ -z "${first_per_frame[$stage]:-}" ]; then
            first_per_frame[$stage]=$per_frame
        elif [ "$(echo "$per_frame > 1.25 * ${first_per_frame[$stage]}" | bc -l)" -eq 1 ]; then
            echo "soak: $stage holds $per_frame KB per frame at $frames frames, more than 1.25 x the ${first_per_frame[$stage]} at ${lengths[0]}" >&2
            failed=1
        fi
    done
    rm -rf "$scene" "$work/f$frames"
done
[ "$failed" -eq 0 ] && echo "soak: memory is flat per frame over ${lengths[*]} frames"
exit "$failed"
