"""The examples run (at a tiny budget) and report what they promise."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_cleanrl_ppo_runs_and_reports_a_success_rate():
    pytest.importorskip("torch")
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, str(ROOT / "examples" / "cleanrl_ppo.py"), "--total-timesteps", "4096",
                          "--eval-episodes", "8"], capture_output=True, text=True, timeout=120, env=env, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    m = re.search(r"success rate (\d+)% over 8 seeded episodes", out.stdout)
    assert m is not None, out.stdout[-2000:]
    assert 0 <= int(m.group(1)) <= 100
