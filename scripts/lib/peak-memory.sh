# Sourced by scripts/bench-memory.sh and scripts/soak.sh: runs a command while sampling its
# memory every 50 ms, and sets `wall` (seconds), `hwm` (peak resident set, VmHWM: file pages of
# memory-mapped files included) and `anon` (peak RssAnon: what the process itself holds), in KB.
measure() {
    local start pid status a h
    start=$(date +%s.%N)
    "$@" &
    pid=$!
    anon=0 hwm=0
    while kill -0 "$pid" 2>/dev/null; do
        if status=$(cat "/proc/$pid/status" 2>/dev/null); then
            a=$(awk '/^RssAnon:/ {print $2}' <<<"$status")
            h=$(awk '/^VmHWM:/ {print $2}' <<<"$status")
            [ -n "$a" ] && [ "$a" -gt "$anon" ] && anon=$a
            [ -n "$h" ] && [ "$h" -gt "$hwm" ] && hwm=$h
        fi
        sleep 0.05
    done
    wait "$pid"
    wall=$(echo "$(date +%s.%N) - $start" | bc)
}
