#!/usr/bin/env bash
# The ARM64 build under emulation: runs target/aarch64-unknown-linux-gnu/release/roadlog
# under qemu-aarch64-static (Debian's qemu-user-static, with the cross glibc of
# gcc-aarch64-linux-gnu) beside the x86-64 build on the same inputs:
#   - `analyze --json` and `inspect --json` of the fixtures and of recordings the x86-64
#     build made (a demo, an imported .vbo, an imported u-blox capture): equal, numbers
#     within 1e-9 relative and counts exact (tests/py/json_close.py);
#   - `recover` of the same cut file: the same exit code and the same recovered file;
#   - a short `demo` made on ARM64, which the x86-64 build then reads and analyses;
#   - `check-config` of the shipped configs: the same lines (the devices they name are
#     absent here) and exit code.
# tests/arm64/minimal.sh checks the logging-only build's one-line refusals.
#
#   tests/arm64/run.sh      (after `cargo build --release` and the ARM64 build, see .ci/run)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
x86=target/release/roadlog
arm_bin=target/aarch64-unknown-linux-gnu/release/roadlog
arm() { qemu-aarch64-static -L /usr/aarch64-linux-gnu "$arm_bin" "$@"; }
work=target/arm64-check
rm -rf "$work" && mkdir -p "$work"
fail() { echo "arm64: $*"; exit 1; }

file -L "$arm_bin" | grep -q 'ARM aarch64' || fail "$arm_bin is not an ARM64 executable: $(file -L "$arm_bin")"
echo "arm64: $(arm --version)"
echo "arm64: x86-64 $($x86 --version)"

# Recordings made by the x86-64 build.
$x86 demo --speedup max --no-live --quiet --duration 15m --seed 3 --out "$work/x86-demo" >/dev/null
$x86 import fixtures/road-america-run05-60s.vbo --out "$work/vbo.mcap" >/dev/null
ubx=$(ls fixtures/ubx/*.ubx 2>/dev/null | head -1 || true)
inputs=(fixtures/sim-drive-60s.mcap fixtures/sim-coastdown-dyno.mcap "$work/vbo.mcap" "$work"/x86-demo/*.mcap)
if [ -n "$ubx" ]; then
    $x86 import "$ubx" --date 2024-01-01 --out "$work/ubx.mcap" >/dev/null
    inputs+=("$work/ubx.mcap")
fi

n=0
for f in "${inputs[@]}"; do
    n=$((n + 1))
    for cmd in analyze inspect; do
        a="$work/$n.$cmd.x86.json" b="$work/$n.$cmd.arm64.json"
        set +e
        $x86 "$cmd" "$f" --json > "$a" 2>/dev/null; ca=$?
        arm "$cmd" "$f" --json > "$b" 2>/dev/null; cb=$?
        set -e
        [ "$ca" = "$cb" ] || fail "$cmd $f: exit code $ca on x86-64, $cb on ARM64"
        python3 tests/py/json_close.py "$a" "$b" >/dev/null \
            || { python3 tests/py/json_close.py "$a" "$b" || true; fail "$cmd $f differs"; }
        echo "arm64: $cmd $f: equal (exit $ca)"
    done
done

# recover: the same cut file (a third of the demo's first file) on both.
src=$(ls "$work"/x86-demo/*.mcap | head -1)
size=$(stat -c %s "$src")
head -c $((size / 3)) "$src" > "$work/cut.mcap.active"
set +e
$x86 recover "$work/cut.mcap.active" --output "$work/recovered.x86.mcap" >/dev/null 2>&1; ca=$?
arm recover "$work/cut.mcap.active" --output "$work/recovered.arm64.mcap" >/dev/null 2>&1; cb=$?
set -e
[ "$ca" = "$cb" ] || fail "recover: exit code $ca on x86-64, $cb on ARM64"
cmp -s "$work/recovered.x86.mcap" "$work/recovered.arm64.mcap" \
    || fail "recover: the recovered files differ"
echo "arm64: recover of a cut file: the same file ($(stat -c %s "$work/recovered.arm64.mcap") bytes, exit $ca)"

# A short demo on ARM64, read by the x86-64 build.
arm demo --speedup max --no-live --quiet --duration 3m --seed 5 --out "$work/arm-demo" >/dev/null
made=$(ls "$work"/arm-demo/*.mcap | head -1)
$x86 inspect "$made" >/dev/null || fail "the ARM64 demo's $made does not read on x86-64"
$x86 analyze "$made" --json > "$work/arm-demo.x86.json"
arm analyze "$made" --json > "$work/arm-demo.arm64.json"
python3 tests/py/json_close.py "$work/arm-demo.x86.json" "$work/arm-demo.arm64.json" >/dev/null \
    || fail "the ARM64 demo's analysis differs between the builds"
echo "arm64: demo made on ARM64: reads and analyses alike on both"

# check-config of the shipped configs: the same lines and exit code.
for c in config/roadlog.toml config/vehicle-bajaj-re.toml; do
    set +e
    $x86 check-config "$c" > "$work/cc.x86" 2>&1; ca=$?
    arm check-config "$c" > "$work/cc.arm64" 2>&1; cb=$?
    set -e
    [ "$ca" = "$cb" ] || fail "check-config $c: exit code $ca on x86-64, $cb on ARM64"
    diff "$work/cc.x86" "$work/cc.arm64" || fail "check-config $c: the lines differ"
    echo "arm64: check-config $c: the same $(wc -l < "$work/cc.arm64") line(s), exit $ca"
done
# The shipped daemon config names a receiver and a CAN bus this machine does not have.
$x86 check-config config/roadlog.toml > "$work/cc.x86" 2>&1 || true
for absent in "usb-Racelogic_VBOX_3i-if00 does not exist now" "no network interface \`can0\`"; do
    grep -qF "$absent" "$work/cc.x86" || fail "check-config config/roadlog.toml: no line saying $absent"
done

echo "arm64: all equal"
