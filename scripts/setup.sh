#!/usr/bin/env bash
# Creates .venv with the package and its test tools, and the system libraries Open3D and Qt need.
set -euo pipefail
cd "$(dirname "$0")/.."

SYSTEM_PACKAGES=(libgl1 libegl1 libgl1-mesa-dri libusb-1.0-0 libgomp1 libxkbcommon0 libxcb-cursor0
                 libdbus-1-3 fontconfig libfontconfig1 libxrender1 libglib2.0-0
                 libxcb-icccm4 libxcb-keysyms1  # Qt's xcb platform (a real X display)
                 xvfb)  # the application's tests on a virtual X server (make test-x11)
command -v node >/dev/null || SYSTEM_PACKAGES+=(nodejs npm)

missing=()
for package in "${SYSTEM_PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "ok installed" || missing+=("$package")
done
if ((${#missing[@]})); then
    if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null; then
        echo "setup: installing system libraries: ${missing[*]}"
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}"
    else
        echo "setup: missing system libraries; install them with:"
        echo "  sudo apt-get install -y ${missing[*]}"
    fi
fi

PYTHON=${PYTHON:-python3}
[[ -x .venv/bin/python ]] || "$PYTHON" -m venv .venv
# Every package at the version of requirements-lock.txt (pip's constraints): a fresh clone installs what passed.
LOCK=(-c requirements-lock.txt)
.venv/bin/python -m pip install --quiet "${LOCK[@]}" pip setuptools
# torch first and pinned: an unpinned resolve would pull a multi-gigabyte CUDA build.
.venv/bin/python -m pip install --quiet "${LOCK[@]}" torch
# train: torch, for paak train and the tests; batch: Ray, for paak batch; usd: usd-core, for USDZ export; each for
# its tests
.venv/bin/python -m pip install --quiet "${LOCK[@]}" -e ".[app,dev,train,batch,usd]"
# paak's and app's modules compiled, as pip leaves an installed package and a first run a clone: where
# PYTHONDONTWRITEBYTECODE is set (this machine), every command would compile the 60 modules it imports again (0.1 s).
.venv/bin/python -m compileall -q paak app
# The Khronos glTF validator the export tests run, pinned by tools/gltf/package-lock.json.
if command -v npm >/dev/null; then
    (cd tools/gltf && npm ci --no-audit --no-fund --silent)
else
    echo "setup: npm not found: the glTF validation tests will be skipped"
fi
echo "setup: done; the command is .venv/bin/paak"
