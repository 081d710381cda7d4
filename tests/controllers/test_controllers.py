import control
import numpy as np
import pytest

import flapenv
import flapenv.registry
from controllers.benchmark.episodes import evaluate_controller
from controllers.designs.linear import closed_loop_monodromy, floquet_lqr, interval_maps, periodic_dlqr
from controllers.policies import LinearPolicy, ZeroPolicy
from flapenv.envs.control import ControlModel
from flapenv.envs.hawkmoth import HawkmothTask


@pytest.fixture(scope="module")
def hawkmoth():
    task = ControlModel.from_task(HawkmothTask())
    maps = task.interval_maps()
    Q = np.diag(task.reward_weights / task.state_scale ** 2)
    R = np.diag(1.0 / task.action_scale ** 2)
    return task, maps, Q, R


def test_interval_maps_reproduce_floquet_multipliers(hawkmoth):
    task, maps, Q, R = hawkmoth
    mu = np.linalg.eigvals(maps.monodromy)
    ref = task.trim.multipliers
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(ref), atol=1e-5)


def test_periodic_riccati_with_one_interval_is_dlqr(hawkmoth):
    task, maps, Q, R = hawkmoth
    Phi, Gam = maps.monodromy, maps.wingbeat_input_matrix()
    K1, _ = periodic_dlqr(Phi[None], Gam[None], Q, R)
    K2, _, _ = control.dlqr(Phi, Gam, Q, R)
    np.testing.assert_allclose(K1[0], K2, rtol=1e-8, atol=1e-12 * np.abs(K2).max())


def test_floquet_lqr_stabilises_cycle_map_and_full_model(hawkmoth):
    task, maps, Q, R = hawkmoth
    des = floquet_lqr(maps, Q, R)
    assert np.max(np.abs(des.predicted_multipliers)) < 1.0
    mu, M, resid = closed_loop_monodromy(task, des.K, saturate=False)
    assert resid < 1e-6  # the trim cycle is a fixed point of the closed-loop wingbeat map
    assert np.max(np.abs(mu)) < 1.0
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(des.predicted_multipliers), atol=1e-4)


def test_linear_policy_reads_phase_and_scales(hawkmoth):
    task, maps, Q, R = hawkmoth
    K = np.zeros((4, 2, 6))
    K[1, 0, 2] = 1.0  # only at decision 1: δU1 = −δθ
    pol = LinearPolicy(K, task.state_scale, task.action_scale)
    obs = np.zeros(10, np.float32)
    obs[2] = 0.5  # δθ = 0.05 rad
    obs[6], obs[7] = np.cos(np.pi / 2), np.sin(np.pi / 2)  # phase 1/4 -> decision 1
    a, _ = pol.predict(obs)
    assert a[0] == pytest.approx(np.clip(-0.05 / task.action_scale[0], -1, 1)) and a[1] == 0
    obs[6], obs[7] = 1.0, 0.0  # decision 0: no gain
    assert np.all(pol.predict(obs)[0] == 0)


def test_lqr_succeeds_where_open_loop_fails(hawkmoth):
    task, maps, Q, R = hawkmoth
    pol = LinearPolicy.from_design(floquet_lqr(maps, Q, R), task)
    closed = evaluate_controller(pol, flapenv.HAWKMOTH_ID, 20, seed=123)
    open_ = evaluate_controller(ZeroPolicy(2), flapenv.HAWKMOTH_ID, 20, seed=123)
    assert closed["success_rate"] == 1.0 and open_["success_rate"] == 0.0
    assert open_["mean_time_in_envelope_s"] < closed["mean_time_in_envelope_s"]


def test_evaluation_is_the_same_on_any_number_of_threads(hawkmoth):
    task, maps, Q, R = hawkmoth
    pol = LinearPolicy.from_design(floquet_lqr(maps, Q, R), task)
    one = evaluate_controller(pol, flapenv.HAWKMOTH_ID, 40, seed=5, record=2)
    two = evaluate_controller(pol, flapenv.HAWKMOTH_ID, 40, seed=5, record=2, num_threads=2)
    assert one.keys() == two.keys()
    for k in one:
        np.testing.assert_array_equal(np.asarray(one[k], dtype=object if k == "trajectories" else None),
                                      np.asarray(two[k], dtype=object if k == "trajectories" else None), err_msg=k)


