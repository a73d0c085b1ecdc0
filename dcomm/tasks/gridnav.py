"""Grid navigation: two robots that must tell each other where their goals are, trained with A2C.

TorchRL end to end: :class:`~dcomm.rl.GridNavEnv` (``num_envs`` batched episodes), a
:class:`~torchrl.collectors.Collector`, :class:`~torchrl.objectives.value.GAE` and
:class:`~torchrl.objectives.A2CLoss` (or :class:`~torchrl.objectives.ClipPPOLoss`), plus the
length penalty ``lam * mean(channel.penalty(u))`` over steps, agents and message elements.

Evaluation points (every ``train.eval_every`` env steps) summarize the training episodes that
ended since the previous point (the collector never resets mid-episode, so episode returns are
accumulated across batches). One env step is one step of one of the ``num_envs`` episodes.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Optional

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import A2CLoss, ClipPPOLoss
from torchrl.objectives.value import GAE

from dcomm.channels import build_channel
from dcomm.checkpoint import (CHECKPOINT, MODEL_FILE, Every, channel_state, load_checkpoint, rng_state,
                              save_checkpoint, set_channel_state, set_rng_state)
from dcomm.io import CsvWriter, write_json
from dcomm.rl.agents import ACTION, MSG_BITS, VALUE, CommModelConfig, FreshNoise, make_agents, message_length
from dcomm.coding import decode_stream, encode_stream
from dcomm.msgcode import MessageCodebook
from dcomm.rl.dynamics import oracle_return
from dcomm.rl.env import GROUP, GridNavConfig, GridNavEnv
from dcomm.tracking import Tracker, postfix, progress_bar

log = logging.getLogger(__name__)
EVAL_SEED_OFFSET = 10_000  # final evaluation episodes come from env seed (seed + offset)
FIT_SEED_OFFSET = 20_000  # held-out episodes that the message code is fitted on
FIT_ROUNDS = 4  # ... FIT_ROUNDS x num_envs of them (seeds FIT_SEED_OFFSET + 0, 1, ...)
FIELDS = ["env_steps", "updates", "episodes", "mean_return", "mean_length", "success_rate", "len_over_oracle",
          "payload_bits_per_message", "entropy", "loss_objective", "loss_critic", "penalty", "seconds"]


@dataclass
class GridNavTaskConfig:
    """Schema of ``conf/task/gridnav.yaml``."""

    name: str
    target_ratio: float
    stop_at_target: bool = False

    def __post_init__(self) -> None:
        if not self.target_ratio >= 1.0:
            raise ValueError(f"task.target_ratio must be a float >= 1, got {self.target_ratio}")


@dataclass
class A2CTrainConfig:
    """Schema of ``conf/train/a2c.yaml``."""

    name: str
    algo: str
    env_steps: int
    steps_per_update: int
    gamma: float
    lmbda: float
    lr: float
    entropy_coeff: float
    critic_coeff: float
    max_grad_norm: float
    normalize_advantage: bool
    ppo_epochs: int
    clip_epsilon: float
    eval_every: int
    threads: int
    checkpoint_every: int

    def __post_init__(self) -> None:
        if self.algo not in ("a2c", "ppo"):
            raise ValueError(f"train.algo must be one of a2c, ppo; got {self.algo!r}")
        for key, low in (("env_steps", 1), ("steps_per_update", 1), ("ppo_epochs", 1), ("eval_every", 1),
                         ("threads", 0), ("checkpoint_every", 0)):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"train.{key} must be an integer >= {low}, got {value}")
        for key in ("gamma", "lmbda"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ValueError(f"train.{key} must lie in [0, 1], got {getattr(self, key)}")
        if not self.lr > 0:
            raise ValueError(f"train.lr must be > 0, got {self.lr}")
        for key in ("entropy_coeff", "critic_coeff", "max_grad_norm", "clip_epsilon"):
            value = getattr(self, key)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"train.{key} must be a finite float >= 0, got {value}")


_KEYS = dict(reward=(GROUP, "reward"), done=(GROUP, "done"), terminated=(GROUP, "terminated"), value=VALUE,
             advantage=(GROUP, "advantage"), value_target=(GROUP, "value_target"))


class EpisodeStats:
    """Team return, length, success and oracle ratio of the episodes that ended, per window."""

    _WINDOW = ("returns", "lengths", "success", "oracle", "bits")

    def __init__(self, num_envs: int) -> None:
        self.ret = torch.zeros(num_envs)
        self.clear()

    def clear(self) -> None:
        self.returns: list[torch.Tensor] = []
        self.lengths: list[torch.Tensor] = []
        self.success: list[torch.Tensor] = []
        self.oracle: list[torch.Tensor] = []
        self.bits: list[torch.Tensor] = []

    def state_dict(self) -> dict[str, Any]:
        return {"ret": self.ret.clone(), **{k: list(getattr(self, k)) for k in self._WINDOW}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.ret = state["ret"].clone()
        for key in self._WINDOW:
            setattr(self, key, list(state[key]))

    def update(self, data: TensorDictBase) -> None:
        """``data``: one collector batch ``(N, T)``."""
        nxt = data["next"]
        reward = nxt[GROUP, "reward"][..., 0, 0]  # (N, T): team reward
        done = nxt["done"][..., 0]
        for t in range(reward.shape[1]):
            self.ret += reward[:, t]
            d = done[:, t]
            if d.any():
                self.returns.append(self.ret[d].clone())
                self.lengths.append(nxt["step_count"][d, t, 0].float())
                self.success.append(nxt["terminated"][d, t, 0].float())
                self.oracle.append(nxt["oracle_steps"][d, t, 0].float().clamp_min(1.0))
                self.ret[d] = 0.0
        self.bits.append(data[MSG_BITS].reshape(-1).float())

    def summary(self) -> dict[str, float]:
        out = {"episodes": sum(len(r) for r in self.returns)}
        if out["episodes"]:
            lengths = torch.cat(self.lengths)
            out.update(mean_return=float(torch.cat(self.returns).mean()), mean_length=float(lengths.mean()),
                       success_rate=float(torch.cat(self.success).mean()),
                       len_over_oracle=float(lengths.mean() / torch.cat(self.oracle).mean()))
        else:
            out.update(mean_return=math.nan, mean_length=math.nan, success_rate=math.nan, len_over_oracle=math.nan)
        out["payload_bits_per_message"] = float(torch.cat(self.bits).mean()) if self.bits else math.nan
        return out


@torch.no_grad()
def evaluate(env: GridNavEnv, actor, exploration: ExplorationType, comm=None) -> dict[str, Any]:
    """One episode in each of the env's ``N`` slots (from its current seed), until all are done.

    ``return_over_oracle`` is the mean team return over the mean shortest-path return. With
    ``comm`` given, ``"symbols"`` holds every message sent ``(messages, n)`` (discrete channels)
    and ``"previous"`` each one's predecessor from the same sender (``-1`` rows at episode start).
    """
    n = env.batch_size[0]
    td = env.reset()
    ret, length, success = torch.zeros(n), torch.zeros(n), torch.zeros(n, dtype=torch.bool)
    oracle = td["oracle_steps"][:, 0].float().clamp_min(1.0)
    best = oracle_return(env.loc, env.goal, env.weights)
    active = torch.ones(n, dtype=torch.bool)
    bits, symbols, previous, last = [], [], [], None
    with set_exploration_type(exploration):
        for _ in range(env.max_steps):
            td = actor(td.exclude(("agents", "msg_noise")))
            bits.append(td[MSG_BITS][active].reshape(-1))
            if comm is not None and comm.last_symbols is not None:
                sym = comm.last_symbols
                before = torch.full_like(sym, -1) if last is None else last
                symbols.append(sym[active].reshape(-1, sym.shape[-1]))
                previous.append(before[active].reshape(-1, sym.shape[-1]))
                last = sym.clone()
            nxt = env.step(td)["next"]
            ret += torch.where(active, nxt[GROUP, "reward"][:, 0, 0], 0.0)
            length += active.float()
            done = nxt["done"][:, 0]
            success |= active & nxt["terminated"][:, 0]
            active &= ~done
            if not active.any():
                break
            td = nxt
    out: dict[str, Any] = {
        "episodes": n, "mean_return": float(ret.mean()), "mean_length": float(length.mean()),
        "success_rate": float(success.float().mean()), "len_over_oracle": float(length.mean() / oracle.mean()),
        "return_over_oracle": float(ret.mean() / best.mean()),
        "payload_bits_per_message": float(torch.cat(bits).float().mean()),
    }
    if symbols:
        out["symbols"], out["previous"] = torch.cat(symbols), torch.cat(previous)
    return out


def wire_bits(fit: torch.Tensor, test: torch.Tensor, levels: int, fit_previous: Optional[torch.Tensor] = None,
              test_previous: Optional[torch.Tensor] = None) -> dict[str, float]:
    """Wire bits per message on ``test`` messages: the element-framed stream of
    :func:`dcomm.coding.encode_stream`, and the whole-message Huffman code fitted on ``fit``
    (held-out episodes) of :class:`dcomm.msgcode.MessageCodebook`; both really encoded and decoded.
    With the predecessors given, also ``wire_bits_per_message_memory``: the code with a repeat
    codeword (the receiver holds the sender's previous message).
    """
    count = test.shape[0]
    framed = encode_stream(test, levels)
    if not torch.equal(decode_stream(framed)[0], test.reshape(-1)):
        raise RuntimeError("framed round trip failed")  # a bug, never a user error
    book = MessageCodebook.fit(fit, levels)
    out = {"wire_bits_per_message_framed": 8 * len(framed) / count,
           "wire_bits_per_message": _coded_bits(book, test, None) / count,
           "codebook_messages": len(book.codes) - 1,
           "distinct_messages": int(torch.unique(test, dim=0).shape[0])}
    if fit_previous is not None and test_previous is not None:
        memory = MessageCodebook.fit(fit, levels, previous=fit_previous)
        out["wire_bits_per_message_memory"] = _coded_bits(memory, test, test_previous) / count
        out["repeat_rate"] = float((test == test_previous).all(-1).float().mean())
    return out


def _coded_bits(book: MessageCodebook, test: torch.Tensor, previous: Optional[torch.Tensor]) -> int:
    """Bits of ``test`` encoded with ``book``, after checking that the stream decodes back exactly."""
    coded = book.encode(test, previous=previous)
    if not torch.equal(book.decode(coded, previous=previous), test):
        raise RuntimeError("message-code round trip failed")  # a bug, never a user error
    return 8 * len(coded)


def _make_loss(train: A2CTrainConfig, actor, critic):
    if train.algo == "a2c":
        loss = A2CLoss(actor, critic, entropy_coeff=train.entropy_coeff, critic_coeff=train.critic_coeff,
                       loss_critic_type="l2", functional=False)
    else:
        loss = ClipPPOLoss(actor, critic, clip_epsilon=train.clip_epsilon, entropy_coeff=train.entropy_coeff,
                           critic_coeff=train.critic_coeff, loss_critic_type="l2", normalize_advantage=False,
                           functional=False)
    loss.set_keys(action=ACTION, **_KEYS)
    return loss


def build(objs: dict[str, Any], seed: int):
    """Env, channel, actor, comm module, critic, loss, GAE and optimizer for one run."""
    env_cfg: GridNavConfig = objs["env"]
    model_cfg: CommModelConfig = objs["model"]
    train: A2CTrainConfig = objs["train"]
    channel = build_channel(objs["channel"])
    env = GridNavEnv(env_cfg, seed=seed)
    actor, comm, critic = make_agents(env_cfg.size, channel, model_cfg, return_log_prob=train.algo == "ppo")
    loss = _make_loss(train, actor, critic)
    gae = GAE(gamma=train.gamma, lmbda=train.lmbda, value_network=critic, average_gae=False)
    gae.set_keys(**_KEYS)
    opt = torch.optim.Adam(loss.parameters(), lr=train.lr)
    return env, channel, actor, comm, critic, loss, gae, opt


def update(batch: TensorDictBase, comm, loss_module, gae: GAE, opt, train: A2CTrainConfig, lam: float
           ) -> dict[str, float]:
    """GAE, then ``ppo_epochs`` (1 for A2C) gradient steps on the whole batch; returns the last losses."""
    with torch.no_grad():
        gae(batch)
    if train.normalize_advantage:
        adv = batch[_KEYS["advantage"]]
        batch[_KEYS["advantage"]] = (adv - adv.mean()) / adv.std().clamp_min(1e-6)
    epochs = train.ppo_epochs if train.algo == "ppo" else 1
    for _ in range(epochs):
        out = loss_module(batch)
        u = comm.last_sender_input  # sender output of the loss's own actor forward, with its graph
        total = out["loss_objective"] + out["loss_critic"] + out.get("loss_entropy", 0.0)
        if lam:
            penalty = comm.channel.penalty(u).mean()
            total = total + lam * penalty
        else:  # logged only: no backward through the penalty at lam = 0
            with torch.no_grad():
                penalty = comm.channel.penalty(u.detach()).mean()
        opt.zero_grad()
        total.backward()
        if train.max_grad_norm:
            torch.nn.utils.clip_grad_norm_(loss_module.parameters(), train.max_grad_norm)
        opt.step()
    out = out.detach()
    return {"loss_objective": float(out["loss_objective"]), "loss_critic": float(out["loss_critic"]),
            "entropy": float(out.get("entropy", math.nan)), "penalty": float(penalty.detach())}


def _snapshot(loop: dict[str, Any], t0: float, env: GridNavEnv, collector: Collector, channel, loss_module,
              opt, stats: EpisodeStats, tracker: Tracker) -> dict[str, Any]:
    """Everything a resumed run needs to continue this one exactly (see :func:`_restore`)."""
    return {"kind": "gridnav", "loop": {**loop, "seconds": time.perf_counter() - t0},
            "model": loss_module.state_dict(), "optimizer": opt.state_dict(), "stats": stats.state_dict(),
            "env": env.state_dict(), "env_rng": env._rng.get_state(), "collector": collector.state_dict(),
            # the collector's next observation (the episodes in flight); TorchRL keeps it in _carrier
            "carrier": collector._carrier.clone(), "channel": channel_state(channel), "rng": rng_state(),
            "tracker": tracker.state_dict()}


def _restore(state: dict[str, Any], env: GridNavEnv, collector: Collector, channel, loss_module, opt,
             stats: EpisodeStats) -> dict[str, Any]:
    loss_module.load_state_dict(state["model"])
    opt.load_state_dict(state["optimizer"])
    stats.load_state_dict(state["stats"])
    env.load_state_dict(state["env"])
    env._rng.set_state(state["env_rng"])
    collector.load_state_dict(state["collector"], strict=False)
    collector._carrier = state["carrier"]
    set_channel_state(channel, state["channel"])
    set_rng_state(state["rng"])  # last: building the agents and the collector drew from it
    return dict(state["loop"])


def run(objs: dict[str, Any], out_dir: Path, seed: int, *, resume: bool = False,
        info: Optional[dict[str, Any]] = None, progress: Optional[bool] = None) -> dict[str, Any]:
    """Train one configuration; write ``train.csv`` (one row per evaluation point), logs and ``metrics.json``.

    Every ``train.checkpoint_every`` updates the whole state (agents, optimizer, env and its
    generator, the episodes in flight, episode statistics, RNG, counters) goes to
    ``checkpoint.pt``; ``resume=True`` continues from it.
    """
    task: GridNavTaskConfig = objs["task"]
    train: A2CTrainConfig = objs["train"]
    chan_cfg, env_cfg, model_cfg, lam = objs["channel"], objs["env"], objs["model"], objs["loss"].lam
    if train.threads:
        torch.set_num_threads(train.threads)
    torch.manual_seed(seed)
    env, channel, actor, comm, critic, loss_module, gae, opt = build(objs, seed)
    frames = env_cfg.num_envs * train.steps_per_update
    collector = Collector(env, FreshNoise(actor), frames_per_batch=frames, total_frames=-1,
                          auto_register_policy_transforms=False)
    stats = EpisodeStats(env_cfg.num_envs)
    loop: dict[str, Any] = {"steps": 0, "updates": 0, "next_eval": train.eval_every, "steps_to_target": None,
                            "first_hit": None, "last": {}, "rows": 0, "seconds": 0.0}
    ckpt = out_dir / CHECKPOINT
    state = load_checkpoint(ckpt, "gridnav") if resume and ckpt.is_file() else None
    if state is not None:
        loop = _restore(state, env, collector, channel, loss_module, opt, stats)
        log.info("resuming %s at %d env steps (%d updates)", out_dir, loop["steps"], loop["updates"])
    every = Every(train.checkpoint_every)
    t0 = time.perf_counter() - loop["seconds"]
    log.info("gridnav: channel=%s message=%d elements, %d envs x %d steps per update, %d env steps",
             chan_cfg.name, comm.n, env_cfg.num_envs, train.steps_per_update, train.env_steps)
    tracker = Tracker(objs.get("logger"), out_dir, info, state["tracker"] if state else None)
    with tracker:
        with CsvWriter(out_dir / "train.csv", FIELDS, keep_rows=loop["rows"] if state else None) as csv, \
                progress_bar(progress, total=train.env_steps, initial=min(loop["steps"], train.env_steps),
                             desc=f"gridnav {chan_cfg.name}", unit="step", unit_scale=True) as bar:
            for batch in (collector if loop["steps"] < train.env_steps else ()):
                stats.update(batch)
                losses = update(batch, comm, loss_module, gae, opt, train, objs["loss"].weight(loop["steps"]))
                loop["steps"] += frames
                loop["updates"] += 1
                steps = loop["steps"]
                bar.update(min(frames, train.env_steps - bar.n))
                if steps >= loop["next_eval"] or steps >= train.env_steps:
                    loop["next_eval"] += train.eval_every
                    row = {"env_steps": steps, "updates": loop["updates"], **stats.summary(), **losses,
                           "seconds": time.perf_counter() - t0}
                    stats.clear()
                    csv.write(**row)
                    tracker.log(row, step=steps)
                    loop["rows"] += 1
                    loop["last"] = row
                    # The target must hold at two evaluation points in a row, counted only once every
                    # env has had time for a full episode (earlier rows see only short episodes).
                    ok = (row["episodes"] and row["len_over_oracle"] <= task.target_ratio
                          and steps >= env_cfg.num_envs * env_cfg.max_steps)
                    if loop["steps_to_target"] is None and ok and loop["first_hit"] is not None:
                        loop["steps_to_target"] = loop["first_hit"]
                    loop["first_hit"] = (loop["first_hit"] or steps) if ok else None
                    bar.set_postfix_str(postfix(len_oracle=row["len_over_oracle"], ret=row["mean_return"]),
                                        refresh=False)
                    log.info("steps %d: return %.3f length %.2f success %.3f len/oracle %.3f bits/msg %.2f "
                             "entropy %.3f (%.0f steps/s)", steps, row["mean_return"], row["mean_length"],
                             row["success_rate"], row["len_over_oracle"], row["payload_bits_per_message"],
                             row["entropy"], steps / row["seconds"])
                if every.due(loop["updates"]):
                    save_checkpoint(ckpt, _snapshot(loop, t0, env, collector, channel, loss_module, opt, stats, tracker))
                if steps >= train.env_steps or (task.stop_at_target and loop["steps_to_target"] is not None):
                    break
        collector.shutdown()
        seconds = time.perf_counter() - t0
        eval_env = GridNavEnv(env_cfg, seed=seed + EVAL_SEED_OFFSET)
        sample = evaluate(eval_env, actor, ExplorationType.RANDOM, comm)
        greedy = evaluate(eval_env, actor, ExplorationType.DETERMINISTIC)
        if "symbols" in sample:  # fit the message code on other episodes than those it is measured on
            fits = [evaluate(GridNavEnv(env_cfg, seed=seed + FIT_SEED_OFFSET + r), actor, ExplorationType.RANDOM,
                             comm) for r in range(FIT_ROUNDS)]
            sample.update(wire_bits(torch.cat([f["symbols"] for f in fits]), sample.pop("symbols"),
                                    getattr(channel, "levels", 2), torch.cat([f["previous"] for f in fits]),
                                    sample.pop("previous")))
        metrics = {
            "task": task.name, "channel": chan_cfg.name, "levels": getattr(chan_cfg, "levels", None),
            "message_size": comm.n, "lam": lam, "seed": seed, "algo": train.algo,
            "env_steps": loop["steps"], "updates": loop["updates"], "target_ratio": task.target_ratio,
            "steps_to_target": loop["steps_to_target"],
            **{f"final_{k}": v for k, v in loop["last"].items() if k not in ("env_steps", "updates", "seconds")},
            **{f"eval_{k}": v for k, v in sample.items()},
            **{f"greedy_{k}": v for k, v in greedy.items()},
            "train_seconds": seconds, "env_steps_per_s": loop["steps"] / seconds,
            "config": {"env": asdict(env_cfg), "model": asdict(model_cfg), "train": asdict(train),
                       "channel": asdict(chan_cfg)},
        }
        tracker.log_final(metrics)
    # the final actor and critic (loss_module keys), for analysis: load_checkpoint(path, "gridnav")
    save_checkpoint(out_dir / MODEL_FILE, {"kind": "gridnav", "model": loss_module.state_dict(),
                                           "channel": channel_state(channel)})
    write_json(out_dir / "metrics.json", metrics)
    ckpt.unlink(missing_ok=True)  # finished: metrics.json is the record now
    return metrics


__all__ = ["A2CTrainConfig", "GridNavTaskConfig", "build", "evaluate", "message_length", "run", "update"]
