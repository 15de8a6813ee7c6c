#!/usr/bin/env bash
# Installs what the live-scanning tests need (issue 16): Xvfb and xwd for the projector
# window test, xdotool for the calibration walk's key presses, and Aravis (libaravis-dev for the `aravis` feature, aravis-tools for the
# simulated GigE Vision camera `arv-fake-gv-camera-0.8`), and libclang-dev, which the
# `v4l2` feature's bindings (bindgen over linux/videodev2.h) need to build. Idempotent: a second run only
# checks. Called by scripts/setup_checks.sh; the tests say why when a tool is still missing.
# Usage: bash scripts/setup_live.sh
set -uo pipefail
need=()
command -v Xvfb >/dev/null 2>&1 || need+=(xvfb)
command -v xwd >/dev/null 2>&1 || need+=(x11-apps)
command -v xdotool >/dev/null 2>&1 || need+=(xdotool)
command -v arv-fake-gv-camera-0.8 >/dev/null 2>&1 || need+=(aravis-tools)
pkg-config --exists aravis-0.8 2>/dev/null || need+=(libaravis-dev libusb-1.0-0-dev pkg-config)
compgen -G '/usr/lib/llvm-*/lib/libclang.so' >/dev/null || need+=(libclang-dev)
if [ ${#need[@]} -eq 0 ]; then
    exit 0
fi
SUDO=""
[ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1 && SUDO="sudo"
if ! command -v apt-get >/dev/null 2>&1; then
    echo "setup_live: no apt-get; install ${need[*]} by hand for the projector-window and GenICam tests"
    exit 0
fi
$SUDO apt-get update -qq >/dev/null 2>&1
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null 2>&1 ||
    echo "setup_live: could not install ${need[*]} (apt-get failed); the tests needing them will say so"
exit 0
