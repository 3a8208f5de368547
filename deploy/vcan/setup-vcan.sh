#!/usr/bin/env bash
# Bring up virtual CAN interfaces (default: vcan0 for the shared bus, vcan1 for a private
# actuator bus). Idempotent: an interface that already exists as vcan is only set up.
#
# Usage: deploy/vcan/setup-vcan.sh [IFACE...]
# Exit codes: 0 all interfaces up; 1 usage or an interface of another type has the name;
#             2 not root; 3 this kernel has no vcan support (use deploy/vm/run-in-vm).
set -euo pipefail

prog=${0##*/}
# ip and modprobe live in sbin, which a user's PATH may lack.
export PATH="$PATH:/usr/sbin:/sbin"
if [ "$#" -eq 0 ]; then
    set -- vcan0 vcan1
fi
case "${1:-}" in
    -h | --help)
        sed -n '2,8s/^# \{0,1\}//p' "$0"
        exit 0
        ;;
esac

if ! command -v ip >/dev/null 2>&1; then
    echo "$prog: the 'ip' command is missing: install iproute2" >&2
    exit 1
fi

# Prints "vcan" for a vcan interface, "other" for any other existing one, nothing if absent.
# (`ip -details -oneline` names the link kind as a word of its own, e.g. "link/can ... vcan ...")
iface_kind() {
    local details
    details=$(ip -details -oneline link show dev "$1" 2>/dev/null) || return 0
    case " $details " in
        *[[:space:]]vcan[[:space:]]*) echo vcan ;;
        *) echo other ;;
    esac
}

# An interface that already exists and is up needs no privileges: report and carry on.
need_root=0
for iface in "$@"; do
    case "$iface" in
        '' | *[!A-Za-z0-9_.-]*)
            echo "$prog: bad interface name '$iface'" >&2
            exit 1
            ;;
    esac
    if [ "$(iface_kind "$iface")" != vcan ] || ! ip link show dev "$iface" | grep -q '[<,]UP[,>]'; then
        need_root=1
    fi
done
if [ "$need_root" -eq 0 ]; then
    for iface in "$@"; do echo "$prog: $iface is up (vcan)"; done
    exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "$prog: must run as root to create or set up CAN interfaces (try: sudo $0 $*)" >&2
    exit 2
fi

no_vcan() {
    echo "$prog: this kernel has no vcan support: use deploy/vm/run-in-vm ($1)" >&2
    exit 3
}

for iface in "$@"; do
    kind=$(iface_kind "$iface")
    if [ -z "$kind" ]; then
        # vcan may be a module that is not loaded yet; the kernel may also lack it entirely
        # (no CONFIG_CAN_VCAN, or no /lib/modules as in many containers), which `ip` reports
        # as "Unknown device type".
        if ! ip link add dev "$iface" type vcan 2>/dev/null; then
            modprobe vcan 2>/dev/null || true
            if ! err=$(ip link add dev "$iface" type vcan 2>&1); then
                case "$err" in
                    *"Unknown device type"* | *"not supported"*) no_vcan "kernel $(uname -r): $err" ;;
                    *)
                        echo "$prog: cannot create $iface: $err" >&2
                        exit 1
                        ;;
                esac
            fi
        fi
    elif [ "$kind" != vcan ]; then
        echo "$prog: $iface exists but is not a vcan interface" >&2
        exit 1
    fi
    ip link set up dev "$iface"
    echo "$prog: $iface is up (vcan)"
done
