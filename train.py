#!/usr/bin/env python
"""Train a stable-baselines3 agent (PPO, SAC or TD3) on a flapenv task.

``python train.py`` with no arguments is the project's main job: PPO on the hawkmoth hover.
``python train.py --help`` lists the options (the vocabulary of :mod:`controllers.cli`); the
code and its full documentation are :mod:`controllers.agents.training` (importable, e.g. by the
Ray sweeps of ``controllers.sweep``).

Model and statistics files (``.zip``, ``.pkl``) are pickles: load (``--resume``) only files from
sources you trust.
"""

import sys

from controllers import cli
from controllers.agents.training import PROG, main

if __name__ == "__main__":
    sys.exit(cli.run(main, prog=PROG))
