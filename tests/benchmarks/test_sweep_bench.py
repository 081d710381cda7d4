"""Benchmark (issue 13): a 5-seed PPO sweep on the hawkmoth on Ray vs the same five trainings
and evaluations one after another, in one run on this machine.

    python -m pytest -m bench -s tests/benchmarks/test_sweep_bench.py

Equal work: each of the five is ``controllers.training.main`` with the sweep's own arguments
(the tuned PPO configuration, periodic evaluation and checkpoint every 100k steps) followed by
the sweep's final evaluation (100 seeded episodes, nominal). The sweep's wall time includes
starting Ray. Target: sequential / sweep >= 1.8 on 2 cores. Writes the aggregated table to
``<tmp>/sweep/aggregate.md`` and prints it.
"""

import json
import os
import time

import pytest

pytestmark = pytest.mark.bench
SEEDS = (0, 1, 2, 3, 4)


def test_five_seed_ppo_sweep_vs_sequential(tmp_path):
    ray = pytest.importorskip("ray")
    import flapenv
    from controllers import sweep, training
    from controllers.evaluate import evaluate_controller
    from controllers.rl import SB3Policy, config_for

    cfg = config_for("ppo", flapenv.HAWKMOTH_ID)
    t0 = time.perf_counter()
    for s in SEEDS:
        out = tmp_path / "sequential" / f"s{s}"
        argv = ["--algo", "ppo", "--env", flapenv.HAWKMOTH_ID, "--seed", str(s), "--out", str(out), "--no-progress",
                "--eval-episodes", "50", "--threads", "1", "--checkpoint-freq", str(cfg.eval_freq)]
        assert training.main(argv, handle_signals=False) == 0
        evaluate_controller(SB3Policy.from_run(out), flapenv.HAWKMOTH_ID, 100,
                            seed=20_000 + sweep.EPISODE_SEED_STRIDE * s)
    sequential = time.perf_counter() - t0

    t0 = time.perf_counter()
    res = sweep.run_sweep(sweep.SweepSpec(envs=("hawkmoth",), methods=("ppo",), seeds=SEEDS), tmp_path / "sweep",
                          num_cpus=os.cpu_count())
    parallel = time.perf_counter() - t0
    ray.shutdown()
    assert res.success, res.message
    ratio = sequential / parallel
    print(f"\n5-seed PPO on the hawkmoth, {os.cpu_count()} cores: sequential {sequential:.0f} s, Ray sweep "
          f"{parallel:.0f} s (incl. Ray start): {ratio:.2f}x (target >= 1.8)")
    print((tmp_path / "sweep" / "aggregate.md").read_text())
    print(json.dumps({"sequential_s": sequential, "sweep_s": parallel, "ratio": ratio}))
    assert ratio >= 1.8
