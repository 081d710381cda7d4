"""The declarations drive everything: registration, the two env classes, the aliases, the
deprecated class names and the manuals (whose numbers are the declaration arrays)."""

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest

import flapenv
from flapenv import registry
from flapenv.envs.scalar import FlierEnv
from flapenv.envs.vector import FlierVectorEnv

ALIASES = ("hawkmoth", "bird", "hawkmoth_altitude", "hawkmoth_gusts", "bird_climb", "bird_gusts", "bird_descend")


def test_tasks_in_registration_order_and_ids():
    assert tuple(registry.TASKS) == ALIASES
    assert registry.ENV_IDS == flapenv.ENV_IDS == tuple(t.id for t in registry.TASKS.values())
    assert set(registry.FLIERS) == {"hawkmoth", "bird"}
    assert flapenv.BIRD_DESCEND_ID == "flapenv/BirdDescend-v0"
    for alias, spec in registry.TASKS.items():
        assert spec.alias == alias and registry.task(alias) is spec and registry.task(spec.id) is spec
        assert registry.alias_of(spec.id) == alias
        assert spec.flier in registry.FLIERS
        assert set(spec.scenarios) <= set(registry.SCENARIOS)
        assert ("gust" in spec.scenarios) == (spec.gust_schedule is None)


def test_unknown_names_list_the_allowed_ones():
    with pytest.raises(ValueError, match="bird_descend"):
        registry.task("bird_dive")
    with pytest.raises(ValueError, match="BirdDescend"):
        registry.alias_of("bird_descend")  # an alias is not an id


@pytest.mark.parametrize("alias", ALIASES)
def test_registration_passes_the_alias_to_both_env_classes(alias):
    spec = registry.TASKS[alias]
    gs = gym.spec(spec.id)
    assert gs.kwargs == {"task": alias}
    assert gs.max_episode_steps == spec.max_episode_steps and gs.reward_threshold == spec.reward_threshold
    env = gym.make(spec.id)
    venv = gym.make_vec(spec.id, num_envs=2, vectorization_mode="vector_entry_point")
    assert type(env.unwrapped) is FlierEnv and type(venv) is FlierVectorEnv
    for u in (env.unwrapped, venv):  # the declaration's arrays reach the runtime task and the core
        f = registry.FLIERS[spec.flier]
        assert u.task_spec is spec and u.task.name == spec.name
        np.testing.assert_array_equal(u.task.state_scale, f.state_scale)
        np.testing.assert_array_equal(u.core.env_bound, f.envelope)
        np.testing.assert_array_equal(u.core.weights, f.reward_weights)
        assert u.task.state_names == f.state_names == tuple(u.task.flier.state_names)
        assert u.task.action_names == f.action_names and u.task.wind_components == f.wind_components
        assert u.cfg.decisions_per_wingbeat == spec.decisions_per_wingbeat
        assert (u.cfg.gust_schedule is None) == (spec.gust_schedule is None)
        if spec.gust_schedule is not None:
            assert u.cfg.gust_schedule == type(u.cfg.gust_schedule)(**spec.gust_schedule)
    assert FlierEnv(task=alias).task_spec is spec  # the class takes the alias or the id directly
    assert FlierVectorEnv(1, task=spec.id).task_spec is spec


def test_env_arguments_are_the_declared_ones():
    with pytest.raises(TypeError, match=r"climb_m.*allowed"):
        gym.make(flapenv.BIRD_ID, climb_m=0.01)
    with pytest.raises(TypeError, match="target"):  # the descent fixes its target
        gym.make(flapenv.BIRD_DESCEND_ID, target="climb")
    with pytest.raises(ValueError, match="task must be one of"):
        FlierEnv(task="bird_dive")


