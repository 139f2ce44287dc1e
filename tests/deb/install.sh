#!/usr/bin/env bash
# The package test (as root, on a machine that may be changed: CI's): installs the amd64
# .deb with dpkg, checks what it put where, the version's commit, the installed unit
# (systemd-analyze verify and security, exposure at most 2.0) and the shipped config; then
# removes it (the conffile, the token and the recordings stay) and purges it (the config and
# the token go, the recordings stay). Then inspects the arm64 .deb with dpkg-deb.
#
#   tests/deb/install.sh      (after `cargo deb`, see .ci/run)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root"
fail() { echo "deb: $*"; exit 1; }
amd=$(ls target/debian/roadlog_*_amd64.deb | tail -1)
arm=$(ls target/aarch64-unknown-linux-gnu/debian/roadlog_*_arm64.deb target/debian/roadlog_*_arm64.deb 2>/dev/null | tail -1 || true)
[ "$(id -u)" = 0 ] || fail "run as root (it installs the package)"
! dpkg -s roadlog >/dev/null 2>&1 || fail "roadlog is installed already; remove it first"
# A failed check leaves nothing installed (the package was not there before).
trap 'dpkg --purge roadlog >/dev/null 2>&1 || true' EXIT

echo "deb: $amd: $(dpkg-deb -f "$amd" Package Version Architecture Depends | tr '\n' ' ')"

# The glibc each package asks for is at least the newest its binary uses.
for deb in "$amd" "$arm"; do
    [ -n "$deb" ] || continue
    x=$(mktemp -d)
    dpkg-deb -x "$deb" "$x"
    needs=$(objdump -T "$x/usr/bin/roadlog" 2>/dev/null | grep -o 'GLIBC_[0-9.]*' | sed 's/GLIBC_//' | sort -uV | tail -1)
    rm -rf "$x"
    asks=$(dpkg-deb -f "$deb" Depends | sed -n 's/.*libc6 (>= \([0-9.]*\)).*/\1/p')
    [ -n "$needs" ] && [ -n "$asks" ] || fail "$deb: cannot read the glibc it needs ($needs) or asks for ($asks)"
    dpkg --compare-versions "$asks" ge "$needs" \
        || fail "$deb: Depends asks for libc6 >= $asks, the binary needs GLIBC_$needs"
    echo "deb: $deb: the binary needs glibc $needs, the package asks for >= $asks"
done

dpkg -i "$amd"

# The binary and its commit.
commit=$(git rev-parse --short=12 HEAD)
v=$(roadlog --version)
echo "deb: roadlog --version: $v"
case "$v" in *"git $commit"*) ;; *) fail "--version does not name commit $commit" ;; esac

# The user, its groups, the recording folder and the token.
id roadlog | grep -q '(dialout)' || fail "user roadlog is not in dialout: $(id roadlog)"
[ "$(stat -c '%U:%G %a' /var/lib/roadlog)" = "roadlog:roadlog 750" ] \
    || fail "/var/lib/roadlog: $(stat -c '%U:%G %a' /var/lib/roadlog)"
[ "$(stat -c '%U:%G %a' /etc/roadlog/live.token)" = "root:roadlog 640" ] \
    || fail "/etc/roadlog/live.token: $(stat -c '%U:%G %a' /etc/roadlog/live.token)"
token=$(cat /etc/roadlog/live.token)
[ "${#token}" = 64 ] || fail "the token is ${#token} characters, not 64"
dpkg-query -W -f='${Conffiles}\n' roadlog | grep -q ' /etc/roadlog/roadlog.toml ' \
    || fail "/etc/roadlog/roadlog.toml is not a conffile"
for f in /usr/share/doc/roadlog/foxglove-layout.json /usr/share/doc/roadlog/vehicle.md \
    /usr/share/doc/roadlog/examples/99-roadlog-gnss.rules /etc/roadlog/dyno.dbc; do
    [ -f "$f" ] || fail "$f is not installed"
