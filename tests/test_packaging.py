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
    # MIT asks for its text and the copyright notice in every copy.
    assert any(n.endswith(".dist-info/licenses/LICENSE") or n.endswith(".dist-info/LICENSE")
               for n in names), sorted(n for n in names if "dist-info" in n)
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    assert "pixmig = pixmig_cl.cli:console_main" in zipfile.ZipFile(wheel).read(entry_points).decode()


def test_every_package_the_code_imports_is_a_dependency():
    """Review finding: pixmig_cl imports PIL, which only imageio's own
    requirements brought in."""
    tomllib = pytest.importorskip("tomllib")
    import ast
    from importlib.metadata import packages_distributions

    def name(requirement):
        return re.split(r"[<>=!~\[; ]", requirement, maxsplit=1)[0].lower().replace("_", "-")

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = {name(r) for r in project["dependencies"]}
    owners = packages_distributions()
    imported = set()
    for source in (ROOT / "pixmig_cl").glob("*.py"):
        for node in ast.walk(ast.parse(source.read_text())):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                imported.add(node.module.split(".")[0])
    third_party = imported - set(sys.stdlib_module_names) - {"pixmig_cl", "__future__"}
    assert third_party
    for module in sorted(third_party):
        assert module in owners, f"{module} is not installed"
        assert {name(d) for d in owners[module]} & declared, (module, owners[module])
