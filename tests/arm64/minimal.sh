#!/usr/bin/env bash
# The ARM64 logging-only build (`--no-default-features`) under qemu-aarch64-static: it says
# what it leaves out in one line each (`--version`, `[upload]` and `[mqtt]` in a config,
# `report`, `fleet`, an `s3://` input), and still does what a logging box does (a demo, read
# back by `inspect`).
#
#   tests/arm64/minimal.sh      (after the ARM64 build with --no-default-features, see .ci/run)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
arm_bin=target/aarch64-unknown-linux-gnu/release/roadlog
arm() { qemu-aarch64-static -L /usr/aarch64-linux-gnu "$arm_bin" "$@"; }
work=target/arm64-minimal
rm -rf "$work" && mkdir -p "$work"
fail() { echo "arm64 minimal: $*"; exit 1; }

v=$(arm --version)
echo "arm64 minimal: $v"
case "$v" in *"features: none (logging only)"*) ;; *) fail "not the logging-only build: $v" ;; esac

printf '[upload]\nendpoint = "http://127.0.0.1:9"\nbucket = "roadlog"\nvehicle_id = "v1"\ncredentials_file = "s3.key"\n[mqtt]\nurl = "mqtt://127.0.0.1:1883"\nvehicle_id = "v1"\n' > "$work/fleet.toml"
set +e
out=$(arm check-config "$work/fleet.toml" 2>&1); rc=$?
set -e
[ "$rc" = 1 ] || fail "check-config of [upload] and [mqtt]: exit $rc"
for section in upload mqtt; do
    echo "$out" | grep -q "^$work/fleet.toml:[0-9]*:1: \[$section\] is not in this build (built without the \`$section\` feature)" \
        || fail "check-config does not refuse [$section] at its header: $out"
done
for words in "report fixtures/sim-drive-60s.mcap --out $work/r" "fleet summary $work" "analyze s3://bucket/key.mcap"; do
    set +e
    # shellcheck disable=SC2086
    out=$(arm $words 2>&1); rc=$?
    set -e
    [ "$rc" != 0 ] || fail "roadlog $words succeeded"
    [ "$(echo "$out" | wc -l)" = 1 ] || fail "roadlog $words: more than one line: $out"
    echo "$out" | grep -q "is not in this build" || fail "roadlog $words: $out"
done
echo "arm64 minimal: [upload], [mqtt], report, fleet and s3:// are refused in one line each"

arm demo --speedup max --no-live --quiet --duration 2m --seed 9 --out "$work/demo" >/dev/null
arm inspect "$(ls "$work"/demo/*.mcap | head -1)" >/dev/null || fail "its own demo does not inspect"
echo "arm64 minimal: a demo records and reads back"
