#!/usr/bin/env bash
# Peer benchmark: IR-SIM running the paper scenario's unicycle tracking loop.
# Creates (once) its own virtual environment bench/peers/.venv-irsim with ir-sim
# and numpy, then runs irsim_bench.py with it, passing all arguments through.
# Only the benchmark's JSON goes to stdout; installer output goes to stderr.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
VENV="$HERE/.venv-irsim"
IRSIM_SPEC="${IRSIM_SPEC:-ir-sim>=2.12,<2.13}"

if [[ ! -x "$VENV/bin/python" ]] || ! "$VENV/bin/python" -c "import irsim, numpy" >/dev/null 2>&1; then
    echo "run_irsim.sh: creating $VENV with $IRSIM_SPEC" >&2
    "${PYTHON:-python3}" -c 'import sys; sys.exit(sys.version_info < (3, 10))' \
        || { echo "run_irsim.sh: ir-sim needs Python >= 3.10 (set PYTHON=...)" >&2; exit 1; }
    "${PYTHON:-python3}" -m venv "$VENV"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check "$IRSIM_SPEC" numpy 1>&2
fi

exec "$VENV/bin/python" "$HERE/irsim_bench.py" "$@"
