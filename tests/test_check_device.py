"""``scripts/check_device.py`` against the committed reference, on every device present: the
PyElastica cross-checks without PyElastica, and the worm against the stored CPU float64 run."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_device_check_passes_against_the_stored_reference(device, tmp_path):
    md = tmp_path / "check.md"
    res = subprocess.run(
        [sys.executable, "scripts/check_device.py", "--device", device, "--markdown", str(md)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert res.returncode == 0, res.stdout + res.stderr[-2000:]
    rows = [ln for ln in md.read_text().splitlines() if ln.startswith("| ") and ln.endswith(" |")][1:]
    assert len(rows) == 10 and all(ln.endswith("| yes |") for ln in rows)
    if device == "cpu":  # the reference's own device and dtype: the same run (to rounding, across CPUs)
        row = next(ln for ln in rows if ln.startswith("| worm terminus") and "| float64 |" in ln)
        assert float(row.split("|")[3]) < 1e-12


def test_a_missing_reference_is_a_clear_error(tmp_path):
    res = subprocess.run(
        [sys.executable, "scripts/check_device.py", "--device", "cpu", "--reference", str(tmp_path / "none.npz")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2 and "--make-reference" in res.stderr
