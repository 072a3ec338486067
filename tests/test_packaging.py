"""The wheel carries every kernel the package loads."""

import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_ships_all_kernels(tmp_path):
    pytest.importorskip("hatchling")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "--no-build-isolation", "-w", str(tmp_path), str(ROOT)], check=True)
    wheel = next(tmp_path.glob("pixmig_cl-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    loaded = set()
    for source in (ROOT / "pixmig_cl").glob("*.py"):
        loaded |= set(re.findall(r'"([a-z_]+\.cl)"', source.read_text()))
    assert loaded
    shipped = {p.name for p in (ROOT / "kernels").iterdir() if p.suffix in (".cl", ".h")}
    for name in sorted(loaded | shipped):
        assert f"pixmig_cl/kernels/{name}" in names, name
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    assert "pixmig = pixmig_cl.cli:console_main" in zipfile.ZipFile(wheel).read(entry_points).decode()
