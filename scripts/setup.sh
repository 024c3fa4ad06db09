#!/usr/bin/env bash
# Installs what dihgen needs on a fresh Debian/Ubuntu machine, idempotently:
#   - Mesa's Vulkan drivers (lavapipe renders on the CPU when there is no GPU),
#   - the MakeHuman data of the `anny` wheel (.deps/mpfb2) for `dihgen character build`,
#   - with --test: the Khronos glTF validator (npm), pycocotools (a venv in .deps/venv), and
#     chromium + chromium-driver for the browser test of `dihgen view`.
set -euo pipefail
cd "$(dirname "$0")/.."

want_test=0
[ "${1:-}" = "--test" ] && want_test=1

if ! ls /usr/share/vulkan/icd.d/lvp_icd.*.json >/dev/null 2>&1; then
    echo "setup: installing mesa-vulkan-drivers (lavapipe, Vulkan on the CPU)"
    sudo=""
    [ "$(id -u)" -ne 0 ] && sudo="sudo"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null
fi

scripts/fetch-anny.sh

if [ "$want_test" = 1 ]; then
    if ! command -v chromedriver >/dev/null 2>&1; then
        echo "setup: installing chromium and chromium-driver (browser test of dihgen view)"
        sudo=""
        [ "$(id -u)" -ne 0 ] && sudo="sudo"
        $sudo apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium chromium-driver >/dev/null
    fi
    if [ ! -f node_modules/gltf-validator/package.json ]; then
        echo "setup: installing the glTF validator (npm ci)"
        npm ci --no-audit --no-fund --loglevel=error
    fi
    if [ ! -x .deps/venv/bin/python3 ] || ! .deps/venv/bin/python3 -c "import pycocotools" 2>/dev/null; then
        echo "setup: installing pycocotools into .deps/venv"
        python3 -m venv .deps/venv
        .deps/venv/bin/pip install -q --disable-pip-version-check pycocotools
    fi
fi
