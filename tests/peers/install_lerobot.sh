#!/usr/bin/env bash
# lerobot 0.4.4 (LeRobot dataset format v3.0) in a venv that persists on this machine: the
# tests check lfdpipe's LeRobot datasets with lerobot's own loader and statistics. lerobot ≥ 0.5
# needs Python ≥ 3.12; 0.4.4 is the newest that installs on Python 3.11. About 8 GB (torch with
# its CUDA libraries) and 5 minutes the first time; nothing when it is already there.
set -euo pipefail
VENV="${LFDPIPE_LEROBOT_VENV:-$HOME/.cache/lfdpipe-lerobot}"
if "$VENV/bin/python" -c 'import lerobot, importlib.metadata as m; assert m.version("lerobot") == "0.4.4"' 2>/dev/null; then
    echo "lerobot 0.4.4 present in $VENV"
    exit 0
fi
python3 -m venv "$VENV"
"$VENV/bin/pip" install --quiet --disable-pip-version-check lerobot==0.4.4 pyarrow pandas
echo "lerobot 0.4.4 installed in $VENV"