@pytest.fixture(scope="module", params=["hawkmoth", "bird"])
def designs(request):
    import gymnasium as gym

    from controllers.benchmark.evaluate import classical_designs
    from flapenv.registry import TASKS

    model = ControlModel.from_env(gym.make(TASKS[request.param].id).unwrapped)
    return request.param, model, classical_designs(model)


def test_averaged_lqr_stabilises_averaged_and_full_system(designs):
    alias, task, cd = designs
    des, mu, resid = cd["designs"]["averaged LQR"]
    ev = des.notes["closed_loop_eigenvalues"]
    assert np.all(ev.real < 0)  # averaged closed loop: open left half-plane
    assert np.max(np.abs(mu)) < 1.0  # full periodic model: inside the unit circle
    assert resid < 1e-6
    # the open-loop averaged model has the right instability count (one unstable mode/pair)
    n_unstable_avg = np.sum(cd["averaged_model"].eigenvalues.real > 1e-9)
    assert n_unstable_avg == np.sum(np.abs(task.trim.multipliers) > 1 + 1e-9)


def test_floquet_lqr_stabilises_both_models(designs):
    alias, task, cd = designs
    des, mu, _ = cd["designs"]["Floquet LQR"]
    assert np.max(np.abs(mu)) < 1.0
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(des.predicted_multipliers), atol=1e-4)


def test_ppo_smoke_train_save_reload_evaluate(tmp_path):
    from controllers.agents import PPOConfig, SB3Policy, make_model, make_training_env

    cfg = PPOConfig(n_envs=8, n_steps=32, batch_size=64, n_epochs=1, total_timesteps=512)
    env = make_training_env(flapenv.HAWKMOTH_ID, cfg.n_envs, seed=0)
    model = make_model("ppo", env, cfg, seed=0)
    model.learn(total_timesteps=cfg.total_timesteps)
    assert model.num_timesteps >= 512
    model.save(tmp_path / "m")
    env.save(str(tmp_path / "vn.pkl"))
    pol = SB3Policy.load(tmp_path / "m.zip", tmp_path / "vn.pkl")
    res = evaluate_controller(pol, flapenv.HAWKMOTH_ID, 4, seed=0, max_episode_steps=8)
    assert 0.0 <= res["success_rate"] <= 1.0 and np.isfinite(res["mean_cost"])
    a1, _ = pol.predict(np.zeros(10, np.float32))
    a2, _ = SB3Policy(model, env).predict(np.zeros(10, np.float32))  # live statistics
    assert a1.shape == (2,) and np.all(np.abs(a1) <= 1)
    np.testing.assert_allclose(a1, a2, atol=1e-6)  # the saved statistics are the live ones


# --- the evaluator refuses a run it cannot evaluate faithfully --------------------------------
def _saved_untrained(env_id, run_dir, algo="ppo", seed=0):
    from controllers.agents import PPOConfig, SACConfig, make_model, make_training_env, save_pair

    env = make_training_env(env_id, 2, seed=seed, norm_reward=algo == "ppo")
    cfg = PPOConfig(n_envs=2, n_steps=8, batch_size=16, n_epochs=1) if algo == "ppo" else \
        SACConfig(n_envs=2, buffer_size=64, net_arch=(8, 8))
    model = make_model(algo, env, cfg, seed=seed)
    run_dir.mkdir(parents=True)
    save_pair(model, env, run_dir / "model.zip")
    env.close()
    return run_dir


@pytest.fixture(scope="module")
def saved_runs(tmp_path_factory):
    from controllers.agents import point_latest

    root = tmp_path_factory.mktemp("runs")
    _saved_untrained(flapenv.HAWKMOTH_ID, root / "hawkmoth__ppo__s0__20250101-000000")
    point_latest(root / "hawkmoth__ppo" / "latest", root / "hawkmoth__ppo__s0__20250101-000000")
    _saved_untrained(flapenv.HAWKMOTH_ID, root / "hawkmoth__ppo__s1__20250101-000001", seed=1)
    _saved_untrained(flapenv.HAWKMOTH_ID, root / "sac_zip_only", algo="sac")  # no run JSON: algo from the zip
    _saved_untrained(flapenv.BIRD_ID, root / "swapped" / "hawkmoth__ppo__s0__20250101-000000")  # a bird model
    point_latest(root / "swapped" / "hawkmoth__ppo" / "latest",  # ... in the hawkmoth slot
                 root / "swapped" / "hawkmoth__ppo__s0__20250101-000000")
    return root


