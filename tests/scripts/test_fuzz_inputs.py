"""The fuzz script itself, on a tiny budget: it runs, and finds no traceback, hang or changed user file."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_fuzz_inputs_on_a_tiny_budget(tmp_path: Path) -> None:
    summary_path = tmp_path / "summary.json"
    args = ["--formats", "camcube", "--frames", "2", "--cases", "2", "--seconds", "60", "--timeout", "60"]
    args += ["--commands", "info", "--seed", "3", "--cache", str(tmp_path / "cache"), "--json", str(summary_path)]
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "fuzz_inputs.py"), *args],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    summary = json.loads(summary_path.read_text())
    assert summary["cases"] == 2, result.stderr
    assert summary["tracebacks"] == summary["hangs"] == summary["changed_user_files"] == 0, result.stderr
    assert summary["cut_mismatches"] == 0, result.stderr
    assert result.returncode == 0 and "| camcube |" in result.stdout
