"""Grid navigation: two robots that must tell each other where their goals are, trained with A2C.

TorchRL end to end: :class:`~dcomm.tasks.gridnav.env.GridNavEnv` (``num_envs`` batched episodes), a
:class:`~torchrl.collectors.Collector`, :class:`~torchrl.objectives.value.GAE` and
:class:`~torchrl.objectives.A2CLoss` (or :class:`~torchrl.objectives.ClipPPOLoss`), plus the
length penalty ``lam * mean(channel.penalty(u))`` over steps, agents and message elements.

One iteration is one update on a batch of ``num_envs x steps_per_update`` env steps. Evaluation
points (every ``train.eval_every`` env steps) summarize the training episodes that ended since the
previous point (the collector never resets mid-episode, so episode returns are accumulated across
batches). One env step is one step of one of the ``num_envs`` episodes.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional

import torch
from torchrl.envs.utils import ExplorationType

from dcomm.channels import Channel, build_channel
from dcomm.registry import TASKS
from dcomm.tasks.gridnav.agents import make_agents
from dcomm.tasks.gridnav.env import GridNavEnv
from dcomm.rl.onpolicy import OnPolicyTask, make_loss, update
from dcomm.tasks.base import Objects
from dcomm.rl.config import A2CTrainConfig
from dcomm.tasks.gridnav.config import GridNavTaskConfig
from dcomm.tasks.gridnav.evaluation import EpisodeStats, entropy_bits, evaluate, message_code_bits

EVAL_SEED_OFFSET = 10_000  # final evaluation episodes come from env seed (seed + offset)
FIT_SEED_OFFSET = 20_000  # held-out episodes that the message code is fitted on
FIT_ROUNDS = 4  # ... FIT_ROUNDS x num_envs of them (seeds FIT_SEED_OFFSET + 0, 1, ...)
FIELDS = ["env_steps", "updates", "episodes", "mean_return", "mean_length", "success_rate", "len_over_oracle",
          "payload_bits_per_message", "entropy", "loss_objective", "loss_critic", "penalty", "seconds"]


def build(objs: Objects, seed: int):
    """Env, channel, actor, comm module, critic, loss, GAE and optimizer for one run."""
    env_cfg, model_cfg, train = objs["env"], objs["model"], objs["train"]
    channel = build_channel(objs["channel"])
    env = GridNavEnv.from_config(env_cfg, seed=seed)
    actor, comm, critic = make_agents(env_cfg.size, channel, model_cfg, return_log_prob=train.algo == "ppo",
                                      faults=objs.get("faults"))
    loss, gae, opt = make_loss(train, actor, critic)
    return env, channel, actor, comm, critic, loss, gae, opt


@TASKS.register("gridnav", GridNavTaskConfig)
class GridNavTask(OnPolicyTask):
    """Two communicating robots on a grid (:class:`~dcomm.tasks.gridnav.env.GridNavEnv`), A2C or PPO.

    ``steps_to_target``: the first evaluation point at which the mean episode length is at most
    ``task.target_ratio`` x the oracle length, held at two points in a row (counted only once every
    env has had time for a full episode). ``task.stop_at_target`` ends training there.
    """

    execution = "dcomm.tasks.gridnav.deploy"
    report = "dcomm.tasks.gridnav.report"
    smoke = ("env.size=4", "env.num_envs=8", "env.max_steps=10", "train.steps_per_update=4", "train.env_steps=128",
             "train.eval_every=64", "model.message_size=4")

    fields = FIELDS
    summary_keys = ("env_steps", "steps_to_target", "eval_success_rate", "eval_len_over_oracle",
                    "eval_return_over_oracle", "eval_payload_bits_per_message", "eval_huffman_bits_per_message",
                    "eval_huffman_repeat_bits_per_message")

    def __init__(self, objs: Objects, seed: int) -> None:
        self.cfg: GridNavTaskConfig = objs["task"]
        self.train: A2CTrainConfig = objs["train"]
        self.env_cfg, self.model_cfg, self.loss_cfg = objs["env"], objs["model"], objs["loss"]
        self.seed = seed
        (self.env, self.channel, self.actor, self.comm, self.critic, self.loss_module, self.gae,
         self.opt) = build(objs, seed)
        self.channel: Channel
        self.start_collector(self.env, self.actor, self.env_cfg.num_envs * self.train.steps_per_update)
        self.stats = EpisodeStats(self.env_cfg.num_envs)
        self.loop: dict[str, Any] = {"steps": 0, "updates": 0, "next_eval": self.train.eval_every,
                                     "steps_to_target": None, "first_hit": None, "last": {}}

    @property
    def finished(self) -> bool:
        return super().finished or (self.cfg.stop_at_target and self.loop["steps_to_target"] is not None)

    def describe(self) -> str:
        return f"gridnav {self.channel.label()}"

    def train_iteration(self) -> Optional[dict[str, Any]]:
        batch = self.next_batch()
        loop = self.loop
        self.stats.update(batch)
        losses = update(batch, self.comm, self.loss_module, self.gae, self.opt, self.train,
                        self.loss_cfg.weight(loop["steps"]), loop["steps"])
        loop["steps"] += self.frames
        loop["updates"] += 1
        steps = loop["steps"]
        if not (steps >= loop["next_eval"] or steps >= self.train.env_steps):
            return None
        loop["next_eval"] += self.train.eval_every
        row = {"env_steps": steps, "updates": loop["updates"], **self.stats.summary(), **losses,
               "seconds": self.clock()}
        self.stats.clear()
        loop["last"] = row
        ok = (row["episodes"] and row["len_over_oracle"] <= self.cfg.target_ratio
              and steps >= self.env_cfg.num_envs * self.env_cfg.max_steps)
        if loop["steps_to_target"] is None and ok and loop["first_hit"] is not None:
            loop["steps_to_target"] = loop["first_hit"]
        loop["first_hit"] = (loop["first_hit"] or steps) if ok else None
        return row

    def postfix(self) -> dict[str, float]:
        last = self.loop["last"]
        return {"len_oracle": last.get("len_over_oracle", math.nan), "ret": last.get("mean_return", math.nan)}

    def log_line(self, row: Mapping[str, Any]) -> str:
        return (f"steps {row['env_steps']}: return {row['mean_return']:.3f} length {row['mean_length']:.2f} "
                f"success {row['success_rate']:.3f} len/oracle {row['len_over_oracle']:.3f} "
                f"bits/msg {row['payload_bits_per_message']:.2f} entropy {row['entropy']:.3f} "
                f"({row['env_steps'] / row['seconds']:.0f} steps/s)")

    def final_metrics(self) -> dict[str, Any]:
        self.collector.shutdown()
        seconds = self.clock()
        env_cfg, seed, loop = self.env_cfg, self.seed, self.loop
        eval_env = GridNavEnv.from_config(env_cfg, seed=seed + EVAL_SEED_OFFSET)
        sample = evaluate(eval_env, self.actor, ExplorationType.RANDOM, self.comm)
        greedy = evaluate(eval_env, self.actor, ExplorationType.DETERMINISTIC)
        if "symbols" in sample:  # fit the message code on other episodes than those it is measured on
            fits = [evaluate(GridNavEnv.from_config(env_cfg, seed=seed + FIT_SEED_OFFSET + r), self.actor,
                             ExplorationType.RANDOM, self.comm) for r in range(FIT_ROUNDS)]
            fit, fit_prev = torch.cat([f["symbols"] for f in fits]), torch.cat([f["previous"] for f in fits])
            test, test_prev = sample.pop("symbols"), sample.pop("previous")
            sample.update(message_code_bits(self.channel, fit, test, fit_prev, test_prev))
            sample.update(entropy_bits(self.channel, fit, test, fit_prev, test_prev))
        return {
            "message_size": self.comm.n, "lam": self.loss_cfg.lam, "algo": self.train.algo,
            "env_steps": loop["steps"], "updates": loop["updates"], "target_ratio": self.cfg.target_ratio,
            "steps_to_target": loop["steps_to_target"],
            **{f"final_{k}": v for k, v in loop["last"].items() if k not in ("env_steps", "updates", "seconds")},
            **{f"eval_{k}": v for k, v in sample.items()},
            **{f"greedy_{k}": v for k, v in greedy.items()},
            "env_steps_per_s": loop["steps"] / seconds if seconds > 0 else math.nan,
        }

    def state_dict(self) -> dict[str, Any]:
        return {"loop": dict(self.loop), "model": self.loss_module.state_dict(), "optimizer": self.opt.state_dict(),
                "stats": self.stats.state_dict(), "env": self.env.state_dict(), "env_rng": self.env._rng.get_state(),
                "collector": self.collector.state_dict(),
                # the collector's next observation (the episodes in flight); TorchRL keeps it in _carrier
                "carrier": self.collector._carrier.clone(), "channel": self.channel.get_state()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.loss_module.load_state_dict(state["model"])
        self.opt.load_state_dict(state["optimizer"])
        self.stats.load_state_dict(state["stats"])
        self.env.load_state_dict(state["env"])
        self.env._rng.set_state(state["env_rng"])
        self.collector.load_state_dict(state["collector"], strict=False)
        self.collector._carrier = state["carrier"]
        self.channel.set_state(state["channel"])
        self.loop = dict(state["loop"])

    def model_state(self) -> dict[str, Any]:
        """The final actor and critic (``loss_module`` keys) and the channel's state."""
        return {"model": self.loss_module.state_dict(), "channel": self.channel.get_state()}


__all__ = ["EVAL_SEED_OFFSET", "FIELDS", "GridNavTask", "build", "update"]
