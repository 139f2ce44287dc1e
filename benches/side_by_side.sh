#!/usr/bin/env bash
# CAN cost per frame, two builds side by side (issue 18): each binary's `bench can`, `bench
# daemon-cpu` at 8 000 frames/s, the demo at full speed over 600 simulated seconds and at real
# time for 40 s under /usr/bin/time, alternating, two rounds. Keep the machine otherwise idle:
# the real-time figures move with the host's load more than with the code.
#
#   benches/side_by_side.sh OLD_BINARY NEW_BINARY
# e.g. an old build: git worktree add /tmp/old cc1dce1 && (cd /tmp/old && cargo build --release)
set -euo pipefail
old=${1:?old roadlog binary}
new=${2:?new roadlog binary}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for round in 1 2; do
    for b in "$old" "$new"; do
        echo "### round $round: $b"
        "$b" bench can 2>&1 | grep -iE 'frames/s|bytes' | head -8
        "$b" bench daemon-cpu --can-hz 8000 --seconds 30 2>&1 | tail -1
        rm -rf "$work/out"
        /usr/bin/time -f "full speed, 600 simulated s at 8000 frames/s: %U user %S sys %e wall %M KB" \
            "$b" demo --quiet --no-live --speedup max --repeat --duration 600s --can-hz 8000 \
            --out "$work/out" 2>&1 | tail -1
        rm -rf "$work/out"
        /usr/bin/time -f "real time, 40 s at 8000 frames/s, whole process: %U user %S sys %e wall %M KB" \
            "$b" demo --quiet --no-live --realtime --repeat --duration 40s --can-hz 8000 \
            --out "$work/out" 2>&1 | tail -1
    done
done
