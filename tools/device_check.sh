#!/usr/bin/env bash
# One prepared run for a machine with a GPU: correctness on the GPU, then the
# GPU's speed beside PoCL's, inside one 10-minute command.  Writes everything
# under ${OUT:-device-check}/.
#
#   bash tools/device_check.sh                # the best GPU (DEVICE=gpu)
#   DEVICE=nvidia bash tools/device_check.sh  # a GPU named so
#   PY=python3 bash tools/device_check.sh     # use this environment, install nothing
#   TESTS=240 BENCH=60 bash ...               # seconds for the tests, and per bench run
#   ALLOW_CPU=1 DEVICE=cpu bash ...            # a dry run of the script without a GPU
#
# The lent machines cannot install: run tools/fetch_device_wheels.sh here first
# and carry .whl (its header has the one device command).
#
# It fails (exit 3) when DEVICE does not name a GPU: a substring such as
# "intel" or "amd" can match PoCL's CPU label, and the suite would then pass
# without touching a GPU.  PIXMIG_NO_CPU_FALLBACK=1 makes a GPU failure fail
# the test instead of being redone on the CPU.
set -u -o pipefail
OUT=${OUT:-device-check}
DEVICE=${DEVICE:-gpu}
TESTS=${TESTS:-240}
BENCH=${BENCH:-60}
mkdir -p "$OUT"
# PY=/path/to/python uses an environment that already has the package's
# dependencies (a machine without network); else a fresh venv is installed.
if [ -z "${PY:-}" ]; then
    if ! { python3 -m venv "$OUT/venv" && "$OUT/venv/bin/pip" install -q ".[test]"; } \
            > "$OUT/install.log" 2>&1; then
        echo "install failed; see $OUT/install.log"; tail -5 "$OUT/install.log"; exit 1
    fi
    PY="$OUT/venv/bin/python"
else
    export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}"
fi
"$PY" -m pixmig_cl.cli devices | tee "$OUT/devices.txt"
"$PY" - "$DEVICE" <<'PY' 2>&1 | tee "$OUT/chosen.txt"
import sys
from pixmig_cl.runtime import choose_device, get_runtime
try:
    entry = choose_device(sys.argv[1])
    rt = get_runtime(sys.argv[1])
except Exception as error:  # a probe that fails is not "no GPU"
    print(f"cannot open DEVICE={sys.argv[1]}: {type(error).__name__}: {error}")
    sys.exit(4)
print(f"chosen: {entry.label} ({entry.kind}); build options {' '.join(rt.base_options)}")
sys.exit(0 if entry.kind == "GPU" else 3)
PY
probe=$?
if [ "$probe" = 4 ]; then exit 4; fi
if [ "$probe" != 0 ] && [ "${ALLOW_CPU:-}" != 1 ]; then  # ALLOW_CPU=1: a dry run on a CPU
    echo "DEVICE=$DEVICE is not a GPU: nothing to check"; exit 3
fi
export PIXMIG_DEVICE=$DEVICE PIXMIG_NO_CPU_FALLBACK=1
# Kernel references first, every failure reported (no -x); the fuzz test only
# exercises file handling and is left to the CPU runs.
timeout -k 10 "$TESTS" "$PY" -m pytest -q -p no:cacheprovider --durations=15 \
    --junitxml="$OUT/tests-gpu.xml" \
    tests/test_sobel.py tests/test_springs.py tests/test_forces.py tests/test_interpolate.py \
    tests/test_resample.py tests/test_subpixel.py tests/test_freedom.py \
    tests/test_backproject.py tests/test_roundup.py tests/test_geodesic.py \
    tests/test_watercolor.py tests/test_enrich.py tests/test_warp.py tests/test_slic.py \
    tests/test_tiling.py \
    tests/test_end_to_end.py tests/test_quality_election.py tests/test_runtime.py \
    > "$OUT/tests-gpu.txt" 2>&1
tests=$?
if [ "$tests" = 124 ] || [ "$tests" = 137 ]; then
    echo "tests on $DEVICE: TIMED OUT after $TESTS s (raise TESTS); the log is $OUT/tests-gpu.txt"
else
    echo "tests on $DEVICE: exit $tests ($(tail -1 "$OUT/tests-gpu.txt"))"
fi
grep -E "^(FAILED|ERROR)" "$OUT/tests-gpu.txt" | head -20
bench=0
for device in "$DEVICE" cpu; do
    timeout -k 10 "$BENCH" "$PY" tools/bench.py --device "$device" --scales 8 \
        --methods migrate bicubic --repeats 3 --no-stages --warp --markdown \
        > "$OUT/bench-$device.md" 2>&1
    status=$?
    echo "bench on $device: exit $status"
    [ "$status" = 0 ] || bench=$status
done
grep -h "^| migrate\|^| bicubic\|^| segmentation\|^| total" "$OUT"/bench-*.md
# Non-zero when anything failed: the tests first, then the benchmarks.
if [ "$tests" != 0 ]; then exit "$tests"; fi
exit "$bench"
