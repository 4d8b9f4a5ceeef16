#!/usr/bin/env bash
# Issue 24 item 4: the whole suite, N fresh-clone runs in a row, with B busy loops beside it.
#
#   bench/loaded_suite.sh [RUNS=5] [BUSY=2] [ROS_DISTRO=kilted] [OUT=out/loaded_suite.md]
#
# Each run clones the repository's HEAD into a new folder, makes its venv there (`make venv`:
# the pip cache makes that a minute or two) and runs the README's test command, `make test`,
# while BUSY `yes > /dev/null` loops take CPU. One line per run is appended to OUT (a Markdown
# table: run, start, wall time, tests, result, failures); the last lines of a failed run's
# output are kept beside it. Exit status: the number of failed runs (0: all passed).
set -uo pipefail
RUNS=${1:-5}
BUSY=${2:-2}
DISTRO=${3:-kilted}
here="$(cd "$(dirname "$0")/.." && pwd)"
OUT=${4:-$here/out/loaded_suite.md}
mkdir -p "$(dirname "$OUT")"
commit=$(git -C "$here" rev-parse --short HEAD)
[ -f "$OUT" ] || printf '| run | commit | distro | start (UTC) | wall [s] | result | summary |\n|---|---|---|---|---|---|---|\n' > "$OUT"
busy=()
for _ in $(seq "$BUSY"); do yes > /dev/null & busy+=($!); done
trap 'kill "${busy[@]}" 2>/dev/null' EXIT
failed=0
for i in $(seq "$RUNS"); do
    dir=$(mktemp -d /tmp/aeroservo_loaded_XXXX)
    git clone -q "$here" "$dir/repo"
    start=$(date -u +%H:%M:%S)
    t0=$(date +%s)
    ( cd "$dir/repo" && make venv ROS_DISTRO="$DISTRO" > "$dir/venv.log" 2>&1 \
        && make test ROS_DISTRO="$DISTRO" > "$dir/test.log" 2>&1 )
    rc=$?
    wall=$(( $(date +%s) - t0 ))
    summary=$(grep -E '^[0-9]+ (passed|failed)|^=+ .*(passed|failed)' "$dir/test.log" 2>/dev/null \
              | tail -1 | tr -d '=' | sed 's/^ *//')
    result=passed
    if [ $rc -ne 0 ]; then
        result=FAILED; failed=$((failed + 1))
        tail -60 "$dir/test.log" > "${OUT%.*}_run${i}_${commit}_${DISTRO}.log" 2>/dev/null
    fi
    printf '| %s | %s | %s | %s | %s | %s | %s |\n' "$i" "$commit" "$DISTRO" "$start" "$wall" \
        "$result" "${summary:-see log}" >> "$OUT"
    echo "loaded suite run $i: $result in $wall s ($summary)"
    rm -rf "$dir"
done
exit $failed
