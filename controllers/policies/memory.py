"""Per-member memory of a policy across the steps of an episode."""

from __future__ import annotations

import numpy as np

__all__ = ["EpisodeState"]


class EpisodeState:
    """Per-member memory of a policy across the steps of an episode (integrators, warm starts),
    for the batched evaluator, which calls ``predict(obs)`` once per step for all members.

    Reset when an episode starts, in this order of precedence:

    * ``predict(obs, episode_start=mask)`` (SB3's convention: ``True`` where ``obs`` is the first
      observation of an episode);
    * ``reset(mask=None)``: the hook for an evaluator that knows when members reset (``None``:
      all members);
    * otherwise (``auto_reset=True``, default) a member whose previous-action slots in the
      observation are exactly 0 is taken to start an episode: the env resets them to 0 and the
      vector env's same-step autoreset hands out the new episode's observation, while during an
      episode these policies output an exactly zero action only when their memory is zero too
      (on the trim with nothing integrated), where a reset changes nothing. A change of the batch
      size also resets everything.
    """

    def _init_memory(self, B):
        raise NotImplementedError

    def _reset_members(self, mask):
        raise NotImplementedError

    def reset(self, mask=None):
        """Clear the memory of the members in ``mask`` (boolean (B,); ``None``: all)."""
        if getattr(self, "_B", None) is None:
            return
        if mask is None:
            mask = np.ones(self._B, bool)
        mask = np.asarray(mask, bool).reshape(-1)
        if mask.shape != (self._B,):
            raise ValueError(f"reset mask must have shape ({self._B},), got {mask.shape}")
        if mask.any():
            self._reset_members(mask)

    def _prepare(self, B, a_prev, episode_start):
        if getattr(self, "_B", None) != B:
            self._B = B
            self._init_memory(B)
        if episode_start is not None:
            self.reset(np.broadcast_to(np.asarray(episode_start, bool).reshape(-1), (B,)))
        elif self.auto_reset:
            self.reset(np.all(a_prev == 0.0, axis=1))