def _table_rows(text, header):
    """Rows (as lists of cells) of the markdown table under the line containing ``header``."""
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith("| " + header))
    rows = []
    for line in lines[i + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


@pytest.mark.parametrize("alias", ALIASES)
def test_manual_numbers_are_the_declaration_arrays(alias):
    spec = registry.TASKS[alias]
    f = spec.flier_spec
    text = flapenv.manual(alias)
    assert text == flapenv.manual(spec.id) and spec.id in text and spec.summary in text
    rows = _table_rows(text, "index | observation")
    n = f.n_state
    scales = [float(re.search(r"\)/([0-9.e+-]+)$", r[1]).group(1)) for r in rows[:n]]
    bounds = [float(r[3].lstrip("±")) for r in rows[:n]]
    np.testing.assert_allclose(scales, f.state_scale)
    np.testing.assert_allclose(bounds, np.asarray(f.envelope) / np.asarray(f.state_scale), rtol=1e-6)
    w = re.search(r"weights ``w = \(([^)]*)\)``", text).group(1)
    np.testing.assert_allclose([float(x) for x in w.split(",")], f.reward_weights)
    env = re.search(r"``\|δx\| > \(([^)]*)\)``", text).group(1)
    np.testing.assert_allclose([float(x.split()[0]) for x in env.split(",")], f.envelope)
    assert f"registered: {spec.max_episode_steps} decisions" in text
    assert f"``decisions_per_wingbeat={spec.decisions_per_wingbeat}``" in text
    for a in f.arguments + spec.arguments:
        assert f"``{a.name}={a.default!r}``" in text
    assert "## Parameters and the trim solve" in text
    # the old per-class docstrings are the same rendering
    name = {"hawkmoth": "HawkmothHoverEnv", "bird": "BirdFlightEnv", "hawkmoth_altitude": "HawkmothAltitudeEnv",
            "hawkmoth_gusts": "HawkmothGustsEnv", "bird_climb": "BirdClimbEnv", "bird_gusts": "BirdGustsEnv"}.get(alias)
    if name is not None:
        with pytest.warns(DeprecationWarning):
            cls = getattr(flapenv.envs, name)
        assert cls.__doc__.endswith(text)
    assert gym.make(spec.id).unwrapped.manual() == text


def test_bird_manual_says_what_the_trim_solve_replaces():
    text = flapenv.manual("bird")
    assert "amplitude" in text.split("## Parameters and the trim solve")[1].split("##")[0]
    assert "UserWarning" in text


@pytest.mark.parametrize("stem, alias", [("HawkmothHover", "hawkmoth"), ("BirdClimb", "bird_climb")])
def test_deprecated_class_names_warn_and_behave_as_the_id(stem, alias):
    from flapenv.envs import hawkmoth, bird

    home = hawkmoth if stem.startswith("Hawkmoth") else bird
    for mod in (flapenv.envs, home):
        with pytest.warns(DeprecationWarning, match=alias):
            getattr(mod, stem + "Env")
        with pytest.warns(DeprecationWarning, match=alias):
            getattr(mod, stem + "VectorEnv")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        Env, VEnv = getattr(home, stem + "Env"), getattr(home, stem + "VectorEnv")
    old, new = Env(), gym.make(registry.TASKS[alias].id).unwrapped
    assert isinstance(old, FlierEnv) and old.task_spec.alias == alias
    o1, _ = old.reset(seed=3)
    o2, _ = new.reset(seed=3)
    a = np.array([0.3, -0.2], np.float32)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(old.step(a)[0], new.step(a)[0])
    v = VEnv(2, 10)
    assert isinstance(v, FlierVectorEnv) and v.max_episode_steps == 10 and v.task_spec.alias == alias


def test_old_module_paths_warn():
    from flapenv.envs import base, core

    for mod, name, new in ((core, "FlierCore", "simulation"), (core, "FlierTask", "tasks"),
                           (base, "FlierEnv", "scalar"), (base, "make_config", "config")):
        with pytest.warns(DeprecationWarning, match=new):
            obj = getattr(mod, name)
        assert obj is getattr(__import__(f"flapenv.envs.{new}", fromlist=[name]), name)


def test_control_model_is_built_from_the_env(monkeypatch):
    from flapenv.envs import control

    seen = []
    monkeypatch.setattr(control.ControlModel, "from_env", classmethod(lambda cls, env: seen.append(env) or "model"))
    env = gym.make(flapenv.HAWKMOTH_ID).unwrapped
    venv = gym.make_vec(flapenv.BIRD_ID, num_envs=2, vectorization_mode="vector_entry_point")
    assert env.control_model() == "model" and venv.control_model() == "model"
    assert seen == [env, venv]


def test_the_environments_page_is_the_rendered_manuals():
    """docs/environments.md is what ``python -m flapenv.envs.manual --write`` renders."""
    from pathlib import Path

    from flapenv.envs.manual import PAGE, page

    root = Path(__file__).resolve().parents[2]
    assert (root / PAGE).read_text() == page(), "stale: python -m flapenv.envs.manual --write"
