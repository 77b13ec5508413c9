#!/usr/bin/env bash
# Create the SocketCAN virtual interface vcan0 for `rig ... -i socketcan -c vcan0`.
#   scripts/setup-vcan.sh          classic CAN (MTU 16)
#   scripts/setup-vcan.sh --fd     CAN FD (MTU 72)
#   scripts/setup-vcan.sh --name vcan1 [--fd]
# Needs Linux with the vcan kernel module and root (or CAP_NET_ADMIN). Where the kernel has no vcan
# module or no AF_CAN (containers, WSL1, macOS), use the loopback bridge instead:
#   rig bus serve &   then   -i remote -c ws://127.0.0.1:54701/   (the default)
set -euo pipefail

name=vcan0
mtu=16
while [[ $# -gt 0 ]]; do
    case "$1" in
        --fd) mtu=72 ;;
        --name) name="${2:?--name needs an interface name}"; shift ;;
        -h|--help) sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "setup-vcan: unknown option '$1' (use --fd, --name NAME)" >&2; exit 2 ;;
    esac
    shift
done

fail() {
    echo "setup-vcan: $1" >&2
    echo "setup-vcan: without SocketCAN use the loopback bridge: 'rig bus serve' and the default -i remote" >&2
    exit 1
}

[[ "$(uname -s)" == Linux ]] || fail "SocketCAN needs Linux (this is $(uname -s))"
command -v ip >/dev/null || fail "the 'ip' command (iproute2) is missing: apt-get install iproute2"
if [[ $EUID -ne 0 ]]; then
    sudo=sudo
    command -v sudo >/dev/null || fail "run as root (or with CAP_NET_ADMIN) to create $name"
else
    sudo=
fi

if ! python3 -c 'import socket, sys; s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW); s.close()' 2>/dev/null; then
    $sudo modprobe can_raw 2>/dev/null || true
fi
if ! ip link show "$name" >/dev/null 2>&1; then
    if ! $sudo modprobe vcan 2>/dev/null && ! grep -qw vcan /proc/modules 2>/dev/null; then
        fail "the kernel has no vcan module (modprobe vcan failed; in a container load it on the host, or the kernel lacks CONFIG_CAN_VCAN)"
    fi
    $sudo ip link add dev "$name" type vcan || fail "could not create $name (ip link add dev $name type vcan)"
fi
$sudo ip link set "$name" down
$sudo ip link set "$name" mtu "$mtu" || fail "could not set MTU $mtu on $name (CAN FD needs kernel vcan with FD support)"
$sudo ip link set up "$name"
python3 -c 'import socket; s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW); s.close()' 2>/dev/null \
    || fail "$name is up but this system has no AF_CAN sockets for python-can (kernel without CONFIG_CAN_RAW)"
echo "setup-vcan: $name up, MTU $mtu ($([[ $mtu == 72 ]] && echo 'CAN FD' || echo 'classic CAN'))"