def test_default_agents_follow_the_latest_pointer(saved_runs, tmp_path):
    from controllers.benchmark.evaluate import default_agents

    (label, pol), = default_agents("hawkmoth", saved_runs)
    assert label == "PPO" and pol.vn is not None and "s0__" in pol.source
    assert default_agents("bird", saved_runs) == []  # no bird run: agents are left out, as before


def test_evaluate_refuses_run_without_vecnormalize(saved_runs, tmp_path):
    import shutil

    from controllers.benchmark.evaluate import default_agents
    from controllers.evaluate import main

    d = tmp_path / "hawkmoth__ppo__s0__20250101-000000"
    d.mkdir()
    shutil.copy(saved_runs / "hawkmoth__ppo__s0__20250101-000000" / "model.zip", d / "model.zip")
    from controllers.agents import point_latest

    point_latest(tmp_path / "hawkmoth__ppo" / "latest", d)
    # before: loaded without statistics and scored on raw observations
    with pytest.raises(FileNotFoundError, match="vecnormalize.pkl"):
        default_agents("hawkmoth", tmp_path)
    for argv in (["--runs", str(tmp_path)], ["--agent", str(d / "model.zip")]):
        with pytest.raises(SystemExit) as ex:  # the command refuses before computing anything
            main(["--env", "hawkmoth"] + argv)
        assert ex.value.code == 2


def test_evaluate_refuses_model_of_another_env(saved_runs):
    from controllers.benchmark.evaluate import default_agents
    from controllers.agents import SB3Policy

    # before: a numpy broadcast error deep inside the episode loop
    with pytest.raises(ValueError, match=r"observation shape \(8,\).*HawkmothHover.*\(10,\)"):
        default_agents("hawkmoth", saved_runs / "swapped")
    run = saved_runs / "swapped" / "hawkmoth__ppo__s0__20250101-000000"
    pol = SB3Policy.load(run / "model.zip", run / "vecnormalize.pkl")
    with pytest.raises(ValueError, match="another environment"):
        evaluate_controller(pol, flapenv.HAWKMOTH_ID, 2, seed=0, max_episode_steps=2)


def test_agent_of_any_sb3_algorithm_from_a_bare_zip(saved_runs):
    from controllers.benchmark.evaluate import load_agent
    from controllers.agents import detect_algo

    zp = saved_runs / "sac_zip_only" / "model.zip"
    assert detect_algo(zp) == "sac"
    assert detect_algo(saved_runs / "swapped" / "hawkmoth__ppo__s0__20250101-000000" / "model.zip") == "ppo"
    (env_id, label, pol), = load_agent(str(zp), [flapenv.HAWKMOTH_ID, flapenv.BIRD_ID])  # env from the spaces
    assert (env_id, label, type(pol.model).__name__) == (flapenv.HAWKMOTH_ID, "SAC", "SAC")
    assert load_agent(str(zp), [flapenv.BIRD_ID]) == []  # trained on an env outside --env
    (_, label, _), = load_agent(f"mine={zp}", [flapenv.HAWKMOTH_ID])
    assert label == "mine"


