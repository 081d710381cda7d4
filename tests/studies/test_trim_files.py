"""Trim files and the trim cache under damage and concurrency, parameters without a trim cycle,
and the climbing/descending targets of non-default parameters.

* Any single-bit corruption of a trim file is a :class:`TrimFileError` naming the file and what
  is wrong (a seal over the whole file: arrays, JSON header, zip metadata, the seal itself).
* A damaged cache entry is discarded with a warning naming it and re-solved; concurrent writers
  and readers of one entry never see a partial file.
* Parameters for which no trim exists (no air, no weight) are refused naming the parameter; a
  solve that does not converge is a ValueError saying so.
* ``bird_climb`` / ``bird_descend`` are defined by their climb rate: for other parameters the
  amplitude is solved for the shipped cycles' rate, and the env flies that rate.
"""

import dataclasses
import functools
import os
import struct
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import flapenv
from flapenv import trimming
from flapenv.cycles import DATA_DIR, REGENERATE, TrimCycle, TrimFileError, load_trim
from flapenv.models.bird import BirdParams
from flapenv.models.hawkmoth import HawkmothParams
from flapenv.trimming import TrimCacheWarning, cache_dir, climb_rate, mismatch, target_climb_rate, trim_for

ROOT = Path(__file__).resolve().parents[2]
#: A cheap non-default solve: a 3 % heavier hawkmoth (one hover shooting, ~1 s).
HEAVY_MOTH = dataclasses.replace(HawkmothParams(), m_b=0.00170)


def _small_cycle() -> TrimCycle:
    """A valid cycle with a small file: the shipped hover cycle on every 30th node (still a
    uniform grid over one period, periodic, multipliers = eigenvalues of stm[-1])."""
    tc = load_trim("hawkmoth")
    return dataclasses.replace(tc, t=tc.t[::30].copy(), x=tc.x[::30].copy(), stm=tc.stm[::30].copy())


