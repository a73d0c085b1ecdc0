"""``python -m dcomm.bench.rl``: env steps/s of the TorchRL grid env vs the plain-torch dynamics.

Both sides take the same random actions (pre-drawn) on ``N`` envs. ``plain`` calls
:func:`~dcomm.rl.step_plain` and :func:`~dcomm.rl.observe_plain` with an in-place partial reset,
i.e. the work any batched implementation must do; ``torchrl`` calls
:meth:`GridNavEnv.step_and_maybe_reset` (specs, TensorDicts, ``step_mdp``, partial resets), as
the collector does. The ratio is the TorchRL wrapper's overhead. No policy is run. Each side
keeps one batch of envs running through a warm-up and all its rounds, as a collector does, so
the rounds see the steady-state mix of partial resets rather than the synchronized first episode.

Then training env steps/s of ``dcomm task=gridnav`` (the YAML defaults, plus any Hydra overrides
given with ``--train-override``): collection (Collector: env + actor + channel) and the A2C
update timed apart, against the env alone (the same env config) with random actions.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch

from dcomm.bench import compose_objects
from dcomm.channels import build_channel
from dcomm.memory import describe, keep_freed_memory
from dcomm.rl.keys import GROUP
from dcomm.tasks.gridnav.env import GridNavConfig, GridNavEnv
from dcomm.tasks.gridnav.dynamics import manhattan, observe_plain, step_plain

FIRST_BATCHES = 3  # training batches run before timing (warm-up)


def _cfg(n: int, size: int) -> GridNavConfig:
    return GridNavConfig(name="gridnav", size=size, agents=2, max_steps=50, num_envs=n, w_progress=1.0, w_step=0.1,
                         w_stay=0.1)


Loop = Callable[[torch.Tensor], float]


class TorchRLLoop:
    """A timer of ``step_and_maybe_reset`` on one env: called with ``(T, N, 2)`` actions, it takes
    ``T`` steps and returns the seconds. The env (``.env``) and its tensordict carry over between
    calls, as in a collector, so rounds after a warm-up see the steady-state mix of partial resets."""

    def __init__(self, cfg: GridNavConfig, seed: int = 0) -> None:
        self.env = GridNavEnv.from_config(cfg, seed=seed)
        self.td = self.env.reset()

    def __call__(self, actions: torch.Tensor) -> float:
        env, td = self.env, self.td
        t0 = time.perf_counter()
        for action in actions:
            td.set((GROUP, "action"), action)
            _, td = env.step_and_maybe_reset(td)
        seconds = time.perf_counter() - t0
        self.td = td
        return seconds


def plain_loop(cfg: GridNavConfig, seed: int = 0) -> Loop:
    """The same dynamics on raw tensors (step, observe, partial reset), timed like :class:`TorchRLLoop`."""
    n, size = cfg.num_envs, cfg.size
    g = torch.Generator().manual_seed(seed)
    loc = torch.randint(0, size, (n, 2, 2), generator=g)
    goal = torch.randint(0, size, (n, 2, 2), generator=g)
    count = torch.zeros(n, dtype=torch.int64)

    def run(actions: torch.Tensor) -> float:
        nonlocal loc, goal
        t0 = time.perf_counter()
        for action in actions:
            loc, reward, at_goal = step_plain(loc, goal, action, cfg.weights, size=size)
            count.add_(1)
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

    return run


def env_rates(cfg: GridNavConfig, actions: torch.Tensor, rounds: int, warmup: int) -> dict[str, float]:
    """Median env steps/s of both loops over ``rounds`` interleaved rounds of ``actions``, after
    ``warmup`` untimed steps each."""
    loops: dict[str, Loop] = {"torchrl": TorchRLLoop(cfg), "plain": plain_loop(cfg)}
    for loop in loops.values():
        for start in range(0, warmup, len(actions)):
            loop(actions[: warmup - start])
    times: dict[str, list[float]] = {k: [] for k in loops}
    for _ in range(rounds):
        for k, loop in loops.items():
            times[k].append(loop(actions))
    return {k: actions.shape[0] * actions.shape[1] / statistics.median(v) for k, v in times.items()}


def gridnav_objects(overrides: list[str]) -> dict:
    """The objects of ``dcomm task=gridnav <overrides>``."""
    return compose_objects(["task=gridnav", *overrides])


def training_seconds(objs: dict, batches: int, seed: int = 0) -> dict[str, float]:
    """Seconds spent collecting and updating over ``batches`` batches, after a warm-up."""
    from torchrl.collectors import Collector

    from dcomm.rl.policy import FreshNoise
    from dcomm.tasks.gridnav import build, update

    torch.manual_seed(seed)
    env, _, actor, comm, _, loss_module, gae, opt = build(objs, seed)
    train, lam = objs["train"], objs["loss"].lam
    frames = objs["env"].num_envs * train.steps_per_update
    collector = Collector(env, FreshNoise(actor), frames_per_batch=frames, total_frames=-1,
                          auto_register_policy_transforms=False)
    seconds = {"collect": 0.0, "update": 0.0, "frames": float(frames * batches)}
    it = iter(collector)
    try:
        for i in range(FIRST_BATCHES + batches):
            t0 = time.perf_counter()
            batch = next(it)
            t1 = time.perf_counter()
            update(batch, comm, loss_module, gae, opt, train, lam)
            if i >= FIRST_BATCHES:
                seconds["collect"] += t1 - t0
                seconds["update"] += time.perf_counter() - t1
    finally:
        collector.shutdown()
    return seconds


def bench_training(objs: dict, batches: int) -> None:
    n, train = objs["env"].num_envs, objs["train"]
    sec = training_seconds(objs, batches)
    steps = max(train.steps_per_update * batches, 20)
    actions = torch.randint(0, 5, (steps, n, 2), generator=torch.Generator().manual_seed(1))
    run = TorchRLLoop(objs["env"])  # the same env config
    run(actions)  # warm-up
    env_rate = n * steps / run(actions)
    rate = {"env alone (random actions)": env_rate,
            "collection (env + actor)": sec["frames"] / sec["collect"],
            "training (collection + update)": sec["frames"] / (sec["collect"] + sec["update"])}
    label = build_channel(objs["channel"]).label()
    print(f"gridnav training, task=gridnav + overrides: N={n} envs x {train.steps_per_update} steps per update, "
          f"channel {label}, {train.algo}, {batches} batches, "
          f"{torch.get_num_threads()} thread(s):")
    for k, v in rate.items():
        print(f"  {k:32s} {v:10,.0f} env steps/s  {v / env_rate:.3f}x")
    print(f"  time share: collection {sec['collect'] / (sec['collect'] + sec['update']):.0%}, "
          f"update {sec['update'] / (sec['collect'] + sec['update']):.0%}")


def _objects_or_exit(parser: argparse.ArgumentParser, overrides: list[str]) -> dict:
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from dcomm.cli import explain_config_error
    from dcomm.config import ConfigError

    try:
        return gridnav_objects(overrides)
    except (HydraException, OmegaConfBaseException, ConfigError, ValueError) as exc:
        parser.error(f"--train-override: {explain_config_error(exc)}")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m dcomm.bench.rl", description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=1024, help="parallel envs N (default 1024)")
    p.add_argument("--size", type=int, default=10, help="grid side G (default 10)")
    p.add_argument("--steps", type=int, default=200, help="steps per timing round (default 200)")
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds; the median is reported")
    p.add_argument("--warmup", type=int, default=100,
                   help="untimed steps first (default 100: two 50-step episodes, so that resets are mixed)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--batches", type=int, default=30, help="timed training batches (0: skip training)")
    p.add_argument("--train-override", action="append", default=[], metavar="KEY=VALUE",
                   help="Hydra override for the training part (repeatable), e.g. env.num_envs=256")
    args = p.parse_args(argv)
    for name, low in (("envs", 1), ("size", 2), ("steps", 1), ("rounds", 1), ("warmup", 0), ("threads", 1),
                      ("batches", 0)):
        if getattr(args, name) < low:
            p.error(f"--{name} must be >= {low}, got {getattr(args, name)}")
    objs = _objects_or_exit(p, args.train_override) if args.batches else None  # fail before timing
    keep_freed_memory()  # as dcomm runs do; both sides share the process
    torch.set_num_threads(args.threads)
    actions = torch.randint(0, 5, (args.steps, args.envs, 2), generator=torch.Generator().manual_seed(1))
    cfg = _cfg(args.envs, args.size)
    rate = env_rates(cfg, actions, args.rounds, args.warmup)
    print(f"grid env, N={args.envs}, G={args.size}, {args.steps} steps x {args.rounds} rounds after "
          f"{args.warmup} warm-up steps, {args.threads} thread(s), random actions, {describe()}, median:")
    for k in rate:
        print(f"  {k:8s} {rate[k]:12,.0f} env steps/s")
    print(f"  ratio torchrl/plain = {rate['torchrl'] / rate['plain']:.3f} "
          f"(TorchRL env overhead x{rate['plain'] / rate['torchrl']:.2f}, "
          f"{1e6 * args.envs * (1 / rate['torchrl'] - 1 / rate['plain']):.0f} us a step)")
    if objs is not None:
        bench_training(objs, args.batches)


if __name__ == "__main__":
    main()
