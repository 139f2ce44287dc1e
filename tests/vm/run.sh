#!/usr/bin/env bash
# The real-kernel CAN test: boots Debian's kernel under qemu (software emulation; KVM hangs
# here) with a busybox initramfs carrying the host build of examples/vm_can_check.rs (and its
# glibc), which creates vcan0 and drives roadlog's CAN source; then checks its result with tests/it/can_vm.rs.
#
#   tests/vm/run.sh      (needs: qemu-system-x86, busybox-static, cpio; apt access for the kernel)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
work=${VM_WORK:-$root/target/vm}
mkdir -p "$work"
cd "$work"

if [ ! -f vmlinuz ]; then
    pkg=$(apt-cache depends linux-image-amd64 | awk '/Depends: linux-image-[0-9]/ {print $2; exit}')
    echo "vm: kernel package $pkg"
    apt-get download "$pkg"
    rm -rf kroot && dpkg-deb -x "${pkg}"_*.deb kroot
    cp kroot/boot/vmlinuz-* vmlinuz
fi
mods=$(find kroot/lib/modules -name can.ko -o -name can-raw.ko -o -name can-dev.ko -o -name vcan.ko)

# The guest runs the host's build of the example (`cargo test` has built it already) with the
# host's glibc beside it in the initramfs: a static (crt-static) build would compile every
# dependency again for another target, which cost CI 19 minutes.
echo "vm: building the guest binary"
(cd "$root" && cargo build --release --quiet --example vm_can_check)
bin="$root/target/release/examples/vm_can_check"

rm -rf initrd && mkdir -p initrd/{bin,dev,proc,sys,tmp,mods}
cp /bin/busybox initrd/bin/
for a in sh mount mkdir insmod poweroff echo cat sleep; do ln -s busybox "initrd/bin/$a"; done
for m in $mods; do cp "$m" initrd/mods/; done
cp "$bin" initrd/vm_can_check
# Its shared libraries (the dynamic loader and glibc), at the paths it looks them up.
for lib in $(ldd "$bin" | grep -o '/[^ ]*'); do
    mkdir -p "initrd$(dirname "$lib")"
    cp -L "$lib" "initrd$lib"
done
cat > initrd/init <<'INIT'
#!/bin/sh
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
mkdir -p /dev/pts && mount -t devpts devpts /dev/pts
mount -t tmpfs tmp /tmp
for m in can can-raw can-dev vcan; do insmod /mods/$m.ko || echo "insmod $m failed"; done
/vm_can_check
echo "VMEXIT rc=$?"
poweroff -f
INIT
chmod +x initrd/init
(cd initrd && find . | cpio -H newc -o --quiet | gzip -1) > initrd.gz

echo "vm: booting"
rm -f console.log
timeout 900 qemu-system-x86_64 -accel tcg -smp 2 -m 1024 -display none -no-reboot \
    -serial file:console.log -kernel vmlinuz -initrd initrd.gz \
    -append "console=ttyS0 panic=-1 quiet loglevel=3"
grep -a "^VMRESULT " console.log | sed 's/^VMRESULT //' > result.json || true
cat result.json
grep -aq "VMEXIT rc=0" console.log || { echo "vm: guest failed"; tail -30 console.log; exit 1; }
cd "$root"
ROADLOG_VM_RESULT="$work/result.json" cargo test --release --test it -- can_vm:: --nocapture
