#!/usr/bin/env bash
# One prepared run for a machine with a GPU: correctness on the GPU, then the
# GPU's speed beside PoCL's, all in a few minutes.  Writes everything under
# ${OUT:-device-check}/.
#
#   bash tools/device_check.sh            # DEVICE=nvidia by default
#   DEVICE=amd bash tools/device_check.sh
#   PY=python3 bash tools/device_check.sh # use this environment, install nothing
set -u
OUT=${OUT:-device-check}
DEVICE=${DEVICE:-nvidia}
mkdir -p "$OUT"
# PY=/path/to/python uses an environment that already has the package's
# dependencies (a machine without network); else a fresh venv is installed.
if [ -z "${PY:-}" ]; then
    python3 -m venv "$OUT/venv" && "$OUT/venv/bin/pip" install -q ".[test]" > "$OUT/install.log" 2>&1
    PY="$OUT/venv/bin/python"
else
    export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
fi
"$PY" -m pixmig_cl.cli devices | tee "$OUT/devices.txt"
# The suite on the GPU (kernel references, tiling, end to end); the fuzz test
# only exercises file handling, so it is left to the CPU runs.
PIXMIG_DEVICE=$DEVICE timeout 400 "$PY" -m pytest -q -x -p no:cacheprovider tests \
    --deselect tests/test_fuzz.py > "$OUT/tests-gpu.txt" 2>&1
echo "tests on $DEVICE: exit $? ($(tail -1 "$OUT/tests-gpu.txt"))"
for device in "$DEVICE" cpu; do
    timeout 300 "$PY" tools/bench.py --device "$device" --scales 8 \
        --methods migrate bicubic roundup geodesic --repeats 3 --markdown \
        > "$OUT/bench-$device.md" 2>&1
    echo "bench on $device: exit $?"
done
grep -h "^| migrate\|^| bicubic\|^| roundup\|^| geodesic" "$OUT"/bench-*.md
