"""Multi-agent tasks whose agents talk only through a dcomm channel, trained with A2C or PPO.

TorchRL end to end: the env of ``env`` (:mod:`dcomm.tasks.vmas.envs`: dcomm's VMAS scenarios, any
VMAS scenario, a PettingZoo parallel env, or a user's own; the env's own communication off), a
:class:`~torchrl.collectors.Collector`, and the update every RL task shares (:mod:`dcomm.rl.onpolicy`).
The env keeps ``done`` at the root; each batch gets it expanded into the agents' group for GAE.

One iteration is one update on ``num_envs x steps_per_update`` env steps. The final evaluation runs
one episode in each of ``num_envs`` environments seeded apart from training (up to ``env.max_steps``
steps, or the env's own end), samples actions, and counts every message's payload bits and the
channel's wire bits (its framed stream, decoded and checked). The team return is the agents' mean
return. The env's own communication (``env.comm``, a reference arm) sends nothing through dcomm; the
symbols of one where every agent speaks a symbol a step (dcomm's scenarios, VMAS's) are counted
apart (:func:`env_comm_bits`).

A checkpoint of dcomm's own scenarios holds the episodes in flight, so a resumed run ends as an
uninterrupted one; for any other env the resumed run starts new episodes (the model, optimizer,
counters and channel state are restored).
"""

from __future__ import annotations

import copy
import math
from typing import Any, Mapping, Optional

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from dcomm.channels import Channel, build_channel
from dcomm.bits.ans import stream_bits
from dcomm.registry import TASKS
from dcomm.rl.keys import MESSAGE, MSG_BITS
from dcomm.rl.policy import FreshNoise
from dcomm.rl.comm import Topology
from dcomm.rl.keys import GROUP
from dcomm.rl.onpolicy import OnPolicyTask, make_loss, update
from dcomm.rl.keys import ACTION
from dcomm.tasks.base import Objects
from dcomm.tasks.vmas.agents import make_agents
from dcomm.tasks.vmas.bits import sender_bits
from dcomm.tasks.vmas.config import VmasTaskConfig

EVAL_SEED_OFFSET = 10_000  # final evaluation episodes come from env seed (seed + offset)
FIT_SEED_OFFSET = 20_000  # held-out episodes that the message codes are fitted on (seed + offset)
FIELDS = ["env_steps", "updates", "episodes", "mean_return", "payload_bits_per_message", "entropy",
          "loss_objective", "loss_critic", "penalty", "seconds"]
SYMBOLS = (GROUP, "msg_symbols")


def make_env(cfg: Any, seed: int, num_envs: Optional[int] = None, positions: bool = False):
    """The TorchRL env of the env config ``cfg`` (its ``make``), seeded with ``seed``; ``num_envs``
    replaces ``cfg.num_envs`` where given; ``positions``: with the agents' positions (VMAS envs only)."""
    return cfg.make(seed, num_envs, positions=True) if positions else cfg.make(seed, num_envs)


def needs_positions(objs: Objects) -> bool:
    """Whether the run's topology reads the agents' positions (``model.topology=knearest``)."""
    return getattr(objs["model"], "topology", None) == "knearest"


def _vmas_rng() -> list:
    """VMAS's generator states ``[torch, numpy, random]``: one list for all VMAS envs of the process."""
    from vmas.simulator.environment.environment import Environment

    return Environment.vmas_random_state


def scenario_defaults(cfg: Any, env: Any) -> tuple[str, Any, bool]:
    """``(topology, edges, share_params)`` the model's nulls stand for: a dcomm scenario's own; for any
    other env every agent hears every other one, and agents share weights unless they differ in size."""
    if getattr(cfg, "ours", False):
        from dcomm.tasks.vmas.scenarios import OURS

        s = OURS[cfg.scenario]
        return s.topology, s.edges, s.share_params
    return "all", None, not getattr(env, "heterogeneous", False)


