"""controllers.benchmark.sweep (python -m controllers.sweep): the Ray Tune grid (one result per trial, train.py's run layout, paired
evaluation episodes), fault retries from Tune checkpoints, resume of an interrupted sweep, and the
IQM / stratified-bootstrap aggregation."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from controllers.benchmark import sweep
from controllers.benchmark.sweep import SweepSpec, iqm, parse_seeds, stratified_bootstrap_ci

ROOT = Path(__file__).resolve().parents[2]
# PPO on 4 envs: 1024-step evaluation (and checkpoint) intervals, 2048 steps in all
TINY = ["--timesteps", "2048", "--eval-freq", "1024", "--episodes", "8", "--periodic-episodes", "4",
        "--set", "ppo.n_envs=4", "--set", "ppo.batch_size=256", "--reps", "2000"]
GRID = ["--env", "hawkmoth", "--method", "ppo", "averaged_lqr", "--seeds", "0", "1"]


# --- the estimator -------------------------------------------------------------------------------
def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # 3, 4, 5, 6
    assert iqm([[0.0], [1.0], [2.0], [3.0], [100.0]]) == pytest.approx(2.0)  # one cut each side of 5
    rows = np.array([[0, 1, 2, 3], [10, 11, 12, 100]], float)
    assert iqm(rows, axis=1) == pytest.approx([1.5, 11.5])


def test_stratified_bootstrap_keeps_every_task_s_share():
    # task 0 scores in {0, 1}, task 1 in {10, 11}: a replicate that kept 4 runs of each task has a
    # mean in [5, 6]; an unstratified resample of the 8 scores would range over [0, 11]
    s = np.array([[0, 10], [1, 11], [0, 11], [1, 10]], float)
    lo, hi = stratified_bootstrap_ci(s, func=np.mean, reps=4000, seed=1)
    assert 5.0 <= lo < hi <= 6.0
    assert stratified_bootstrap_ci(np.full((5, 2), 0.7), reps=100) == pytest.approx((0.7, 0.7))
    assert stratified_bootstrap_ci([[0.3]]) == pytest.approx((0.3, 0.3))  # one run: nothing to resample


def test_bootstrap_interval_covers_the_population_iqm():
    # percentile intervals of the IQM of 20 normal runs cover the population IQM (0) about 95 % of
    # the time (a little less: the percentile bootstrap is known to under-cover for small n)
    rng = np.random.default_rng(7)
    hits = 0
    for i in range(200):
        lo, hi = stratified_bootstrap_ci(rng.normal(size=(20, 1)), reps=1000, seed=i)
        hits += lo <= 0.0 <= hi
    assert 0.85 <= hits / 200 <= 0.99


def test_bootstrap_rejects_bad_input():
    with pytest.raises(ValueError, match="scores"):
        stratified_bootstrap_ci(np.zeros((0, 1)))
    with pytest.raises(ValueError, match="confidence"):
        stratified_bootstrap_ci(np.ones((3, 1)), confidence=1.5)


def test_aggregate_rows_per_scenario_and_over_scenarios():
    recs = [{"env": "e", "method": "m", "seed": s,
             "scenarios": {"a": {k: float(s) for k in sweep.METRICS}, "b": {k: 10.0 + s for k in sweep.METRICS}}}
            for s in range(4)]
    rows = sweep.aggregate(recs, ("a", "b"), reps=500)
    assert [r["scenario"] for r in rows] == ["a", "b", "all"]
    a, b, both = (r["success_rate"] for r in rows)
    assert a["iqm"] == pytest.approx(1.5) and b["iqm"] == pytest.approx(11.5)
    assert both["iqm"] == pytest.approx(iqm([[0, 10], [1, 11], [2, 12], [3, 13]]))
    assert a["ci95"][0] <= a["iqm"] <= a["ci95"][1]
    assert "| e | m | a | 4 |" in sweep.markdown_table(rows)


# --- the settings ------------------------------------------------------------------------------------
def test_parse_seeds():
    assert parse_seeds(["0-4"]) == (0, 1, 2, 3, 4)
    assert parse_seeds(["0", "3,7", "10-11"]) == (0, 3, 7, 10, 11)
    for bad in (["x"], ["3-1"]):
        with pytest.raises(ValueError, match="seeds"):
            parse_seeds(bad)


@pytest.mark.parametrize("kw, match", [
    (dict(envs=("cartpole",)), "unknown env"),
    (dict(methods=("dqn",)), "unknown"),
    (dict(scenarios=("storm",)), "scenarios"),
    (dict(seeds=(-1,)), "seeds"),
    (dict(seeds=(0, 0)), "duplicates"),
    (dict(seeds=()), "empty"),
    (dict(timesteps=0), "timesteps"),
    (dict(eval_episodes=1.5), "eval_episodes"),
    (dict(overrides={"ppo": {"learning_rat": 1e-3}}), "learning_rat"),
    (dict(overrides={"ppo": {"gamma": 2.0}}), "gamma"),
    (dict(overrides={"mpc": {}}), "not an RL method"),
])
def test_spec_rejects_bad_settings(kw, match):
    with pytest.raises((ValueError, TypeError), match=match):
        SweepSpec(**kw)


def test_cli_refuses_an_existing_sweep_and_a_missing_one(tmp_path, capsys):
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "sweep.json").write_text("{}")
    assert sweep.main(GRID + ["--out", str(tmp_path / "s")] + TINY) == 2
    assert "already holds a sweep" in capsys.readouterr().err
    assert sweep.main(["--resume", str(tmp_path / "nothing")]) == 2
    assert "no sweep.json" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sweep.main(["--env", "hawkmoth", "--set", "learning_rate=1"])  # no ALGO. prefix


# --- on a local Ray instance -------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ray_local():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield ray
    ray.shutdown()


@pytest.fixture(scope="module")
def grid(ray_local, tmp_path_factory):
    """2 seeds × (PPO, averaged LQR) on the hawkmoth; every PPO trial fails once after its first
    checkpoint (injected) and is retried from it."""
    out = tmp_path_factory.mktemp("sweep") / "grid"
    rc = sweep.main(GRID + ["--out", str(out), "--inject-fault", "1024"] + TINY)
    return out, rc


def _attempts(out):
    return [json.loads(line) for line in (out / "attempts.jsonl").read_text().splitlines()]


def test_grid_has_one_result_per_trial_in_train_py_layout(grid):
    out, rc = grid
    assert rc == 0
    data = json.loads((out / "trials.json").read_text())
    assert sorted(t["trial"] for t in data["trials"]) == sorted(
        f"hawkmoth__{m}__s{s}" for m in ("ppo", "averaged_lqr") for s in (0, 1))
    assert not data["errors"] and not data["unfinished"]
    for t in data["trials"]:
        nominal = t["scenarios"]["nominal"]
        assert 0.0 <= nominal["success_rate"] <= 1.0 and np.isfinite(nominal["mean_cost"])
        if t["method"] == "ppo":
            run = Path(t["run_dir"])
            assert run.parent == out / "runs" and run.name.startswith(f"hawkmoth__ppo__s{t['seed']}__")
            for f in ("model.zip", "vecnormalize.pkl", "summary.json", "progress.json",
                      "checkpoints/ppo_2048_steps.zip", "checkpoints/ppo_vecnormalize_2048_steps.pkl"):
                assert (run / f).is_file(), f
            summary = json.loads((run / "summary.json").read_text())
            assert summary["complete"] and summary["timesteps"] == 2048 and summary["seed"] == t["seed"]
            assert summary["overrides"] == {"n_envs": 4, "batch_size": 256}
            assert [c[0] for c in t["curve"]] == [1024, 2048]  # the periodic evaluations, once each
        else:
            assert t["curve"] == [] and t["run_dir"] is None


def test_failed_trials_are_retried_from_their_checkpoint(grid):
    out, _ = grid
    att = _attempts(out)
    for s in (0, 1):
        ppo = [a for a in att if a["trial"] == f"hawkmoth__ppo__s{s}"]
        assert len(ppo) == 2 and ppo[1]["resumed_from"] == "checkpoints/ppo_1024_steps.zip"
        run = next((out / "runs").glob(f"hawkmoth__ppo__s{s}__*"))
        tags = [(h["tag"], h["timesteps"]) for h in json.loads((run / "summary.json").read_text())["history"]]
        assert tags == [("periodic", 1024), ("resumed", 1024), ("periodic", 2048), ("final", 2048)]
    assert sum("averaged_lqr" in a["trial"] for a in att) == 2  # never failed: once each


def test_trial_metrics_are_the_evaluator_s_on_paired_episodes(grid):
    from controllers.benchmark.episodes import evaluate_controller
    from controllers.agents import SB3Policy

    out, _ = grid
    data = json.loads((out / "trials.json").read_text())
    t = next(t for t in data["trials"] if t["trial"] == "hawkmoth__ppo__s1")
    seed = 20_000 + sweep.EPISODE_SEED_STRIDE * 1
    r = evaluate_controller(SB3Policy.from_run(t["run_dir"]), "flapenv/HawkmothHover-v0", 8, seed=seed)
    assert t["scenarios"]["nominal"]["mean_cost"] == pytest.approx(r["mean_cost"], rel=1e-12)
    assert t["scenarios"]["nominal"]["success_rate"] == r["success_rate"]


def test_aggregated_outputs_with_intervals(grid):
    out, _ = grid
    rows = json.loads((out / "aggregate.json").read_text())["rows"]
    assert {(r["method"], r["scenario"]) for r in rows} == {("ppo", "nominal"), ("averaged_lqr", "nominal")}
    for r in rows:
        assert r["seeds"] == [0, 1]
        for m in sweep.METRICS:
            lo, hi = r[m]["ci95"]
            assert lo <= r[m]["iqm"] <= hi and min(r[m]["per_seed"]) <= lo and hi <= max(r[m]["per_seed"])
    lqr = next(r for r in rows if r["method"] == "averaged_lqr")
    assert lqr["success_rate"]["iqm"] == 1.0  # the averaged LQR holds the nominal hover
    md = (out / "aggregate.md").read_text()
    assert md.count("\n") == 4 and "IQM [95 % CI]" in md
    assert (out / "final.png").stat().st_size > 10_000 and (out / "curves.png").stat().st_size > 10_000
    # re-aggregation from trials.json alone gives the same table
    assert sweep.aggregate_dir(out, reps=2000) == rows


def test_aggregate_writes_json_on_request(grid, tmp_path, capsys):
    out, _ = grid
    assert sweep.main(["--aggregate", str(out), "--reps", "200", "--json", str(tmp_path / "agg.json")]) == 0
    rows = json.loads((tmp_path / "agg.json").read_text())["rows"]
    assert {(r["method"], r["scenario"]) for r in rows} == {("ppo", "nominal"), ("averaged_lqr", "nominal")}
    assert "| hawkmoth | ppo | nominal | 2 |" in capsys.readouterr().out


def test_interrupted_sweep_resumes_without_rerunning_finished_trials(ray_local, tmp_path):
    out = tmp_path / "resumable"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "controllers.sweep", *GRID, "--out", str(out), "--max-concurrent", "1", *TINY]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines, t0 = [], time.monotonic()
    try:
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("[1/4 trials"):
                proc.send_signal(signal.SIGINT)  # Ctrl-C once the first trial finished
                break
            assert time.monotonic() - t0 < 120, "".join(lines)
        rest, _ = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130, "".join(lines) + rest
    assert "--resume" in rest
    first = _attempts(out)[0]["trial"]
    done = json.loads((out / "trials.json").read_text())
    assert [t["trial"] for t in done["trials"]] == [first]

    assert sweep.main(["--resume", str(out), "--reps", "2000"]) == 0
    att = [a["trial"] for a in _attempts(out)]
    assert att.count(first) == 1  # the finished trial did not run again
    final = json.loads((out / "trials.json").read_text())
    assert len(final["trials"]) == 4 and not final["unfinished"] and not final["errors"]
    assert len(json.loads((out / "aggregate.json").read_text())["rows"]) == 2


def test_search_with_optuna_and_asha_writes_the_best_configuration(ray_local, tmp_path, capsys):
    pytest.importorskip("optuna")
    out = tmp_path / "search"
    argv = ["--search", "--env", "hawkmoth", "--method", "ppo", "--num-samples", "3", "--seeds", "0",
            "--out", str(out)] + TINY
    assert sweep.main(argv) == 0
    printed = capsys.readouterr().out
    best = json.loads((out / "best_config.json").read_text())
    space = set(sweep.SEARCH_SPACES["ppo"](__import__("ray").tune))
    assert space <= set(best["config"]) and best["config"]["n_envs"] in (4, "4")
    assert f"python train.py --env {best['env']} --algo ppo --set" in printed
    data = json.loads((out / "trials.json").read_text())
    assert len(data["trials"]) == 3 and len({json.dumps(t["config"], sort_keys=True) for t in data["trials"]}) == 3
    full = [t for t in data["trials"] if not t["stopped_early"]]
    assert full and best["objective"] == max(t["objective"] for t in full)
    for t in data["trials"]:  # ASHA's rungs: 1024 steps, then the 2048 budget
        assert t["curve"] and t["curve"][0][0] == 1024
        if t["stopped_early"]:  # its objective is that of its last periodic evaluation
            assert t["objective"] == pytest.approx(sweep._objective(*t["curve"][-1][1:]))


def test_config_file_errors_name_the_problem(tmp_path, capsys):
    for text, match in (('env = ["hawkmoth"]\nfoo = 1\n', "unknown keys ['foo']"), ("env = [", "--config"),
                        ('seeds = "4-1"\n', "empty range")):
        (tmp_path / "c.toml").write_text(text)
        with pytest.raises(SystemExit) as ex:
            sweep.main(["--config", str(tmp_path / "c.toml")])
        assert ex.value.code == 2 and match in capsys.readouterr().err


def test_address_joins_a_running_cluster(tmp_path):
    """``--address`` runs the sweep on a cluster started with Ray's own ``ray start --head`` (here
    a one-CPU head on this machine: the sweep must report the cluster's CPUs, not this machine's).
    ``--block`` keeps the head's processes children of the command, so that stopping it stops
    this head only (``ray stop`` would also end the other tests' local instance)."""
    import socket

    ray_cli = Path(sys.executable).parent / "ray"
    if not ray_cli.exists():
        pytest.skip("the ray command is not installed next to this Python")
    with socket.socket() as s:  # a free port for the head's GCS (a local instance may hold 6379)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    marker = Path("/tmp/ray/ray_current_cluster")
    before = marker.read_text() if marker.exists() else None
    head = subprocess.Popen([str(ray_cli), "start", "--head", f"--port={port}", "--num-cpus=1", "--block",
                             "--include-dashboard=false", "--disable-usage-stats"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:
        t0 = time.monotonic()
        while True:  # the head is up once its GCS port accepts connections
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            assert head.poll() is None and time.monotonic() - t0 < 60, "ray start --head did not come up"
            time.sleep(0.5)
        out = tmp_path / "cluster"
        run = subprocess.run([sys.executable, "-m", "controllers.sweep", "--address", f"127.0.0.1:{port}",
                              "--env", "hawkmoth", "--method", "open_loop", "--seeds", "0", "--episodes", "4",
                              "--out", str(out), "--reps", "200"],
                             cwd=ROOT, capture_output=True, text=True, env=env, timeout=180)
        assert run.returncode == 0, run.stdout + run.stderr
        assert "sweep: 1 trials on Ray (1 CPUs" in run.stdout
        assert len(json.loads((out / "trials.json").read_text())["trials"]) == 1
    finally:
        head.send_signal(signal.SIGTERM)
        try:
            head.wait(timeout=60)
        except subprocess.TimeoutExpired:
            head.kill()
        if marker.exists() and marker.read_text() != before:  # ray start's pointer to this (now gone) head
            marker.unlink()


# --- refusals write nothing; damaged or unwritable files are clear errors (no Ray needed) ----------
@pytest.mark.parametrize("text, match", [
    ("set = 5\n", "set must be a table of tables"),              # before: AttributeError traceback
    ("[set]\nppo = 5\n", "set.ppo must be a table of settings"),   # before: TypeError traceback
    ('[set.ppo]\nlearning_rate = "fast"\n', "learning_rate"),
    ('name = 3\n', "name must be a string"),
])
def test_config_set_tables_of_the_wrong_shape_are_usage_errors(text, match, tmp_path, capsys):
    (tmp_path / "c.toml").write_text(text)
    with pytest.raises(SystemExit) as ex:
        sweep.main(["--config", str(tmp_path / "c.toml"), "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert ex.value.code == 2 and match in err and "Traceback" not in err
    assert not (tmp_path / "s").exists()


def test_refused_search_writes_nothing_and_the_corrected_command_runs(tmp_path, capsys, monkeypatch):
    out = tmp_path / "s"
    with pytest.raises(SystemExit) as ex:
        sweep.main(["--search", "--env", "hawkmoth", "--method", "ppo", "sac", "--out", str(out)])
    assert ex.value.code == 2 and "--search tunes one RL algorithm" in capsys.readouterr().err
    # before: sweep.json written, then the corrected command refused ("already holds a sweep")
    assert not out.exists()
    started = []
    monkeypatch.setattr(sweep, "_ray_init", lambda *a, **k: started.append(True) or (_ for _ in ()).throw(
        RuntimeError("stop here")))
    with pytest.raises(RuntimeError, match="stop here"):  # the corrected command gets as far as starting Ray
        sweep.main(["--search", "--env", "hawkmoth", "--method", "ppo", "--out", str(out)])
    assert started and json.loads((out / "sweep.json").read_text())["search"] is True


@pytest.mark.parametrize("content, match", [
    ('{"spec": {"scenarios": ["nominal"]}, "trials": [{"env": ', "not valid JSON"),  # truncated
    ('{"trials": []}', "not a sweep's trials file"),
    ('{"spec": {"scenarios": ["nominal"]}, "trials": 5}', "not a sweep's trials file"),
])
def test_aggregate_of_a_damaged_trials_file_is_a_clear_error(content, match, tmp_path, capsys):
    (tmp_path / "trials.json").write_text(content)
    # before: JSONDecodeError / KeyError traceback
    with pytest.raises(SystemExit) as ex:
        sweep.main(["--aggregate", str(tmp_path)])
    err = capsys.readouterr().err
    assert ex.value.code == 2 and match in err and "Traceback" not in err


def test_sweep_files_that_cannot_be_written_leave_nothing_half_done(tmp_path, capsys, monkeypatch):
    import errno

    (tmp_path / "f").write_text("")  # (root ignores permissions: a file in the way)
    assert sweep.main(GRID + ["--out", str(tmp_path / "f" / "s")] + TINY) == 2
    assert "not a writable directory" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sweep.main(GRID + ["--out", str(tmp_path / "s"), "--json", str(tmp_path / "f" / "x.json")] + TINY)
    assert "--json" in capsys.readouterr().err and not (tmp_path / "s").exists()
    real_fsync = os.fsync

    def full(fd):  # a full disk: every file's bytes fail to reach it
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(os, "fsync", full)
    assert sweep.main(GRID + ["--out", str(tmp_path / "s")] + TINY) == 1  # the spec file
    err = capsys.readouterr().err
    assert "cannot write" in err and "No space left" in err and "Traceback" not in err
    assert not list((tmp_path / "s").iterdir())
    # trials.json of a finished sweep: the previous one stays whole
    spec = SweepSpec(envs=("hawkmoth",), methods=("averaged_lqr",), seeds=(0,))
    (tmp_path / "s" / "trials.json").write_text('{"old": true}')
    with pytest.raises(OSError):
        sweep._finish(tmp_path / "s", spec, [], 1.0, reps=10)
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert json.loads((tmp_path / "s" / "trials.json").read_text()) == {"old": True}
    assert not [p for p in (tmp_path / "s").iterdir() if p.name.endswith(".tmp")]
