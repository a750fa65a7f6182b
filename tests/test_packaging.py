"""The installed package (README: `pip install . && bifac3 serve`) carries every module and the
whole dashboard: build the wheel and compare its contents with the source tree."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # builds a wheel in a subprocess

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_contains_every_module_and_dashboard_file(tmp_path):
    # build from a copy of the tracked files: build/ or *.egg-info left by an editable install would
    # otherwise fill the gaps of a wrong package list
    src = tmp_path / "src"
    files = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True, check=True).stdout
    for name in files.split():
        (src / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, src / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(src)],
                   check=True)
    wheel = next(tmp_path.glob("bifac3-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {str(p.relative_to(ROOT)) for pkg in ("app", "bifac3_model") for p in (ROOT / pkg).rglob("*.py")}
    expected |= {"app/static/" + str(p.relative_to(ROOT / "static")) for p in (ROOT / "static").rglob("*")
                 if p.is_file()}
    missing = sorted(expected - names)
    assert missing == [], f"not in the wheel: {missing}"
    assert any(n.endswith("entry_points.txt") for n in names)