def _flip(data: bytes, bit: int) -> bytes:
    b = bytearray(data)
    b[bit // 8] ^= 1 << (bit % 8)
    return bytes(b)


def _assert_trim_file_error(path, label):
    with pytest.raises(TrimFileError) as e:
        TrimCycle.load(path)
    assert str(path) in str(e.value) and e.value.reason, (label, str(e.value))
    return e.value


# -- trim files: every corruption is a TrimFileError ---------------------------------------------
def test_every_single_bit_flip_of_a_small_trim_file_is_a_trim_file_error(tmp_path):
    path = _small_cycle().save(tmp_path / "small.npz")
    data = path.read_bytes()
    assert TrimCycle.load(path).validate() is None and len(data) < 4000
    reasons = {}
    for bit in range(8 * len(data)):  # every bit: local headers, arrays, JSON header, directory, seal
        with pytest.raises(TrimFileError) as e:  # what load does after its one read of the file
            TrimCycle.from_bytes(_flip(data, bit), source=path)
        assert str(path) in str(e.value) and REGENERATE in str(e.value), (bit, str(e.value))
        reasons[e.value.reason] = reasons.get(e.value.reason, 0) + 1
    assert sum(reasons.values()) == 8 * len(data) and all(reasons), reasons


def _sections(data: bytes) -> dict:
    """Byte ranges of a sealed trim file: per member its local header, data and data descriptor,
    the central directory, the end-of-directory record and the seal (the archive comment)."""
    import io

    seal = flapenv.cycles._SEAL_LEN
    eocd = len(data) - seal - 22
    out = {}
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        infos = sorted(z.infolist(), key=lambda i: i.header_offset)
        ends = [i.header_offset for i in infos[1:]] + [z.start_dir]
        for i, end in zip(infos, ends):
            n_name, n_extra = struct.unpack("<HH", data[i.header_offset + 26:i.header_offset + 30])
            start = i.header_offset + 30 + n_name + n_extra  # the local extra field, not the directory's
            out[f"{i.filename} local header"] = (i.header_offset, start)
            out[f"{i.filename} data"] = (start, start + i.compress_size)
            if end > start + i.compress_size:
                out[f"{i.filename} data descriptor"] = (start + i.compress_size, end)
        out["central directory"] = (z.start_dir, eocd)
    out["end of central directory"] = (eocd, len(data) - seal)
    out["seal"] = (len(data) - seal, len(data))
    return out


def test_seeded_bit_flips_in_every_section_of_a_shipped_file_are_trim_file_errors(tmp_path):
    data = (DATA_DIR / "hawkmoth_trim.npz").read_bytes()
    sections = _sections(data)
    assert "header.npy data" in sections and sum(b - a for a, b in sections.values()) == len(data)
    rng = np.random.default_rng(20261218)
    path = tmp_path / "hawkmoth_trim.npz"
    for label, (a, b) in sections.items():
        for bit in rng.integers(8 * a, 8 * b, size=25):
            path.write_bytes(_flip(data, int(bit)))
            _assert_trim_file_error(path, f"{label}, bit {bit}")


@pytest.mark.parametrize("damage", ["truncated", "appended", "zeroed block", "empty", "unsealed npz"])
def test_other_damage_is_a_trim_file_error_naming_the_file_and_the_fix(tmp_path, damage):
    data = _small_cycle().to_bytes()
    path = tmp_path / "bad.npz"
    if damage == "truncated":
        data = data[:-100]
    elif damage == "appended":
        data = data + b"\0"
    elif damage == "zeroed block":
        data = data[:200] + bytes(64) + data[264:]
    elif damage == "empty":
        data = b""
    else:  # a plain npz with the right arrays and header but no seal
        with np.load(_small_cycle().save(tmp_path / "sealed.npz")) as d:
            np.savez(path, **{k: d[k] for k in d.files})
        data = path.read_bytes()
    path.write_bytes(data)
    err = _assert_trim_file_error(path, damage)
    assert REGENERATE in str(err)


# -- the trim cache ------------------------------------------------------------------------------
def _counting_solver(monkeypatch):
    calls = []
    real = trimming.solve_trim

    def solve(name, params=None):
        calls.append(name)
        return real(name, params)

    monkeypatch.setattr(trimming, "solve_trim", solve)
    return calls


@pytest.mark.parametrize("damage", ["bit flip", "deflate block type", "truncated", "garbage"])
def test_a_damaged_cache_entry_is_discarded_with_a_warning_and_re_solved(tmp_path, monkeypatch, damage):
    monkeypatch.setenv("FLAPENV_CACHE_DIR", str(tmp_path))
    calls = _counting_solver(monkeypatch)
    first = trim_for("hawkmoth", HEAVY_MOTH, verbose=False)
    (path,) = (cache_dir() / "trim").glob("hawkmoth-*.npz")
    data = path.read_bytes()
    first_data = _sections(data)["header.npy data"][0]
    reserved = bytearray(data)
    reserved[first_data] |= 0b110  # BTYPE = 11 of the first deflate block: zlib refuses the stream
    bad = {"bit flip": _flip(data, 8 * (len(data) // 2) + 3), "deflate block type": bytes(reserved),
           "truncated": data[: len(data) // 3], "garbage": np.random.default_rng(1).bytes(len(data))}[damage]
    path.write_bytes(bad)
    with pytest.warns(TrimCacheWarning, match=path.name) as rec:
        env = gym.make(flapenv.HAWKMOTH_ID, params=HEAVY_MOTH)
    (msg,) = [str(w.message) for w in rec if issubclass(w.category, TrimCacheWarning)]
    assert "discarding the damaged trim cache entry" in msg
    assert calls == ["hawkmoth", "hawkmoth"]  # re-solved, not read
    np.testing.assert_array_equal(env.unwrapped.task.trim.x, first.x)
    TrimCycle.load(path)  # the entry is whole again, and used from now on
    trim_for("hawkmoth", HEAVY_MOTH, verbose=False)
    assert calls == ["hawkmoth", "hawkmoth"]


@pytest.mark.parametrize("where", ["under a file", "full disk"])
def test_an_unwritable_trim_cache_solves_in_memory_and_says_so(tmp_path, monkeypatch, capsys, where):
    """A cache that cannot be written (a file in the way, or a full disk) costs the cache entry,
    never the env: the cycle is solved, flown and reported as not cached; no file is left."""
    if where == "under a file":
        (tmp_path / "f").write_text("x")
        monkeypatch.setenv("FLAPENV_CACHE_DIR", str(tmp_path / "f" / "cache"))
    else:
        monkeypatch.setenv("FLAPENV_CACHE_DIR", str(tmp_path))

        def full(self, path):
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(TrimCycle, "save", full)
    env = gym.make(flapenv.HAWKMOTH_ID, params=HEAVY_MOTH)
    err = capsys.readouterr().err
    assert "not cached" in err, err
    assert np.isfinite(env.reset(seed=0)[0]).all()
    leftovers = [p for p in tmp_path.rglob("*") if p.is_file() and p.name != "f"]
    assert not leftovers, leftovers


_RACE = textwrap.dedent('''
    import os, sys, time
    from pathlib import Path
    role, go, out, n = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3]), int(sys.argv[4])
    from flapenv.cycles import TrimCycle, TrimFileError, load_trim
    import flapenv.trimming as T
    from flapenv.models.hawkmoth import HawkmothParams
    import dataclasses
    p = dataclasses.replace(HawkmothParams(), m_b=0.00170)
    tc = load_trim("hawkmoth")

    def fake_solve(name, params=None):  # the race is under test here, not the physics
        time.sleep(0.05)
        return dataclasses.replace(tc, meta=dict(tc.meta, params=T.params_record(params)))

    T.solve_trim = fake_solve
    path = T.cache_dir() / "trim" / "race.npz"
    while not go.exists():
        time.sleep(0.005)
    bad = []
    for i in range(n):
        try:
            if role == "writer":
                tc.save(path)
            elif role == "reader":
                if path.exists():
                    TrimCycle.load(path)
            else:  # solver: trim_for from a cold or warm cache
                got = T.trim_for("hawkmoth", p, verbose=False)
                assert got.params["m_b"] == 0.0017
        except Exception as e:
            bad.append(f"{role} {i}: {type(e).__name__}: {e}")
    out.write_text("\\n".join(bad))
''')


def test_concurrent_writers_readers_and_solvers_never_see_a_partial_file(tmp_path):
    script = tmp_path / "race.py"
    script.write_text(_RACE)
    go = tmp_path / "go"
    env = dict(os.environ, PYTHONPATH=str(ROOT), FLAPENV_CACHE_DIR=str(tmp_path / "cache"))
    roles = [("writer", 60), ("writer", 60), ("reader", 200), ("reader", 200), ("solver", 3), ("solver", 3)]
    procs = [subprocess.Popen([sys.executable, str(script), role, str(go), str(tmp_path / f"{k}.out"), str(n)],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k, (role, n) in enumerate(roles)]
    time.sleep(0.5)
    go.touch()
    for k, p in enumerate(procs):
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0, (roles[k], err[-2000:])
        assert (tmp_path / f"{k}.out").read_text() == "", (roles[k], (tmp_path / f"{k}.out").read_text()[:2000])
    trim = tmp_path / "cache" / "trim"
    TrimCycle.load(trim / "race.npz")
    (solved,) = trim.glob("hawkmoth-*.npz")
    assert TrimCycle.load(solved).params["m_b"] == 0.0017
    assert sorted(f.name for f in trim.iterdir()) == sorted(["race.npz", solved.name])  # no temporary files left


# -- parameters without a trim cycle ---------------------------------------------------------------
@pytest.mark.parametrize("change, param", [(dict(rho=0.0), "rho"), (dict(g=0.0), "g")])
def test_hawkmoth_parameters_without_a_hover_cycle_are_refused_by_name(change, param, tmp_path, monkeypatch):
    monkeypatch.setenv("FLAPENV_CACHE_DIR", str(tmp_path))
    with pytest.raises(ValueError) as e:
        gym.make(flapenv.HAWKMOTH_ID, params=dataclasses.replace(HawkmothParams(), **change))
    msg = str(e.value)
    assert "no hawkmoth trim cycle exists" in msg and f"HawkmothParams.{param} = 0.0" in msg, msg
    assert "theta0" not in msg and ("no lift" if param == "rho" else "no weight") in msg
    assert not (tmp_path / "trim").exists()  # refused before any solve


def test_a_bird_without_weight_has_no_trim_cycle():
    b = BirdParams()
    p = dataclasses.replace(b, body=dataclasses.replace(b.body, g=0.0))
    for name in ("bird", "bird_climb"):
        with pytest.raises(ValueError, match=r"no bird\w* trim cycle exists.*BirdParams\.body\.g = 0\.0.*no weight"):
            trim_for(name, p)


def test_a_solve_that_does_not_converge_is_a_value_error_that_says_so(tmp_path, monkeypatch):
    import flapenv.studies.hawkmoth as sh

    monkeypatch.setenv("FLAPENV_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(sh, "hover_orbit", functools.partial(sh.hover_orbit, max_iter=1))
    with pytest.raises(ValueError, match="no hawkmoth trim cycle found for these parameters.*did not converge"):
        trim_for("hawkmoth", HEAVY_MOTH, verbose=False)
    assert not list(tmp_path.rglob("*.npz"))  # nothing cached


# -- climbing and descending targets are defined by their climb rate --------------------------------
def test_climb_target_of_a_heavier_bird_climbs_at_the_shipped_rate(tmp_path, monkeypatch):
    monkeypatch.setenv("FLAPENV_CACHE_DIR", str(tmp_path))
    b = BirdParams()
    heavy = dataclasses.replace(b, body=dataclasses.replace(b.body, mass=1.5))
    want = target_climb_rate("bird_climb")
    assert want == pytest.approx(0.1196, abs=1e-4)  # the shipped cycle's rate (45.5 deg, 1.2 kg)
    env = gym.make("flapenv/BirdClimb-v0", params=heavy)
    task = env.unwrapped.task
    target = task.trim
    assert target.params["body"]["mass"] == 1.5
    assert climb_rate(target) == pytest.approx(want, abs=1e-6)
    # fly the target: one wingbeat of the model from its first node at the env's trim input
    flier, h = task.flier, target.period / target.n_nodes
    x, xs = target.x[:1].copy(), []
    for k in range(target.n_nodes):
        xs.append(x[0].copy())
        x = flier.advance(np.array([target.t[k]]), x, task.u_trim[None, :], h, 1).x
    xs = np.array(xs)
    flown = float(np.mean(xs[:, 0] * np.sin(xs[:, 3]) - xs[:, 1] * np.cos(xs[:, 3])))
    assert flown == pytest.approx(want, abs=1e-6)
    # a heavier bird climbs at a larger amplitude than its level flight, inside the action range
    assert 0.0 < task.amplitude_offset_deg * -1 < 3.0
    # the descent target too, and the fixed 45.5 deg cycle of these parameters is refused: it descends
    down = trim_for("bird_descend", heavy, verbose=False)
    assert target_climb_rate("bird_descend") < 0
    assert climb_rate(down) == pytest.approx(target_climb_rate("bird_descend"), abs=1e-6)
    from flapenv.studies.bird import bird_amplitude_cycle

    old = bird_amplitude_cycle(45.5, heavy, n_steps=160, x_guess=task.start_trim.x[0])
    why = mismatch("bird_climb", old, heavy)
    assert why is not None and "climbing at -0.1" in why, why
    # the default parameters keep the shipped cycles, bit for bit
    for name in ("bird_climb", "bird_descend"):
        shipped = load_trim(name)
        got = trim_for(name, b, solve=False)
        assert got.x.tobytes() == shipped.x.tobytes() and got.inputs == shipped.inputs
        assert mismatch(name, shipped, b) is None
