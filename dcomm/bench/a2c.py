"""``python -m dcomm.bench.a2c``: training env steps/s of the TorchRL pipeline against plain torch.

Both sides train ``dcomm task=gridnav`` (the YAML defaults plus ``--override`` keys) from the same
seed: the same actor and critic modules, the same ``N x T`` batch and the same A2C update (GAE on
the critic's values, ``-(advantage * log p)`` over both agents' actions and messages, the critic's
squared error, the action-entropy bonus, Adam). ``torchrl`` is the task's own loop: its
:class:`~torchrl.collectors.Collector` over :class:`~dcomm.tasks.gridnav.env.GridNavEnv`, then
:func:`dcomm.rl.onpolicy.update` (TensorDicts, specs, ``GAE``, ``A2CLoss``). ``plain`` steps the grid
with :func:`~dcomm.rl.step_plain` / :func:`~dcomm.rl.observe_plain` on raw tensors, calls the same
modules directly, and computes GAE and the loss by hand. The ratio is what TorchRL's machinery costs
a training run.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import torch
from torch.distributions import Categorical

from dcomm.bench import compose_objects
from dcomm.memory import describe, keep_freed_memory
from dcomm.tasks.gridnav.dynamics import observe_plain, step_plain


class PlainA2C:
    """A hand-written A2C loop on the grid with the task's modules (``CommPolicy`` parts and ``Critic``)."""

    def __init__(self, objs: dict[str, Any], seed: int = 0) -> None:
        from dcomm.tasks.gridnav import build

        torch.manual_seed(seed)
        _, self.channel, _, self.comm, critic, loss_module, _, _ = build(objs, seed)
        self.critic = critic.module
        self.opt = torch.optim.Adam(loss_module.parameters(), lr=objs["train"].lr)
        self.env, self.train, self.lam = objs["env"], objs["train"], objs["loss"].lam
        n, g = self.env.num_envs, self.env.size
        self.gen = torch.Generator().manual_seed(seed)
        self.loc = torch.randint(0, g, (n, 2, 2), generator=self.gen)
        self.goal = torch.randint(0, g, (n, 2, 2), generator=self.gen)
        self.count = torch.zeros(n, dtype=torch.int64)

    def policy(self, obs: torch.Tensor, noise: torch.Tensor | None = None):
        """``(logits, log_prob of the message, noise, u)`` for observations ``(B, 2, 2, G, G)``."""
        c, g = self.comm, self.env.size
        h = c.encoder(obs.reshape(-1, 2, g, g)).view(*obs.shape[:-3], -1)
        speaker = h if c.goal_encoder is None else c.goal_encoder(obs[..., 1:2, :, :].reshape(-1, 1, g, g)).view(
            *obs.shape[:-3], -1)
        u = c.codec.encode(c.sender(speaker))[0]
        t = self.channel(u, eps=noise)
        received = c.comm.topology.route(c.codec.decode(t.value))
        logits = c.action_head(torch.cat((h, received), -1))
        msg_lp = t.log_prob if t.log_prob is not None else logits.new_zeros(logits.shape[:-1])
        return logits, msg_lp, t.eps, u

    @torch.no_grad()
    def collect(self) -> dict[str, torch.Tensor]:
        env, (n, g) = self.env, (self.env.num_envs, self.env.size)
        keys = ("obs", "state", "next_state", "action", "noise", "reward", "terminated", "done")
        out: dict[str, list] = {k: [] for k in keys}
        for _ in range(self.train.steps_per_update):
            obs, state = observe_plain(self.loc, self.goal, size=g)
            logits, _, noise, _ = self.policy(obs)
            action = Categorical(logits=logits).sample()
            self.loc, reward, at_goal = step_plain(self.loc, self.goal, action, env.weights, size=g)
            self.count += 1
            terminated = at_goal.all(-1)
            done = terminated | (self.count >= env.max_steps)
            _, next_state = observe_plain(self.loc, self.goal, size=g)
            for k, v in zip(keys, (obs, state, next_state, action, noise, reward.sum(-1), terminated, done)):
                out[k].append(v)
            cells = torch.randint(0, g, (2, n, 2, 2), generator=self.gen)
            self.loc = torch.where(done.view(n, 1, 1), cells[0], self.loc)
            self.goal = torch.where(done.view(n, 1, 1), cells[1], self.goal)
            self.count.masked_fill_(done, 0)
        return {k: torch.stack(v, 1) for k, v in out.items() if v[0] is not None}  # (N, T, ...)

    def update(self, b: dict[str, torch.Tensor]) -> float:
        tr = self.train
        with torch.no_grad():
            value = self.critic(b["state"])[..., 0, 0]
            nxt = self.critic(b["next_state"])[..., 0, 0]
            delta = b["reward"] + tr.gamma * nxt * (~b["terminated"]) - value
            adv, last = torch.zeros_like(delta), torch.zeros_like(delta[:, 0])
            for t in range(delta.shape[1] - 1, -1, -1):
                last = delta[:, t] + tr.gamma * tr.lmbda * (~b["done"][:, t]) * last
                adv[:, t] = last
            target = adv + value
        logits, msg_lp, _, u = self.policy(b["obs"], b.get("noise"))
        dist = Categorical(logits=logits)
        log_prob = dist.log_prob(b["action"]) + msg_lp  # (N, T, 2)
        loss = -(adv.unsqueeze(-1) * log_prob).mean()
        loss = loss + tr.critic_coeff * (self.critic(b["state"])[..., 0, 0] - target).pow(2).mean()
        loss = loss - tr.entropy_coeff * dist.entropy().mean()
        if self.lam:
            loss = loss + self.lam * self.channel.penalty(u).mean()
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        return float(loss.detach())

    def step(self) -> None:
        self.update(self.collect())