def test_evaluate_command_pools_seeds_and_takes_a_policy_factory(saved_runs, tmp_path, monkeypatch, capsys):
    import json

    from controllers.evaluate import main

    (tmp_path / "my_policies.py").write_text(
        "from controllers.policies import ZeroPolicy\n"
        "def make(env_id):\n"
        "    return ZeroPolicy(2)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "ev.json"
    assert main(["--env", "hawkmoth", "--controllers", "agents", "--no-multipliers", "--episodes", "6",
                 "--scenarios", "nominal", "--no-progress", "--json", str(out),
                 "--agent", str(saved_runs / "hawkmoth__ppo__s*"),  # a pattern: the s0 and s1 runs
                 "--agent", "zero=my_policies:make"]) == 0
    text = capsys.readouterr().out
    assert "| PPO (2 runs) | nominal |" in text and "| zero | nominal | 0% [0%, 39%] |" in text
    assert "multipliers" not in text.lower()
    res = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))["results"]
    ppo = res[flapenv.HAWKMOTH_ID]["PPO"]
    assert ppo["runs"] == 2 and len(ppo["per_run"]) == 2 and set(res[flapenv.HAWKMOTH_ID]) == {"PPO", "zero"}
    rates = [r["success_rate"] for r in ppo["per_run"]]
    assert ppo["success_rate"] == pytest.approx(np.mean(rates))
    lo, hi = ppo["mean_cost_ci95"]  # t interval over the two runs
    assert lo <= ppo["mean_cost"] <= hi
    assert 0.0 <= ppo["violation_rate"] <= 1.0 and ppo["min_worst_margin"] <= ppo["mean_worst_margin"]
    with pytest.raises(SystemExit) as ex:
        main(["--env", "hawkmoth", "--controllers", "agents", "--agent", "no_such_module_xyz:make"])
    assert ex.value.code == 2 and "no_such_module_xyz" in capsys.readouterr().err


def test_confidence_intervals():
    from scipy.stats import binomtest, t

    from controllers.benchmark.episodes import pool_runs, t_interval, wilson_interval

    ci = binomtest(7, 20).proportion_ci(method="wilson")
    assert wilson_interval(7, 20) == pytest.approx((ci.low, ci.high))
    lo, hi = wilson_interval(100, 100)
    assert hi == 1.0 and lo == pytest.approx(100 / (100 + 1.959964 ** 2), rel=1e-6)  # closed form at p = 1
    v = np.array([1.0, 2.0, 4.0, 7.0])
    h = t.ppf(0.975, 3) * v.std(ddof=1) / 2
    assert t_interval(v) == pytest.approx((v.mean() - h, v.mean() + h))
    assert np.isnan(t_interval([1.0])).all()
    runs = [{"success_rate": s, "mean_time_in_envelope_s": 1.0, "mean_cost": c, "mean_effort": 0.1,
             "terminated_rate": 0.0, "mean_final_deviation": 0.1, "episodes": 10, "episode_s": 1.5}
            for s, c in ((1.0, 2.0), (0.9, 3.0), (0.95, 4.0))]
    p = pool_runs(runs)
    assert p["runs"] == 3 and p["success_rate"] == pytest.approx(0.95) and p["success_rate_ci95"][1] <= 1.0
    assert p["mean_cost_ci95"] == pytest.approx(t_interval([2.0, 3.0, 4.0]))


def test_evaluate_controller_reports_intervals():
    from controllers.policies import ZeroPolicy

    r = evaluate_controller(ZeroPolicy(2), flapenv.HAWKMOTH_ID, 8, seed=0, max_episode_steps=40)
    lo, hi = r["success_rate_ci95"]
    assert 0.0 <= lo <= r["success_rate"] <= hi <= 1.0
    lo, hi = r["mean_cost_ci95"]
    assert lo <= r["mean_cost"] <= hi and lo < hi


def test_evaluator_scores_the_terminal_step_of_a_crashing_member():
    """Same-step autoreset: at a terminal step the top-level info is the new episode's; the
    evaluator must read final_info, so a crash shows its terminal deviation (outside the
    envelope), not the fresh episode's near-zero one."""
    import gymnasium as gym

    from controllers.policies import ZeroPolicy

    out = evaluate_controller(ZeroPolicy(2), flapenv.HAWKMOTH_ID, n_episodes=4, seed=0, record=4,
                          env_kwargs={"perturbation": 3.0, "perturbation_direction": "unstable"})
    assert out["terminated_rate"] == 1.0
    bound = ControlModel.from_env(gym.make(flapenv.HAWKMOTH_ID).unwrapped).envelope
    traj = out["trajectories"]  # (steps, members, n), NaN after the episode ended
    for i in range(traj.shape[1]):
        last = traj[np.flatnonzero(np.all(np.isfinite(traj[:, i]), axis=1))[-1], i]
        assert np.any(np.abs(last) > bound), last