def build_agents(objs: Objects, env: Any, channel: Any) -> tuple[Any, Any, Any]:
    """``(actor, policy, critic)`` of the run ``objs`` for ``env`` (any number of env slots), the
    policy's messages on ``channel``."""
    env_cfg, m, train = objs["env"], objs["model"], objs["train"]
    kind, edges, share = scenario_defaults(env_cfg, env)
    agents = env.full_action_spec[GROUP, "action"].shape[-1]
    topology = Topology.build(m.topology or kind, agents, m.edges if m.topology else edges, k=m.k)
    share = share if m.share_params is None else m.share_params
    obs = env.full_observation_spec[GROUP, "observation"].shape[-1]
    actions = env.full_action_spec[GROUP, "action"].space.n
    return make_agents(obs, actions, agents, channel, m, topology, share,
                       return_log_prob=train.algo == "ppo", faults=objs.get("faults"))


def expand_done(batch: TensorDictBase) -> TensorDictBase:
    """Copy the root ``done``/``terminated`` of ``next`` into the agents' group (GAE reads them there)."""
    nxt = batch.get("next")
    shape = nxt.get((GROUP, "reward")).shape
    for key in ("done", "terminated"):
        nxt.set((GROUP, key), nxt.get(key).unsqueeze(-2).expand(shape))
    return batch


def team_reward(td: TensorDictBase) -> torch.Tensor:
    """``(..., )`` the agents' mean reward of every step of ``td`` (dcomm's scenarios share one reward:
    the mean is each agent's, exactly)."""
    return td.get(("next", GROUP, "reward"))[..., 0].mean(-1)


class Returns:
    """Team return (the agents' mean, :func:`team_reward`) of every episode that ended, per window."""

    def __init__(self, num_envs: int) -> None:
        self.ret = torch.zeros(num_envs)
        self.returns: list[torch.Tensor] = []
        self.bits: list[torch.Tensor] = []

    def update(self, batch: TensorDictBase) -> None:
        reward = team_reward(batch)  # (N, T)
        done = batch.get(("next", "done"))[..., 0]
        for t in range(reward.shape[1]):
            self.ret += reward[:, t]
            if done[:, t].any():
                self.returns.append(self.ret[done[:, t]].clone())
                self.ret[done[:, t]] = 0.0
        self.bits.append(batch.get(MSG_BITS).reshape(-1).float())

    def summary(self) -> dict[str, float]:
        returns = torch.cat(self.returns) if self.returns else torch.zeros(0)
        out = {"episodes": int(returns.numel()),
               "mean_return": float(returns.mean()) if returns.numel() else math.nan,
               "payload_bits_per_message": float(torch.cat(self.bits).mean()) if self.bits else math.nan}
        self.returns, self.bits = [], []
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"ret": self.ret.clone(), "returns": list(self.returns), "bits": list(self.bits)}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.ret, self.returns, self.bits = state["ret"].clone(), list(state["returns"]), list(state["bits"])


def env_comm_bits(actions: torch.Tensor, comm: int) -> dict[str, float]:
    """Bits of the env's own communication (``env.comm = C``), which no dcomm channel counts: each agent's
    symbol at each step is VMAS's flat action modulo ``C`` (``actions``, any shape), and every one is heard.

    ``env_comm_fixed_bits_per_message``: a fixed-length code, ``ceil(log2 C)`` bits a symbol.
    ``env_comm_coded_bits_per_message``: one entropy-coded stream of all the symbols under their own
    frequencies (decoded and checked, header included), per symbol; the ``C`` frequencies are not counted."""
    symbols = (actions.long() % comm).reshape(-1, 1)
    freq = torch.bincount(symbols.reshape(-1), minlength=comm).double()
    return {"env_comm_fixed_bits_per_message": float(math.ceil(math.log2(comm))),
            "env_comm_coded_bits_per_message": stream_bits(symbols, (freq / freq.sum()).unsqueeze(0)) / len(symbols)}


def _rollout(env, actor, exploration: ExplorationType) -> TensorDictBase:
    with set_exploration_type(exploration):
        return env.rollout(env.max_steps, policy=FreshNoise(actor), break_when_any_done=False)


