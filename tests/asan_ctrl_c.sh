#!/bin/sh
# Manual check, not run in CI: the engine's tests, the double Ctrl-C of a two-thread batch among
# them (tests/test_engine_hardening.py), against an AddressSanitizer build of pendulum._native.
#
#   tests/asan_ctrl_c.sh            # from the checkout, after `make test` made .venv
#
# The extension is built in a scratch copy of pendulum/, generated/ and tests/ with
# -fsanitize=address, and the tests run from there with libasan preloaded into Python (which is
# not itself built with ASan) and leak detection off (CPython keeps memory until exit). Any ASan
# report fails a test: in the Ctrl-C tests it lands in the child's stderr, which must be empty.
set -eu
ROOT=$(cd "$(dirname "$0")/.." && pwd)
PY=${PYTHON:-$ROOT/.venv/bin/python}
SCRATCH=$(mktemp -d)
trap 'rm -rf "$SCRATCH"' EXIT

cd "$ROOT"
tar --exclude='*.so' --exclude='__pycache__' -cf - pendulum generated tests | tar -xf - -C "$SCRATCH"
cd "$SCRATCH"
CFLAGS="-fsanitize=address -fno-omit-frame-pointer -g" LDFLAGS="-fsanitize=address" \
    "$PY" -c "from pendulum._build_native import ffibuilder; ffibuilder.compile(tmpdir='.')" >/dev/null
nm -D pendulum/_native*.so | grep -q __asan_init || { echo "asan_ctrl_c: not an ASan build" >&2; exit 1; }

export PYTHONPATH="$SCRATCH" LD_PRELOAD="$(gcc -print-file-name=libasan.so)" ASAN_OPTIONS=detect_leaks=0
"$PY" -c "import pendulum._native as n, sys; assert n.__file__.startswith(sys.argv[1]), n.__file__" "$SCRATCH"
"$PY" -m pytest -q -p no:cacheprovider tests/test_engine_hardening.py tests/test_batch.py "$@"
