"""The actor-critic update every RL task shares: TorchRL's A2C or PPO loss, GAE, Adam, and the
length penalty on the messages of the loss's own actor forward (:class:`~dcomm.rl.comm.Communication`).

The keys are those of the group ``"agents"``: per-agent reward, done and terminated (a task whose env
keeps done at the root expands it into the group first), the critic's ``state_value``.
"""

from __future__ import annotations

import math
from typing import Any, Iterator

import torch
from tensordict import TensorDictBase
from torchrl.objectives import A2CLoss, ClipPPOLoss
from torchrl.objectives.value import GAE

from dcomm.rl.config import A2CTrainConfig, check_message_entropy
from dcomm.rl.keys import ACTION, LOSS_KEYS as KEYS, VALUE
from dcomm.tasks.base import Objects, Task

def make_loss(train: Any, actor, critic) -> tuple[Any, GAE, torch.optim.Optimizer]:
    """The loss module (``train.algo``: A2C or clipped PPO), its GAE and an Adam over both networks.

    ``train``: an :class:`A2CTrainConfig`."""
    if train.algo == "a2c":
        loss = A2CLoss(actor, critic, entropy_coeff=train.entropy_coeff, critic_coeff=train.critic_coeff,
                       loss_critic_type="l2", functional=False)
    else:
        loss = ClipPPOLoss(actor, critic, clip_epsilon=train.clip_epsilon, entropy_coeff=train.entropy_coeff,
                           critic_coeff=train.critic_coeff, loss_critic_type="l2", normalize_advantage=False,
                           functional=False)
    loss.set_keys(action=ACTION, **KEYS)
    gae = GAE(gamma=train.gamma, lmbda=train.lmbda, value_network=critic, average_gae=False)
    gae.set_keys(**KEYS)
    opt = torch.optim.Adam(loss.parameters(), lr=train.lr)
    return loss, gae, opt


def message_entropy(channel, u) -> torch.Tensor:
    """Entropy (nats) of the symbols a channel sends for sender output ``u``, summed over the message:
    ``-sum_i sum_k p_ik log p_ik`` with ``p = channel.symbol_probs(u)``, shape ``u``'s leading dims.
    For a channel trained by policy gradient (RCL) it is the message's own exploration bonus."""
    p = channel.symbol_probs(u)
    return -(p * torch.log(p.clamp_min(1e-12))).sum((-1, -2))


def annealed_lr(train: Any, steps: int) -> float:
    r"""The learning rate after ``steps`` env steps: ``train.lr``, or with ``train.lr_anneal`` linearly
    down to 0 at ``train.env_steps``, :math:`\eta (1 - t / T)` (the PPO schedule of Schulman et al.)."""
    if not getattr(train, "lr_anneal", False):
        return train.lr
    return train.lr * max(0.0, 1.0 - steps / train.env_steps)


def passes(batch: TensorDictBase, epochs: int, size: int) -> Iterator[TensorDictBase]:
    """``epochs`` passes over ``batch``: the whole batch each time (``size = 0``), or its env steps
    (all leading dims flattened) in a fresh random order, ``size`` at a time (the last part may be smaller)."""
    if not size:
        for _ in range(epochs):
            yield batch
        return
    flat = batch.reshape(-1)
    for _ in range(epochs):
        order = torch.randperm(flat.shape[0], device=flat.device)
        for start in range(0, flat.shape[0], size):
            yield flat[order[start:start + size]]


def update(batch: TensorDictBase, comm, loss_module, gae: GAE, opt, train: Any, lam: float,
           steps: int = 0) -> dict[str, float]:
    """GAE, then ``ppo_epochs`` (1 for A2C) passes over the batch at the learning rate :func:`annealed_lr`
    gives for ``steps`` env steps done so far: one gradient step per pass on the whole batch, or with
    ``train.minibatch_size`` one per minibatch of that many env steps (shuffled each pass). Returns the
    last step's losses.

    ``comm``: whatever holds the :class:`~dcomm.rl.comm.Communication` state after the loss's actor
    forward (``last_sender_input``, with its graph, and ``channel``), for ``lam * mean(penalty(u))`` and,
    with ``train.msg_entropy_coeff``, the bonus ``- coeff * mean(message_entropy(u))``."""
    with torch.no_grad():
        gae(batch)
    if train.normalize_advantage:
        adv = batch[KEYS["advantage"]]
        batch[KEYS["advantage"]] = (adv - adv.mean()) / adv.std().clamp_min(1e-6)
    epochs = train.ppo_epochs if train.algo == "ppo" else 1
    for group in opt.param_groups:
        group["lr"] = annealed_lr(train, steps)
    for part in passes(batch, epochs, getattr(train, "minibatch_size", 0)):
        out = loss_module(part)
        u = comm.last_sender_input  # sender output of the loss's own actor forward, with its graph
        total = out["loss_objective"] + out["loss_critic"] + out.get("loss_entropy", 0.0)
        if getattr(train, "msg_entropy_coeff", 0.0):
            total = total - train.msg_entropy_coeff * message_entropy(comm.channel, u).mean()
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


class OnPolicyTask(Task):
    """What the on-policy RL tasks share: counters in ``self.loop`` (``steps``, ``updates``), a budget
    of ``self.train.env_steps`` env steps, and a :class:`~torchrl.collectors.Collector` of
    ``self.frames`` env steps a batch over the env with :class:`~dcomm.tasks.gridnav.agents.FreshNoise` around
    the actor (:meth:`start_collector`, :meth:`next_batch`). A subclass builds its env, agents and
    loss in ``__init__(objs, seed)``."""

    step_key = "env_steps"
    unit = "step"
    unit_scale = True
    loop: dict[str, Any]
    train: Any

    @classmethod
    def from_config(cls, objs: Objects, seed: int) -> "OnPolicyTask":
        return cls(objs, seed)  # type: ignore[call-arg]

    def start_collector(self, env, actor, frames: int) -> None:
        from torchrl.collectors import Collector

        from dcomm.rl.policy import FreshNoise

        self.frames = frames
        self.collector = Collector(env, FreshNoise(actor), frames_per_batch=frames, total_frames=-1,
                                   auto_register_policy_transforms=False)
        self._batches = None

    def next_batch(self) -> TensorDictBase:
        if self._batches is None:
            self._batches = iter(self.collector)
        return next(self._batches)

    @property
    def iteration(self) -> int:
        return self.loop["updates"]

    @property
    def position(self) -> int:
        return self.loop["steps"]

    @property
    def total(self) -> int:
        return self.train.env_steps

    @property
    def finished(self) -> bool:
        return self.loop["steps"] >= self.train.env_steps


__all__ = ["A2CTrainConfig", "ACTION", "check_message_entropy", "KEYS", "OnPolicyTask", "VALUE", "annealed_lr", "make_loss", "message_entropy", "passes", "update"]
