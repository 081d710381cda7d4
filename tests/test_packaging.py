"""Packaging: the environments work without the training stack, and torch is not hard-pinned."""

import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

BLOCK = """
import sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {'torch', 'stable_baselines3', 'control', 'tensorboard'}:
            raise ImportError(f'blocked for the test: {name}')
sys.meta_path.insert(0, _Block())
"""


def test_envs_import_and_step_without_torch_or_sb3():
    code = BLOCK + """
import numpy as np, gymnasium as gym, flapenv
for env_id in (flapenv.HAWKMOTH_ID, flapenv.BIRD_ID):
    e = gym.make(env_id)
    e.reset(seed=0)
    obs, r, *_ = e.step(np.zeros(2, np.float32))
    assert np.all(np.isfinite(obs))
import analysis
assert not any(m.split('.')[0] in ('torch', 'stable_baselines3') for m in sys.modules)
print('ok')
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr


def test_torch_is_pinned_in_constraints_not_in_dependencies():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    deps = meta["dependencies"]
    assert not any(d.startswith("torch") for d in deps)
    assert not any(d.startswith("stable-baselines3") for d in deps)
    train = meta["optional-dependencies"]["train"]
    torch_req = [d for d in train if d.startswith("torch")]
    assert torch_req and "==" not in torch_req[0]
    assert "torch==" in (ROOT / "constraints.txt").read_text()


@pytest.mark.slow
def test_unwritable_numba_cache_compiles_in_memory_and_says_so_once():
    """/proc accepts no new directories, even for root: the kernels must compile in memory."""
    import os

    code = """
import warnings, numpy as np
warnings.simplefilter('default')
import gymnasium as gym, flapenv
e = gym.make(flapenv.HAWKMOTH_ID)
e.reset(seed=0)
obs, *_ = e.step(np.zeros(2, np.float32))
assert np.all(np.isfinite(obs))
from flapenv.models import _jit
assert not _jit.CACHE_ENABLED
print('ok')
"""
    env = dict(os.environ, NUMBA_CACHE_DIR="/proc/flapenv-no-cache")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr
    assert out.stderr.count("numba cache directory is not writable") == 1, out.stderr


def test_headless_rgb_array_rendering_is_silent():
    """No pygame banner, no XDG_RUNTIME_DIR/ALSA noise when rendering off-screen."""
    import os

    code = ("import numpy as np, gymnasium as gym, flapenv\n"
            "e = gym.make(flapenv.HAWKMOTH_ID, render_mode='rgb_array'); e.reset(seed=0)\n"
            "assert e.render().shape == (400, 600, 3)\n")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "XDG_RUNTIME_DIR", "SDL_VIDEODRIVER")}
    # the first process on a cold kernel cache says once that it compiles: the second must be silent
    subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout == "" and out.stderr == "", (out.stdout, out.stderr)


def test_ci_runs_exactly_the_readme_quickstart():
    readme = (ROOT / "README.md").read_text()
    block = readme.split("## Quickstart", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    commands = [c.strip() for c in block.strip().splitlines()]
    assert len(commands) == 2 and "[train,sweep,dev]" in commands[0]  # the sweep tests need Ray
    ci = (ROOT / ".ci" / "run").read_text()
    for c in commands:
        assert c in ci, c
    sweep = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]["sweep"]
    assert any(d.startswith("ray[tune]") for d in sweep) and any(d.startswith("optuna") for d in sweep)


@pytest.mark.slow
def test_the_wheel_holds_everything_the_envs_need(tmp_path):
    """``python -m build --wheel`` builds, and the wheel alone (no source tree on the path, no
    extras) imports, registers every id, loads every shipped cycle and steps the hawkmoth (its
    kernels compile from the wheel's sources: the bird's would only add compile time)."""
    pytest.importorskip("build")
    dist = tmp_path / "dist"
    built = subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(dist), str(ROOT)],
                           capture_output=True, text=True)
    assert built.returncode == 0, built.stdout[-2000:] + built.stderr[-2000:]
    (wheel,) = dist.glob("flapenv-*.whl")
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
    assert {f"flapenv/data/{c}_trim.npz" for c in ("hawkmoth", "bird", "bird_climb", "bird_descend")} <= set(names)
    assert not any(n.startswith("tests/") for n in names)
    site = tmp_path / "site"
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--target", str(site), str(wheel)],
                          capture_output=True, text=True)
    assert inst.returncode == 0, inst.stderr[-2000:]
    code = BLOCK + """
import numpy as np, gymnasium as gym, flapenv
assert flapenv.__file__.startswith(sys.argv[1]), flapenv.__file__
assert len(flapenv.ENV_IDS) == len(flapenv.registry.TASKS)
from flapenv.cycles import SHIPPED, load_trim
for name in SHIPPED:
    load_trim(name)
e = gym.make(flapenv.HAWKMOTH_ID)
e.reset(seed=0)
obs, *_ = e.step(np.zeros(2, np.float32))
assert np.all(np.isfinite(obs))
print('ok')
"""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(site)
    out = subprocess.run([sys.executable, "-c", code, str(site)], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-3000:]
