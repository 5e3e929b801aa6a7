#!/usr/bin/env bash
# One entry point that does all the set-up on a fresh machine with only Python 3.
#   ./course.sh lab    create .venv, install, start JupyterLab on notebooks/
#   ./course.sh test   create .venv, install, run the whole test suite
#   ./course.sh demo   create .venv, install, run the instructor's demo
# torch==2.13.0 is installed before the package: an unpinned torch pulls a CUDA build
# of several GB, while 2.13.0 resolves to a CPU build.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
VENV=${VENV:-.venv}
if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install --quiet --upgrade pip
"$VENV/bin/python" -m pip install --quiet "torch==2.13.0"
"$VENV/bin/python" -m pip install --quiet -e ".[dev,baseline]"
cmd=${1:-test}
shift || true
case "$cmd" in
  lab)  exec "$VENV/bin/python" course_lib/lessons/lab.py "$@" ;;  # adds --allow-root as root
  test) exec "$VENV/bin/python" -m pytest "$@" ;;
  demo) exec "$VENV/bin/python" -m course_lib demo "$@" ;;
  *) echo "usage: ./course.sh {lab|test|demo} [args]" >&2; exit 2 ;;
esac
