#!/bin/busybox sh
# /init of the run-in-vm initramfs (busybox only). Loads the modules, mounts the host's root
# read-only and the project writable over 9p, runs /results/cmd.sh chrooted into the host root
# with its stdout/stderr on two virtio serial ports, writes its exit code to /results/rc and
# powers off. Anything that goes wrong is written to /results/error for the host to report.
/bin/busybox --install -s /bin
export PATH=/bin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev

results_mounted=0
fail() {
    echo "vcan-vm init: $*" >/dev/console
    [ "$results_mounted" = 1 ] && echo "$*" >/results/error
    sync
    poweroff -f
}

while read -r module; do
    insmod "/lib/modules/$module" || fail "insmod $module failed"
done </modules.load

p9="trans=virtio,version=9p2000.L,msize=524288"
mount -t 9p -o "$p9,cache=none" results /results || fail "cannot mount the results share"
results_mounted=1
. /results/guest.conf

# The host's root changes under nobody's feet during a run and is read-only here: let the
# guest cache it (imports over 9p are the slowest part of a guest Python start).
mount -t 9p -o "$p9,ro,cache=loose" hostroot /newroot || fail "cannot mount the host root (9p)"
mount -t proc proc /newroot/proc || fail "cannot mount /proc"
mount -t sysfs sysfs /newroot/sys || fail "cannot mount /sys"
mount -t devtmpfs devtmpfs /newroot/dev || fail "cannot mount /dev"
mkdir -p /newroot/dev/pts /newroot/dev/shm
mount -t devpts devpts /newroot/dev/pts
mount -t tmpfs -o mode=1777 tmpfs /newroot/dev/shm
mount -t tmpfs -o mode=1777 tmpfs /newroot/tmp || fail "cannot mount /tmp"
mount -t tmpfs -o mode=755 tmpfs /newroot/run || fail "cannot mount /run"
# The project may itself live under /tmp (a fresh clone): its mount point is made in the tmpfs.
# cache=loose: the guest keeps what it read and wrote in its page cache (imports from .venv
# take 5 s instead of 8 s); changes made on the host during a run may not be seen by the
# guest, and the guest's writes reach the host at the latest when the share is unmounted.
mkdir -p "/newroot$project_dir"
mount -t 9p -o "$p9,cache=loose" project "/newroot$project_dir" || fail "cannot mount the project $project_dir"

mkdir -p /newroot/tmp/.vcan-vm
cp /results/cmd.sh /results/env.sh /newroot/tmp/.vcan-vm/ || fail "cannot copy the command script"
ip link set lo up

# The virtio serial ports carry the command's output; find them by name.
port_dev() {
    for port in /sys/class/virtio-ports/*; do
        [ "$(cat "$port/name" 2>/dev/null)" = "$1" ] && {
            echo "/dev/${port##*/}"
            return 0
        }
    done
    return 1
}
out_dev=$(port_dev vcanvm.stdout) || fail "no stdout port"
err_dev=$(port_dev vcanvm.stderr) || fail "no stderr port"
[ -e "/newroot$out_dev" ] || fail "$out_dev missing in the guest /dev"

chroot /newroot /bin/bash /tmp/.vcan-vm/cmd.sh </dev/null >"/newroot$out_dev" 2>"/newroot$err_dev"
echo "$?" >/results/rc
sync
umount "/newroot$project_dir" 2>/dev/null
poweroff -f