def test_evaluator_reports_constraint_violations_and_margins():
    crash = evaluate_controller(ZeroPolicy(2), flapenv.HAWKMOTH_ID, n_episodes=4, seed=0,
                                env_kwargs={"perturbation": 3.0, "perturbation_direction": "unstable"})
    assert crash["violation_rate"] > 0 and crash["min_worst_margin"] < 0  # every episode leaves the envelope
    calm = evaluate_controller(ZeroPolicy(2), flapenv.HAWKMOTH_ID, n_episodes=4, seed=0, max_episode_steps=4,
                               env_kwargs={"perturbation": 0.0})
    assert calm["violation_rate"] == 0 and 0.9 < calm["min_worst_margin"] <= 1.0


def test_summary_table_of_a_saved_evaluation():
    from controllers.benchmark.evaluate import summary_table

    r = {"success_rate": 1.0, "mean_cost": 1.7234, "violation_rate": 0.0,
         "gust": {"success_rate": 0.4, "mean_cost": 240.0, "violation_rate": 0.006}}
    data = {"results": {"flapenv/HawkmothHover-v0": {"Floquet_LQR": r, "mpc": dict(r, gust=None)}}}
    t = summary_table(data, ["nominal", "gust"]).splitlines()
    assert t[0].startswith("| env | controller | success nominal / gust |")
    assert t[2] == "| hawkmoth | Floquet LQR | 100 / 40 % | 1.72 / 240 | 0.000 / 0.006 |"
    assert t[3] == "| hawkmoth | MPC | 100 / — % | 1.72 / — | 0.000 / — |"


# --- the designer's interface, the controller registry and the layers ----------------------------
@pytest.fixture(scope="module", params=["hawkmoth", "bird"])
def control_model(request):
    import gymnasium as gym

    return ControlModel.from_env(gym.make(flapenv.registry.task(request.param).id).unwrapped)


def test_interval_maps_are_the_unbatched_central_differences_bit_for_bit(control_model):
    """The batched cycle maps equal, bit for bit, central differences of single integrations of
    the full model (one trajectory per perturbed state or input)."""
    m = control_model
    maps = m.interval_maps()
    tr, D = m.trim, m.decisions_per_wingbeat
    k, h = tr.n_nodes // D, tr.period / tr.n_nodes
    ex, eu = 1e-6 * np.maximum(m.state_scale, 1e-12), 1e-4 * m.action_scale

    def column(j, dx, du, eps):
        run = lambda s: m.advance(tr.t[[j * k]], (tr.x[j * k] + s * dx)[None], (m.u_trim + s * du)[None], h, k)[0]
        return (run(1.0) - run(-1.0)) / (2 * eps)

    for j in range(D):
        for i in range(m.n_state):
            e = np.eye(m.n_state)[i] * ex[i]
            np.testing.assert_array_equal(maps.Phi[j][:, i], column(j, e, np.zeros(m.n_action), ex[i]))
        for i in range(m.n_action):
            e = np.eye(m.n_action)[i] * eu[i]
            np.testing.assert_array_equal(maps.Gamma[j][:, i], column(j, np.zeros(m.n_state), e, eu[i]))
    assert m.interval_maps() is maps  # cached
    np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(maps.monodromy))), np.sort(np.abs(tr.multipliers)), atol=1e-5)


def test_averaged_model_is_the_flier_average_bit_for_bit(control_model):
    """Hawkmoth: the variation-of-constants average of its study; bird: the phase average of the
    vector field over the env's RK4 grid, trimmed and linearised (the computation written out)."""
    from analysis import linearize

    from flapenv.envs.control import averaged_equilibrium

    m = control_model
    am = m.averaged_model()
    if m.flier_name == "hawkmoth":
        from flapenv.envs.control import _study

        a = _study("hawkmoth").averaged_analysis(m.params, method="exact", gauge="U2=0")
        ref_A, ref_B, ref_x = a.A, a.B, a.x
    else:
        T, t0, u0, N = m.trim.period, m.trim.t[0], m.u_trim, 160

        def fbar(x, u):
            x = np.asarray(x, float)
            u = np.broadcast_to(np.asarray(u, float), x.shape[:-1] + (2,))
            tt = (t0 + T * np.arange(N) / N).reshape((-1,) + (1,) * (x.ndim - 1))
            X, U = np.broadcast_to(x, (N,) + x.shape), np.broadcast_to(u, (N,) + u.shape)
            return np.mean(m.flier.f(np.broadcast_to(tt, X.shape[:-1]), X, U), axis=0)

        sol = averaged_equilibrium(fbar, m.trim.x[:-1].mean(axis=0), u0, free_states=[0, 1, 2, 3], free_inputs=[],
                                   x_scale=[1.0, 1.0, 1.0, 0.1])
        ref_A, ref_B = linearize(fbar, sol.x, u0, eps=np.array([1e-5, 1e-5, 1e-5, 1e-6, 1e-4, 1e-6]))
        ref_x = sol.x
    np.testing.assert_array_equal(am.A, ref_A)
    np.testing.assert_array_equal(am.B, ref_B)
    np.testing.assert_array_equal(am.x_bar, ref_x)
    assert am.success and m.averaged_model() is am


