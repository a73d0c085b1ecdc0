"""``python -m dcomm.bench.rl``: env steps/s of the TorchRL grid env vs the plain-torch dynamics.

Both sides take the same random actions (pre-drawn) on ``N`` envs. ``plain`` calls
:func:`~dcomm.rl.step_plain` and :func:`~dcomm.rl.observe_plain` with an in-place partial reset,
i.e. the work any batched implementation must do; ``torchrl`` calls
:meth:`GridNavEnv.step_and_maybe_reset` (specs, TensorDicts, ``step_mdp``, partial resets), as
the collector does. The ratio is the TorchRL wrapper's overhead. No policy is run.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from dcomm.rl import GROUP, GridNavConfig, GridNavEnv, manhattan, observe_plain, step_plain


def _cfg(n: int, size: int) -> GridNavConfig:
    return GridNavConfig("gridnav", size, 2, 50, n, 1.0, 0.1, 0.1)


def torchrl_steps(n: int, size: int, steps: int, actions: torch.Tensor) -> float:
    """Seconds for ``steps`` calls of ``step_and_maybe_reset`` on ``n`` envs."""
    env = GridNavEnv(_cfg(n, size), seed=0)
    td = env.reset()
    t0 = time.perf_counter()
    for t in range(steps):
        td.set((GROUP, "action"), actions[t])
        _, td = env.step_and_maybe_reset(td)
    return time.perf_counter() - t0


def plain_steps(n: int, size: int, steps: int, actions: torch.Tensor) -> float:
    """Seconds for the same dynamics on raw tensors (step, observe, partial reset)."""
    cfg = _cfg(n, size)
    g = torch.Generator().manual_seed(0)
    loc = torch.randint(0, size, (n, 2, 2), generator=g)
    goal = torch.randint(0, size, (n, 2, 2), generator=g)
    count = torch.zeros(n, dtype=torch.int64)
    t0 = time.perf_counter()
    for t in range(steps):
        loc, reward, at_goal = step_plain(loc, goal, actions[t], cfg.weights, size=size)
        count += 1
        done = at_goal.all(-1) | (count >= cfg.max_steps)
        cells = torch.randint(0, size, (2, n, 2, 2), generator=g)
        loc = torch.where(done.view(n, 1, 1), cells[0], loc)
        goal = torch.where(done.view(n, 1, 1), cells[1], goal)
        count.masked_fill_(done, 0)
        oracle = manhattan(loc, goal).amax(-1)
        obs, state = observe_plain(loc, goal, size=size)
        team = reward.sum(-1)
    del obs, state, team, oracle
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m dcomm.bench.rl", description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=1024, help="parallel envs N (default 1024)")
    p.add_argument("--size", type=int, default=10, help="grid side G (default 10)")
    p.add_argument("--steps", type=int, default=200, help="steps per timing round (default 200)")
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds; the median is reported")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    actions = torch.randint(0, 5, (args.steps, args.envs, 2), generator=torch.Generator().manual_seed(1))
    fns = {"torchrl": torchrl_steps, "plain": plain_steps}
    for f in fns.values():  # warm-up
        f(args.envs, args.size, min(20, args.steps), actions)
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(args.rounds):
        for k, f in fns.items():
            times[k].append(f(args.envs, args.size, args.steps, actions))
    rate = {k: args.envs * args.steps / statistics.median(v) for k, v in times.items()}
    print(f"grid env, N={args.envs}, G={args.size}, {args.steps} steps x {args.rounds} rounds, "
          f"{args.threads} thread(s), random actions, median:")
    for k in fns:
        print(f"  {k:8s} {rate[k]:12,.0f} env steps/s")
    print(f"  ratio torchrl/plain = {rate['torchrl'] / rate['plain']:.3f} "
          f"(TorchRL env overhead x{rate['plain'] / rate['torchrl']:.2f})")


if __name__ == "__main__":
    main()
