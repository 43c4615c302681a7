"""`orchardnav --help` stays instant: the CLI module imports no heavy library."""

import subprocess
import sys


def test_cli_import_loads_no_heavy_dependency():
    code = (
        "import sys, orchardnav.cli\n"
        "heavy = ('numpy', 'scipy', 'matplotlib', 'pymap3d', 'pynmea2', 'pyubx2', 'rosbags',"
        " 'pydantic', 'joblib', 'dask', 'osqp', 'optuna')\n"
        "print(','.join(m for m in heavy if m in sys.modules))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == ""


def test_help_lists_every_command():
    r = subprocess.run(
        [sys.executable, "-m", "orchardnav", "--help"], capture_output=True, text=True
    )
    assert r.returncode == 0
    for cmd in ("run", "scenarios", "scenario", "inspect", "route", "evaluate", "replay", "tune"):
        assert cmd in r.stdout
