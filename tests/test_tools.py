"""The benchmark's own migrate pipeline must stay the package's: it rebuilds it
stage by stage (to time each), so a change in the package can leave it behind."""
import sys
from pathlib import Path

import numpy as np

import pixmig_cl

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))

import bench  # noqa: E402


def test_bench_stage_pipeline_equals_upsample(rng):
    image = rng.integers(0, 256, (12, 10, 3), dtype=np.uint8)
    table, identical = bench.stage_times(pixmig_cl, image, 2, None, 2)
    assert identical
    names = [name for name, _ in table]
    assert any(name.startswith("relax") for name in names) and "download" in names
    assert all(seconds >= 0 for _, seconds in table)


def test_the_memory_tool_runs_its_job():
    """README cites tools/memory.py; it had passed an option the command refuses."""
    import subprocess

    tools = Path(__file__).resolve().parent.parent / "tools"
    done = subprocess.run([sys.executable, str(tools / "memory.py"), "--megapixels", "0.01",
                           "--scale", "2", "--method", "bicubic"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert ", exit 0" in done.stdout and "peak RSS" in done.stdout, done.stdout