@torch.no_grad()
def evaluate(env, actor, policy, exploration: ExplorationType = ExplorationType.RANDOM,
             fit_env: Any = None) -> dict[str, float]:
    """One episode in each of ``env``'s environments: mean team return, payload bits per message, and
    the wire bits per message of the channel's own stream of every message sent (decoded and checked);
    with the env's own communication, its symbols' bits too (:func:`env_comm_bits`). An episode that
    ends before ``env.max_steps`` counts up to its end; its env's next episode does not count. Then each
    sender's bits per episode and the coded bits (:func:`dcomm.tasks.vmas.bits.sender_bits`), the codes
    fitted on one episode in each environment of ``fit_env()`` (a callable that builds the env, called after
    the evaluation's rollout)."""
    td = _rollout(env, actor, exploration)
    done = td.get(("next", "done"))[..., 0].long()  # (N, T)
    first = (done.cumsum(-1) - done) == 0  # the steps of each env's first episode
    channel: Channel = policy.channel
    if SYMBOLS in td.keys(True, True):
        sent = td.get(SYMBOLS)
    else:  # a real-valued channel sends its input as is (the none channel sends nothing)
        sent = channel(policy.comm.codec.encode(td.get(MESSAGE))[0]).value
    messages = sent.shape[:-1].numel()
    world = getattr(getattr(env, "_env", None), "world", None)
    comm = world.dim_c if world is not None and all(not a.silent for a in world.agents) else 0
    return {"episodes": env.batch_size[0],
            "return": float((team_reward(td) * first).sum(1).mean()),
            "payload_bits_per_message": float(td.get(MSG_BITS).float().mean()),
            "framed_bits_per_message": channel.wire_bits(sent) / messages if messages else math.nan,
            **(env_comm_bits(td.get(ACTION), comm) if comm else {}),
            **sender_bits(td, policy, None if fit_env is None or SYMBOLS not in td.keys(True, True)
                          else _rollout(fit_env(), actor, exploration))}


