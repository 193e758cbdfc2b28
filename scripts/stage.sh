# Sourced by .ci/run and scripts/test-all.sh: `stage NAME CMD...` runs CMD and prints the
# stage's wall time and CPU time (user + system of everything it ran, from /proc), and appends
# the line to $PAMEXO_STAGE_TIMES when that is set.
stage() {
    local name="$1"
    shift
    local w0 c0 w1 c1 tck line
    tck=$(getconf CLK_TCK)
    w0=$(date +%s.%N)
    # fields 14-17 of /proc/PID/stat: this shell's user and system time and its waited-for
    # children's (every command a stage runs is one)
    c0=$(awk '{print $14 + $15 + $16 + $17}' "/proc/$$/stat")
    echo "== $name"
    "$@"
    w1=$(date +%s.%N)
    c1=$(awk '{print $14 + $15 + $16 + $17}' "/proc/$$/stat")
    line=$(awk -v n="$name" -v w0="$w0" -v w1="$w1" -v c0="$c0" -v c1="$c1" -v t="$tck" \
        'BEGIN { printf "== %s: %.0f s wall, %.0f s CPU", n, w1 - w0, (c1 - c0) / t }')
    echo "$line"
    if [ -n "${PAMEXO_STAGE_TIMES:-}" ]; then echo "$line" >> "$PAMEXO_STAGE_TIMES"; fi
}