done

# The installed unit.
unit=$(dpkg -L roadlog | grep -E '/systemd/system/roadlog.service$')
grep -q '^ExecStart=/usr/bin/roadlog run --config /etc/roadlog/roadlog.toml' "$unit" \
    || fail "$unit does not start /usr/bin/roadlog"
systemd-analyze verify "$unit"
exposure=$(systemd-analyze security --offline=yes "$unit" 2>/dev/null \
    | sed -n 's/.*Overall exposure level for roadlog.service: \([0-9.]*\).*/\1/p')
echo "deb: $unit: exposure ${exposure:-unknown}"
python3 -c "import sys; e=sys.argv[1]; sys.exit(0 if e and float(e) <= 2.0 else 1)" "$exposure" \
    || fail "$unit: exposure ${exposure:-unknown} is above 2.0"

# The shipped config, checked as the daemon's user would read it: only the absent devices.
set +e
out=$(runuser -u roadlog -- roadlog check-config /etc/roadlog/roadlog.toml 2>&1); rc=$?
set -e
echo "$out" | sed 's/^/deb: check-config: /'
[ "$rc" = 0 ] || fail "check-config /etc/roadlog/roadlog.toml: exit $rc"
echo "$out" | grep -q "does not exist now" || fail "check-config did not report the absent receiver"

# Remove: the edited conffile, the token and a recording stay.
echo "# edited on this box" >> /etc/roadlog/roadlog.toml
echo "not really a recording" > /var/lib/roadlog/roadlog-test.mcap
dpkg -r roadlog
[ ! -e /usr/bin/roadlog ] || fail "remove left /usr/bin/roadlog"
grep -q "edited on this box" /etc/roadlog/roadlog.toml || fail "remove did not keep the edited config"
[ -f /etc/roadlog/live.token ] || fail "remove took the token"
[ -f /var/lib/roadlog/roadlog-test.mcap ] || fail "remove took a recording"
echo "deb: removed: the config, the token and the recordings stay"

# Purge: the config and the token go, the recordings stay.
dpkg --purge roadlog
[ ! -e /etc/roadlog/roadlog.toml ] || fail "purge left /etc/roadlog/roadlog.toml"
[ ! -e /etc/roadlog/live.token ] || fail "purge left the token"
[ -f /var/lib/roadlog/roadlog-test.mcap ] || fail "purge took a recording"
echo "deb: purged: the config and the token are gone, the recordings stay"
rm -f /var/lib/roadlog/roadlog-test.mcap
rmdir /var/lib/roadlog 2>/dev/null || true
userdel roadlog 2>/dev/null || true

# The arm64 package: its architecture and contents.
[ -n "$arm" ] || fail "no arm64 package in target/"
echo "deb: $arm: $(dpkg-deb -f "$arm" Package Version Architecture Depends | tr '\n' ' ')"
[ "$(dpkg-deb -f "$arm" Architecture)" = arm64 ] || fail "$arm is not Architecture: arm64"
listing=$(dpkg-deb -c "$arm")
for p in ./usr/bin/roadlog ./etc/roadlog/roadlog.toml systemd/system/roadlog.service \
    ./usr/share/doc/roadlog/foxglove-layout.json; do
    echo "$listing" | grep -q "$p" || fail "$arm lacks $p"
done
x=$(mktemp -d)
dpkg-deb -x "$arm" "$x"
file -L "$x/usr/bin/roadlog" | grep -q 'ARM aarch64' || fail "$arm's binary: $(file -L "$x/usr/bin/roadlog")"
dpkg-deb -e "$arm" "$x/DEBIAN"
grep -q '^/etc/roadlog/roadlog.toml$' "$x/DEBIAN/conffiles" || fail "$arm: the config is not a conffile"
rm -rf "$x"
echo "deb: the arm64 package holds an ARM64 binary, the unit, the config (a conffile) and the docs"
echo "deb: all checks passed"
