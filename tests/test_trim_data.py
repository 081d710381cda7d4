"""Shipped trim cycles: what the solvers produce today, validated on load, tied to their
parameters (an environment never flies a cycle solved for other parameters)."""

import dataclasses
import json
import zipfile

import gymnasium as gym
import numpy as np
import pytest

import flapenv
from flapenv.trimming import GRID_STEPS, cache_dir, mismatch, solve_trim, trim_for
from flapenv.models.bird import BirdParams
from flapenv.models.hawkmoth import HawkmothParams
from flapenv.cycles import REGENERATE, TrimCycle, TrimFileError, load_trim


@pytest.mark.parametrize("name", list(flapenv.cycles.SHIPPED))
def test_shipped_cycle_matches_a_fresh_solve(name):
    shipped = load_trim(name)
    fresh = solve_trim(name)
    assert shipped.n_nodes == fresh.n_nodes == GRID_STEPS[name]
    assert shipped.period == pytest.approx(fresh.period, rel=1e-14)
    scale = np.max(np.abs(fresh.x), axis=0) + 1e-12
    assert np.max(np.abs(shipped.x - fresh.x) / scale) < 1e-6
    np.testing.assert_allclose(np.sort_complex(shipped.multipliers), np.sort_complex(fresh.multipliers), atol=1e-6)
    for k, v in fresh.inputs.items():
        assert shipped.inputs[k] == pytest.approx(v, rel=1e-6, abs=1e-12)
    # the full parameter record, bird included (its amplitude is the solve's unknown, compared above)
    from flapenv.trimming import trim_key
    assert trim_key(name, shipped.params, shipped.inputs) == trim_key(name, fresh.params, shipped.inputs)


@pytest.mark.parametrize("name", list(flapenv.cycles.SHIPPED))
def test_shipped_cycle_is_periodic_and_floquet_consistent(name):
    tc = load_trim(name)
    assert tc.validate() is None
    assert np.max(np.abs(tc.x[-1] - tc.x[0]) / (np.abs(tc.x).max(axis=0) + 1e-12)) < 1e-8
    mu = np.linalg.eigvals(tc.stm[-1])
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(tc.multipliers), atol=1e-10)
    # the periodic Floquet basis is T-periodic: P(T) = P(0)
    P = tc.floquet_basis()
    np.testing.assert_allclose(P[-1], P[0], atol=1e-8 * np.abs(P[0]).max())


def test_round_trip(tmp_path):
    tc = load_trim("bird")
    back = TrimCycle.load(tc.save(tmp_path / "x.npz"))
    np.testing.assert_array_equal(back.x, tc.x)
    assert back.inputs == tc.inputs and back.meta == tc.meta


# -- damaged files: every error names the file and the regeneration command -------------------
def _raw(path):
    with np.load(path) as d:
        return {k: d[k] for k in d.files}


