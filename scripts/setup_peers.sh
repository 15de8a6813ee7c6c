#!/usr/bin/env bash
# Creates the reference-peers venv (OpenCV contrib + numpy) used by scripts/*.py.
# Not part of CI. Idempotent: re-running only installs what is missing.
# Usage: bash scripts/setup_peers.sh [VENV_DIR]   (default /tmp/peers)
set -euo pipefail
VENV="${1:-/tmp/peers}"
OPENCV_PIN="opencv-contrib-python==5.1.0.95"

if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install -q --upgrade pip
fi

if "$VENV/bin/python" -c 'import cv2, numpy; cv2.structured_light.GrayCodePattern_create(1024, 768)' 2>/dev/null; then
    echo "peers venv ready: $VENV ($("$VENV/bin/python" -c 'import cv2, numpy; print("opencv", cv2.__version__, "numpy", numpy.__version__)'))"
    exit 0
fi

"$VENV/bin/pip" install -q "$OPENCV_PIN" numpy
"$VENV/bin/python" -c 'import cv2, numpy; print("peers venv ready: opencv", cv2.__version__, "numpy", numpy.__version__)'
