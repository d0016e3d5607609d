#!/usr/bin/env bash
# Blender for the add-on's real-host test (tests/plugin/test_blender.py): Debian's package
# (Debian 12: Blender 3.4.1). Installs it with apt-get when run as root and it is missing;
# otherwise says how, and exits 0 so that `make test` runs (the test then skips with a reason).
set -euo pipefail
command -v blender >/dev/null && exit 0
if [ "$(id -u)" -eq 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing blender (Debian package) for tests/plugin/test_blender.py"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends blender >/dev/null
else
    echo "setup: blender is not installed; tests/plugin/test_blender.py will skip" >&2
    echo "setup: install it as root, e.g.: sudo apt-get install --no-install-recommends blender" >&2
fi
