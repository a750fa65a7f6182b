"""The installed package (README: `pip install . && bifac3 serve`) carries every module and the
whole dashboard: build the wheel and compare its contents with the source tree."""

import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_wheel_contains_every_module_and_dashboard_file(tmp_path):
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(tmp_path), str(ROOT)], check=True)
    wheel = next(tmp_path.glob("bifac3-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {str(p.relative_to(ROOT)) for pkg in ("app", "bifac3_model") for p in (ROOT / pkg).rglob("*.py")}
    expected |= {"app/static/" + str(p.relative_to(ROOT / "static")) for p in (ROOT / "static").rglob("*")
                 if p.is_file()}
    missing = sorted(expected - names)
    assert missing == [], f"not in the wheel: {missing}"
    assert any(n.endswith("entry_points.txt") for n in names)
