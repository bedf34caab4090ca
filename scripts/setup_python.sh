#!/usr/bin/env bash
# Creates (or updates) the project's Python 3.12 virtual environment in .venv with what the
# Python parts need: scikit-learn for the offline baselines of `stork evaluate`.
# Idempotent: a venv that already has everything is left as it is.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${STORK_VENV:-.venv}
source scripts/python312.sh
find_python() {
  python312 && return
  # scikit-learn runs on any recent Python; the ROS 2 wheels of later steps need 3.12.
  if python3 -c 'import sys; sys.exit(sys.version_info < (3, 9))' >/dev/null 2>&1; then
    echo "note: no Python 3.12 found; using $(python3 --version) (enough for scikit-learn)" >&2
    python3 -c 'import sys; print(sys.executable)'; return
  fi
  echo "error: Python 3.12 is required (python3.12 on PATH or a pyenv 3.12 version)" >&2
  exit 1
}
if [ ! -x "$VENV/bin/python" ]; then
  "$(find_python)" -m venv "$VENV"
fi
if ! "$VENV/bin/python" -c 'import sklearn, numpy' >/dev/null 2>&1; then
  "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check 'scikit-learn>=1.5,<2' 'numpy>=1.26,<3'
fi
echo "python venv ready: $VENV ($("$VENV/bin/python" -c 'import sklearn; print("scikit-learn", sklearn.__version__)'))"