def test_control_model_decodes_the_observation(control_model):
    import gymnasium as gym

    m = control_model
    env = gym.make(flapenv.registry.task(m.task_alias).id)
    obs, info = env.reset(seed=3)
    obs, _, _, _, info = env.step(np.full(m.n_action, 0.25, np.float32))
    dev, j, a_prev = m.decode(obs)
    np.testing.assert_allclose(dev, info["deviation"], rtol=1e-6, atol=1e-12 * m.state_scale.max())
    assert j == 1 and np.all(a_prev == np.float32(0.25))
    assert set(m.obs_layout) == {"deviation", "phase", "previous_action"}
    assert m.decision_interval == env.unwrapped.core.dt and m.task_alias in flapenv.registry.TASKS
    dev2, j2, _ = m.decode(np.stack([obs, obs]))
    assert dev2.shape == (2, m.n_state) and np.all(j2 == 1)


def test_registry_builds_every_classical_controller(control_model):
    from controllers import registry

    m = control_model
    assert registry.names("classical") == ("open_loop", "averaged_lqr", "floquet_lqr", "averaged_lqi",
                                           "floquet_lqi", "mpc")
    assert set(registry.names("trained")) == {"ppo", "sac", "td3"}
    obs = np.zeros((3, m.n_state + 2 + m.n_action), np.float32)
    obs[:, 0], obs[:, m.n_state] = 0.3, 1.0  # a deviation of the first state at phase 0
    for name in registry.names("classical", task=m):
        spec = registry.controller(name)
        assert spec.supports(m.task_alias) and spec.supports(flapenv.registry.task(m.task_alias).id)
        act, _ = spec.build(m).predict(obs)
        assert act.shape == (3, m.n_action) and np.all(np.abs(act) <= 1)
        assert (name == "open_loop") == np.all(act == 0), name
    with pytest.raises(ValueError, match="unknown controller 'lqg'; one of open_loop"):
        registry.controller("lqg")
    with pytest.raises(ValueError, match="trained controller"):
        registry.build("ppo", m)


def _project_imports(path):
    """``[(module, at module level?)]`` of the project modules a source file imports."""
    import ast

    tree = ast.parse(path.read_text())
    pkg = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    if path.name != "__init__.py":
        pkg = pkg.rpartition(".")[0]
    top = {id(n) for n in tree.body}
    top |= {id(n) for s in tree.body if isinstance(s, (ast.Try, ast.If)) for n in ast.walk(s)}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            mods = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for mod in mods:
            if mod.split(".")[0] in ("controllers", "flapenv", "analysis") and _source(mod) is not None:
                out.append((mod, id(node) in top))
    return out


def _source(mod):
    p = ROOT.joinpath(*mod.split("."))
    return p / "__init__.py" if (p / "__init__.py").exists() else (p.with_suffix(".py") if p.with_suffix(".py").exists() else None)


ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]
#: the layered modules: designs, policies, registry, benchmark (evaluation), and the env's interface
LAYERED = sorted([*ROOT.glob("controllers/designs/*.py"), *ROOT.glob("controllers/policies/*.py"),
                  ROOT / "controllers/registry.py", ROOT / "controllers/benchmark/episodes.py",
                  ROOT / "controllers/benchmark/evaluate.py", ROOT / "controllers/benchmark/gain_sweep.py",
                  ROOT / "flapenv/envs/control.py"])


