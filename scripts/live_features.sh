#!/usr/bin/env bash
# Prints the cargo flag that turns on the live-scanning backends (the projector window, GenICam
# through Aravis, V4L2) when this machine can build and test them, and nothing otherwise:
#   --features lumetric-cli/aravis,lumetric-cli/v4l2,lumetric-live/window
# Every cargo call of a run uses the same flag, so cargo resolves the dependencies' features once
# and compiles the library once (a `-p` selection or another feature set resolves them anew and
# recompiles the library and its dependencies: 7–8 min of a CI run).
#   LUMETRIC_LIVE=1  require the backends: exit 1 naming what is missing (CI sets it)
#   LUMETRIC_LIVE=0  never turn them on
#   unset            on when Xvfb, xwd, xdotool, arv-fake-gv-camera-0.8, aravis-0.8 (pkg-config)
#                    and libclang (for the v4l2 bindings) are all here (scripts/setup_live.sh
#                    installs them)
set -uo pipefail
want="${LUMETRIC_LIVE:-}"
case "$want" in
    "" | 0 | 1) ;;
    *) echo "LUMETRIC_LIVE=$want: expected 1 (require the live backends) or 0" >&2; exit 1 ;;
esac
[ "$want" = 0 ] && exit 0
missing=()
for tool in Xvfb xwd xdotool arv-fake-gv-camera-0.8 pkg-config; do
    command -v "$tool" >/dev/null 2>&1 || missing+=("$tool")
done
pkg-config --exists aravis-0.8 2>/dev/null || missing+=("aravis-0.8 (libaravis-dev)")
compgen -G '/usr/lib/llvm-*/lib/libclang.so*' >/dev/null || missing+=("libclang (libclang-dev)")
if [ ${#missing[@]} -gt 0 ]; then
    if [ "$want" = 1 ]; then
        echo "LUMETRIC_LIVE=1 but the live backends cannot be built and tested here: missing ${missing[*]} (bash scripts/setup_live.sh installs them)" >&2
        exit 1
    fi
    exit 0
fi
echo "--features lumetric-cli/aravis,lumetric-cli/v4l2,lumetric-live/window"