@TASKS.register("vmas", VmasTaskConfig)
class VmasTask(OnPolicyTask):
    """A VMAS scenario (``env.scenario``) with every message between agents on a dcomm channel."""

    execution = "dcomm.tasks.vmas.deploy"
    report = "dcomm.tasks.vmas.report"
    smoke = ("env.num_envs=8", "env.max_steps=6", "train.steps_per_update=3", "train.env_steps=72", "train.eval_every=36",
             "model.hidden=16", "model.critic_hidden=16", "model.message_size=3")

    fields = FIELDS
    summary_keys = ("env_steps", "eval_return", "eval_payload_bits_per_message", "eval_framed_bits_per_message")

    def __init__(self, objs: Objects, seed: int) -> None:
        self.env_cfg: Any = objs["env"]
        self.model_cfg, self.loss_cfg, self.train = objs["model"], objs["loss"], objs["train"]
        self.seed = seed
        self.channel = build_channel(objs["channel"])
        self.positions = needs_positions(objs)
        self.env = make_env(self.env_cfg, seed, positions=self.positions)
        self.actor, self.policy, self.critic = build_agents(objs, self.env, self.channel)
        self.loss_module, self.gae, self.opt = make_loss(self.train, self.actor, self.critic)
        self.start_collector(self.env, self.actor, self.env_cfg.num_envs * self.train.steps_per_update)
        self.stats = Returns(self.env_cfg.num_envs)
        self.loop: dict[str, Any] = {"steps": 0, "updates": 0, "next_eval": self.train.eval_every, "last": {}}

    def describe(self) -> str:
        return f"vmas {self.env_cfg.label()} {self.channel.label()}"

    def train_iteration(self) -> Optional[dict[str, Any]]:
        batch = expand_done(self.next_batch())
        self.stats.update(batch)
        loop = self.loop
        losses = update(batch, self.policy, self.loss_module, self.gae, self.opt, self.train,
                        self.loss_cfg.weight(loop["steps"]), loop["steps"])
        loop["steps"] += self.frames
        loop["updates"] += 1
        if not (loop["steps"] >= loop["next_eval"] or loop["steps"] >= self.train.env_steps):
            return None
        loop["next_eval"] += self.train.eval_every
        row = {"env_steps": loop["steps"], "updates": loop["updates"], **self.stats.summary(), **losses,
               "seconds": self.clock()}
        loop["last"] = row
        return row

    def postfix(self) -> dict[str, float]:
        return {"ret": self.loop["last"].get("mean_return", math.nan)}

    def log_line(self, row: Mapping[str, Any]) -> str:
        return (f"steps {row['env_steps']}: return {row['mean_return']:.3f} bits/msg "
                f"{row['payload_bits_per_message']:.2f} entropy {row['entropy']:.3f} "
                f"({row['env_steps'] / row['seconds']:.0f} steps/s)")

    def final_metrics(self) -> dict[str, Any]:
        self.collector.shutdown()
        seconds = self.clock()
        loop = self.loop
        sample = evaluate(make_env(self.env_cfg, self.seed + EVAL_SEED_OFFSET, positions=self.positions),
                          self.actor, self.policy,
                          fit_env=lambda: make_env(self.env_cfg, self.seed + FIT_SEED_OFFSET, positions=self.positions))
        return {"scenario": self.env_cfg.label(), "agents": self.policy.comm.topology.agents,
                "message_size": self.policy.comm.n, "lam": self.loss_cfg.lam,
                "algo": self.train.algo, "env_steps": loop["steps"], "updates": loop["updates"],
                **{f"final_{k}": v for k, v in loop["last"].items() if k not in ("env_steps", "updates", "seconds")},
                **{f"eval_{k}": v for k, v in sample.items()},
                "env_steps_per_s": loop["steps"] / seconds if seconds > 0 else math.nan}

    @property
    def exact(self) -> bool:
        """Whether a checkpoint holds the episodes in flight (dcomm's own scenarios)."""
        return bool(getattr(self.env_cfg, "ours", False))

    def state_dict(self) -> dict[str, Any]:
        """Model, optimizer, counters and window, the channel's noise state and, for dcomm's own scenarios,
        the episodes in flight (every entity's position and velocity, the goals, the step counters, the
        collector's carrier), and VMAS's own generators (VMAS swaps in one torch/numpy/random state of its
        own, shared by all its envs, around every call)."""
        if not self.exact:
            return {"loop": dict(self.loop), "model": self.loss_module.state_dict(),
                    "optimizer": self.opt.state_dict(), "stats": self.stats.state_dict(),
                    "channel": self.channel.get_state()}
        world, scenario = self.env._env.world, self.env._env.scenario
        entities = [(e.state.pos.clone(), e.state.vel.clone()) for e in (*world.agents, *world.landmarks)]
        return {"loop": dict(self.loop), "model": self.loss_module.state_dict(), "optimizer": self.opt.state_dict(),
                "stats": self.stats.state_dict(), "channel": self.channel.get_state(), "entities": entities,
                "vmas_rng": copy.deepcopy(_vmas_rng()),
                "goal": scenario.goal.clone(), "env_steps": self.env._env.steps.clone(),
                "collector": self.collector.state_dict(), "carrier": self.collector._carrier.clone()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.loss_module.load_state_dict(state["model"])
        self.opt.load_state_dict(state["optimizer"])
        self.stats.load_state_dict(state["stats"])
        self.channel.set_state(state["channel"])
        self.loop = dict(state["loop"])
        if "entities" not in state:  # new episodes: the returns of the ones in flight are gone
            self.stats.ret.zero_()
            return
        world, scenario = self.env._env.world, self.env._env.scenario
        for entity, (pos, vel) in zip((*world.agents, *world.landmarks), state["entities"]):
            entity.set_pos(pos, batch_index=None)
            entity.set_vel(vel, batch_index=None)
        scenario.goal.copy_(state["goal"])
        _vmas_rng()[:] = copy.deepcopy(state["vmas_rng"])  # in place: VMAS's methods hold this very list
        self.env._env.steps.copy_(state["env_steps"])
        self.collector.load_state_dict(state["collector"], strict=False)
        self.collector._carrier = state["carrier"]
        self.loop = dict(state["loop"])

    def model_state(self) -> dict[str, Any]:
        return {"model": self.loss_module.state_dict(), "channel": self.channel.get_state()}


__all__ = ["EVAL_SEED_OFFSET", "FIELDS", "VmasTask", "env_comm_bits", "evaluate", "expand_done", "make_env",
           "team_reward"]
