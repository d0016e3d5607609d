#!/usr/bin/env bash
# System libraries that the Python wheels load. Installs them with apt-get when run as root,
# otherwise names what to install and fails.
set -euo pipefail
need=()
ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0' || need+=(libusb-1.0-0)   # open3d
ldconfig -p 2>/dev/null | grep -q 'libgomp.so.1' || need+=(libgomp1)          # open3d, OCP
ldconfig -p 2>/dev/null | grep -q 'libGL.so.1' || need+=(libgl1)              # OCP (build123d)
[ ${#need[@]} -eq 0 ] && exit 0
if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing system libraries: ${need[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
else
    echo "setup: missing system libraries: ${need[*]}" >&2
    echo "setup: install them as root, e.g.: sudo apt-get install ${need[*]}" >&2
    exit 1
fi