class TorchRLA2C:
    """The task's own loop: Collector batches and :func:`dcomm.rl.onpolicy.update`."""

    def __init__(self, objs: dict[str, Any], seed: int = 0) -> None:
        from dcomm.tasks.gridnav import GridNavTask

        torch.manual_seed(seed)
        self.task = GridNavTask(objs, seed)

    def step(self) -> None:
        self.task.train_iteration()


def rates(objs: dict[str, Any], batches: int, rounds: int, warmup: int) -> dict[str, float]:
    """Median training env steps/s of each loop over ``rounds`` interleaved rounds of ``batches`` updates."""
    loops = {"torchrl": TorchRLA2C(objs), "plain": PlainA2C(objs)}
    for loop in loops.values():
        for _ in range(warmup):
            loop.step()
    times: dict[str, list[float]] = {k: [] for k in loops}
    for _ in range(rounds):
        for k, loop in loops.items():
            t0 = time.perf_counter()
            for _ in range(batches):
                loop.step()
            times[k].append(time.perf_counter() - t0)
    frames = objs["env"].num_envs * objs["train"].steps_per_update * batches
    try:
        loops["torchrl"].task.collector.shutdown()
    except Exception:  # noqa: BLE001 - a benchmark's cleanup
        pass
    return {k: frames / statistics.median(v) for k, v in times.items()}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m dcomm.bench.a2c", description=__doc__.splitlines()[0])
    p.add_argument("--batches", type=int, default=10, help="updates per timing round (default 10)")
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds; the median is reported")
    p.add_argument("--warmup", type=int, default=3, help="untimed updates first (default 3)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--override", action="append", default=[], metavar="KEY=VALUE",
                   help="Hydra override of the grid run (repeatable), e.g. env.num_envs=64")
    args = p.parse_args(argv)
    for name in ("batches", "rounds", "threads"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1, got {getattr(args, name)}")
    objs = compose_objects(["task=gridnav", *args.override])
    if objs["train"].algo != "a2c":
        p.error("--override train.algo: the plain loop is A2C only")
    keep_freed_memory()
    torch.set_num_threads(args.threads)
    r = rates(objs, args.batches, args.rounds, args.warmup)
    env, train = objs["env"], objs["train"]
    print(f"gridnav A2C training, N={env.num_envs} envs x {train.steps_per_update} steps per update, G={env.size}, "
          f"{args.batches} updates x {args.rounds} rounds after {args.warmup}, {args.threads} thread(s), "
          f"{describe()}, median:")
    for k, v in r.items():
        print(f"  {k:8s} {v:12,.0f} env steps/s")
    print(f"  ratio plain/torchrl = {r['plain'] / r['torchrl']:.3f} (target <= 1.15)")


if __name__ == "__main__":
    main()
