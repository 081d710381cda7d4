#!/usr/bin/env python
"""Train a stable-baselines3 agent (PPO, SAC or TD3) on a flapenv environment.

``python train.py`` with no arguments is the project's main job: PPO on the hawkmoth hover.
``python train.py --help`` lists the options; the code and its full documentation are
:mod:`controllers.training` (importable, e.g. by the Ray sweeps of ``controllers.sweep``).
"""

import sys

from controllers.training import main

if __name__ == "__main__":
    sys.exit(main())
