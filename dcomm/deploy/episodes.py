"""Episodes side by side at execution: :func:`play` asks a ``step`` function for the agents' actions.

Whether the agents live in this process (:mod:`dcomm.deploy.eval`) or in others
(:mod:`dcomm.deploy.processes`) is the ``step`` function's business. An env with a
``reference_return()`` method (the grid's shortest paths) is scored against it.
"""

from __future__ import annotations

import hashlib
import time
from typing import Any, Callable

import torch
from torch import Tensor

from dcomm.rl.keys import GROUP

Step = Callable[[int, list[Tensor], Tensor], Tensor]  # (step, obs per agent, active) -> actions (N, A)


def play(env, step: Step, agents: int) -> dict[str, Any]:
    """One episode in each of ``env``'s slots until all are done; ``step`` gives the actions.

    Returns ``episodes`` (``return``: the agents' mean, ``length`` per slot), ``actions_sha256`` (a digest of every
    action taken in an active slot, in order), ``step_ms`` (the time of each ``step`` call) and, for an
    env with ``reference_return()``, ``oracle_return`` (its mean over the same starts).
    """
    td = env.reset()
    n = env.batch_size[0]
    reference = getattr(env, "reference_return", None)
    best = reference().double() if callable(reference) else None
    ret, length = torch.zeros(n, dtype=torch.float64), torch.zeros(n, dtype=torch.long)
    active = torch.ones(n, dtype=torch.bool)
    digest, step_ms = hashlib.sha256(), []
    for t in range(env.max_steps):
        obs = td[GROUP, "observation"]
        start = time.perf_counter()
        actions = step(t, [obs[:, i] for i in range(agents)], active.clone())
        step_ms.append(1000 * (time.perf_counter() - start))
        digest.update(actions[active].to(torch.int8).numpy().tobytes())
        td.set((GROUP, "action"), actions)
        nxt = env.step(td)["next"]
        ret += torch.where(active, nxt[GROUP, "reward"][..., 0].double().mean(-1), 0.0)  # the agents' mean
        length += active.long()
        active &= ~nxt["done"][:, 0]
        if not active.any():
            break
        td = nxt
    episodes = [{"return": float(r), "length": int(s)} for r, s in zip(ret.tolist(), length.tolist())]
    out = {"episodes": episodes, "actions_sha256": digest.hexdigest(), "step_ms": step_ms}
    if best is not None:
        out["oracle_return"] = float(best.mean())
    return out


__all__ = ["Step", "play"]