def _write(path, arrays):
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _damage_cases(tmp_path):
    good = load_trim("hawkmoth").save(tmp_path / "good.npz")
    data = good.read_bytes()
    cases = {}
    p = tmp_path / "truncated.npz"
    p.write_bytes(data[: len(data) // 2])
    cases["truncated"] = p
    p = tmp_path / "random.npz"
    p.write_bytes(np.random.default_rng(0).bytes(4096))
    cases["random bytes"] = p
    p = tmp_path / "empty.npz"
    p.write_bytes(b"")
    cases["empty"] = p
    # bit flip inside the stored x array: checksum (or zip CRC) catches it
    raw = _raw(good)
    raw["x"] = raw["x"].copy()
    raw["x"].view(np.uint64)[3, 1] ^= np.uint64(1 << 20)
    p = tmp_path / "bitflip.npz"
    _write(p, raw)
    cases["bit-flipped array"] = p
    # consistent checksum but invalid content: NaN states, period 0 / -1, fake multipliers
    tc = load_trim("hawkmoth")
    for label, change in (("NaN state", {"x": np.where(np.arange(tc.x.size).reshape(tc.x.shape) == 5, np.nan, tc.x)}),
                          ("period 0", {"period": 0.0}), ("period -1", {"period": -1.0}),
                          ("fake multipliers", {"multipliers": tc.multipliers * 0.5}),
                          ("not periodic", {"x": tc.x + np.linspace(0, 1e-3, tc.x.shape[0])[:, None]})):
        bad = dataclasses.replace(tc, **change)
        cases[label] = bad.save(tmp_path / f"{label.replace(' ', '_')}.npz")
    raw = _raw(good)
    head = json.loads(str(raw["header"]))
    head.pop("checksum")
    raw["header"] = np.array(json.dumps(head))
    p = tmp_path / "nochecksum.npz"
    _write(p, raw)
    cases["no checksum"] = p
    return cases


def test_damaged_trim_files_fail_with_the_file_and_the_fix(tmp_path):
    for label, path in _damage_cases(tmp_path).items():
        with pytest.raises(TrimFileError) as e:
            TrimCycle.load(path)
        msg = str(e.value)
        assert str(path) in msg and REGENERATE in msg, (label, msg)
    with pytest.raises(TrimFileError, match="not found"):
        TrimCycle.load(tmp_path / "missing.npz")


def test_trim_file_is_a_zip_without_pickles():
    path = flapenv.cycles.DATA_DIR / "bird_trim.npz"
    with zipfile.ZipFile(path) as z:
        assert all(n.endswith(".npy") for n in z.namelist())
    load_trim("bird")  # allow_pickle=False load succeeds


# -- parameters and cycles belong together ------------------------------------------------------
def test_mismatch_names_the_parameter():
    tc = load_trim("hawkmoth")
    assert mismatch("hawkmoth", tc, HawkmothParams()) is None
    why = mismatch("hawkmoth", tc, dataclasses.replace(HawkmothParams(), m_b=0.0017))
    assert "m_b" in why and "0.0017" in why
    bird = load_trim("bird")
    # the bird's flapping amplitude is the solve's unknown: any starting amplitude matches
    assert mismatch("bird", bird, BirdParams().with_amplitude(40.0)) is None
    why = mismatch("bird", bird, dataclasses.replace(BirdParams(), r_sh_z=-0.06))
    assert "r_sh_z" in why
    # a climb cycle is defined by its amplitude: the level cycle is not one
    assert mismatch("bird_climb", load_trim("bird_climb"), BirdParams()) is None
    assert "45.5" in mismatch("bird_climb", bird, BirdParams())
    with pytest.raises(ValueError, match="m_b"):
        trim_for("hawkmoth", dataclasses.replace(HawkmothParams(), m_b=0.0017), solve=False)


def test_env_with_other_parameters_solves_caches_and_never_flies_the_default_cycle(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("FLAPENV_CACHE_DIR", str(tmp_path))
    p = dataclasses.replace(HawkmothParams(), m_b=0.00170)  # 3 % heavier
    env = gym.make(flapenv.HAWKMOTH_ID, params=p)
    err = capsys.readouterr().err
    assert "solving the hawkmoth trim cycle" in err and "m_b" in err
    trim = env.unwrapped.task.trim
    default = load_trim("hawkmoth")
    assert trim.params["m_b"] == 0.0017
    assert trim.inputs["U1"] > default.inputs["U1"]  # a heavier animal needs more torque
    assert list((cache_dir() / "trim").glob("hawkmoth-*.npz"))
    # the env flies its own cycle: zero action stays on it
    env.reset(seed=0, options={"perturbation": 0.0})
    for _ in range(8):
        _, _, term, _, info = env.step(np.zeros(2, np.float32))
        assert not term
    assert np.max(np.abs(info["deviation"]) / env.unwrapped.core.scale) < 1e-5
    # second construction: from the cache, silently
    env2 = gym.make(flapenv.HAWKMOTH_ID, params=p)
    assert "solving" not in capsys.readouterr().err
    np.testing.assert_array_equal(env2.unwrapped.task.trim.x, trim.x)
    # an explicit trim must fit the parameters
    with pytest.raises(ValueError, match="m_b"):
        gym.make(flapenv.HAWKMOTH_ID, params=p, trim=default)


@pytest.mark.parametrize("kw, err, match", [
    (dict(trim="x"), TypeError, "trim"),
    (dict(params=1), TypeError, "params"),
    (dict(trim=load_trim("bird")), ValueError, "bird"),
])
def test_bad_trim_and_params_arguments(kw, err, match):
    with pytest.raises(err, match=match):
        gym.make(flapenv.HAWKMOTH_ID, **kw)


def test_deprecated_module_paths_still_work_and_warn():
    """flapenv.trim, flapenv.analyses.{trim,hawkmoth,bird}: the new modules, with a warning."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    code = """
import warnings
warnings.simplefilter("error", DeprecationWarning)
import flapenv.cycles, flapenv.trimming, flapenv.studies.hawkmoth, flapenv.studies.bird
for old, new in [("flapenv.analyses.trim", flapenv.trimming), ("flapenv.analyses.hawkmoth", flapenv.studies.hawkmoth),
                 ("flapenv.analyses.bird", flapenv.studies.bird)]:
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        mod = __import__(old, fromlist=["x"])
    assert mod is new and any(new.__name__ in str(x.message) for x in w), (old, w)
import flapenv.trim
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    assert flapenv.trim.TrimCycle is flapenv.cycles.TrimCycle
assert "flapenv.cycles" in str(w[0].message)
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
    for old, new in (("flapenv.trim", "flapenv.cycles"), ("flapenv.analyses.trim", "flapenv.trimming")):
        out = subprocess.run([sys.executable, "-m", old, "hawkmoth"], capture_output=True, text=True, cwd=root)
        assert out.returncode == 0 and out.stdout.startswith("hawkmoth: T ="), out.stderr
        assert "DeprecationWarning" in out.stderr and new in out.stderr