def test_controller_layers_have_no_import_circle_and_no_function_level_imports():
    """The import graph of the controllers package (every import, also inside functions) has no
    cycle, and the layered modules import project modules at module level only."""
    import graphlib

    graph = {}
    for path in [*ROOT.glob("controllers/**/*.py"), ROOT / "flapenv/envs/control.py"]:
        name = ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        deps = {m for m, _ in _project_imports(path)}
        graph[name] = {d.removesuffix(".__init__") for d in deps if d.startswith("controllers") and d != name}
        if path in LAYERED:
            late = [m for m, top in _project_imports(path) if not top]
            assert not late, f"{name} imports {late} inside a function"
    graphlib.TopologicalSorter(graph).prepare()  # raises CycleError naming the circle


def test_layered_modules_import_alone_without_deprecated_paths():
    """Each layered module imports in a fresh interpreter, with DeprecationWarning an error (no
    module of the new layout goes through an old path)."""
    import subprocess
    import sys

    mods = [".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__") for p in LAYERED]
    code = ("import importlib, sys, warnings\nwarnings.simplefilter('error', DeprecationWarning)\n"
            "for m in sys.argv[1:]:\n    importlib.import_module(m)\n    print(m)\n")
    r = subprocess.run([sys.executable, "-c", code, *mods], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]


def test_old_paths_warn_and_still_serve():
    import controllers.averaged as old_averaged
    import controllers.evaluate as old_evaluate
    import controllers.linear as old_linear
    import controllers.lqi as old_lqi
    import controllers.mpc as old_mpc
    from controllers.benchmark import episodes
    from controllers.designs import linear

    with pytest.warns(DeprecationWarning, match="controllers.designs.linear.interval_maps"):
        assert old_linear.interval_maps is linear.interval_maps
    with pytest.warns(DeprecationWarning, match="flapenv.registry.TASKS"):
        assert old_evaluate.ALIASES["bird_climb"] == flapenv.BIRD_CLIMB_ID
    with pytest.warns(DeprecationWarning, match="task_weights"):
        assert old_evaluate.lqr_weights is linear.task_weights
    with pytest.warns(DeprecationWarning):
        assert old_evaluate.evaluate_controller is episodes.evaluate_controller
    with pytest.warns(DeprecationWarning):
        assert old_lqi.steady_state_deviation is episodes.steady_state_deviation
    with pytest.warns(DeprecationWarning):
        old_mpc.PeriodicMPC
    with pytest.warns(DeprecationWarning):
        assert old_averaged.alias_of(HawkmothTask()) == "hawkmoth"
    with pytest.raises(AttributeError):
        old_linear.averaged_lqr  # the continuous averaged LQR is gone


def test_a_controller_registered_once_is_a_row_of_the_evaluator(tmp_path, monkeypatch):
    """Adding a controller is one ControllerSpec: the evaluator (and the sweep and the video tool,
    which read the same registry) runs it without further edits."""
    import json

    from controllers import registry
    from controllers.benchmark.evaluate import main
    from controllers.designs.linear import task_weights

    def cheap(model):  # the Floquet LQR with ten times the input weight
        Q, R = task_weights(model)
        return floquet_lqr(model.interval_maps(), Q, 10 * R, name="cheap Floquet LQR")

    spec = registry.ControllerSpec("cheap_lqr", "cheap Floquet LQR", "classical", design=cheap,
                                   policy=LinearPolicy.from_design)
    monkeypatch.setitem(registry._CONTROLLERS, spec.name, spec)
    out = tmp_path / "ev.json"
    assert main(["--env", "hawkmoth", "--controllers", "cheap_lqr", "floquet_lqr", "--episodes", "4",
                 "--scenarios", "nominal", "--no-multipliers", "--no-progress", "--json", str(out)]) == 0
    res = json.loads(out.read_text())["results"][flapenv.HAWKMOTH_ID]
    assert set(res) == {"cheap_lqr", "Floquet_LQR"} and res["cheap_lqr"]["success_rate"] == 1.0
    assert res["cheap_lqr"]["mean_effort"] < res["Floquet_LQR"]["mean_effort"]
