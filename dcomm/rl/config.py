"""The on-policy trainer's config (``conf/train/a2c.yaml``), shared by every RL task, and its cross-group
check; light to import (no torchrl), so registering it costs nothing."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from dcomm.registry import register_config
from dcomm.validate import integer, number, one_of, probability


@register_config("train", "a2c")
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
    msg_entropy_coeff: float = 0.0
    lr_anneal: bool = False
    minibatch_size: int = 0

    @staticmethod
    def irrelevant_keys(values: Mapping[str, Any]) -> set[str]:
        """At ``msg_entropy_coeff = 0`` there is no message bonus, without ``lr_anneal`` the learning rate is
        constant, and at ``minibatch_size = 0`` every step takes the whole batch, as before these keys existed."""
        return {key for key in ("msg_entropy_coeff", "lr_anneal", "minibatch_size") if not values.get(key)}

    def __post_init__(self) -> None:
        one_of("train.algo", self.algo, ("a2c", "ppo"))
        for key, low in (("env_steps", 1), ("steps_per_update", 1), ("ppo_epochs", 1), ("eval_every", 1),
                         ("threads", 0), ("checkpoint_every", 0), ("minibatch_size", 0)):
            integer(f"train.{key}", getattr(self, key), low)
        for key in ("gamma", "lmbda"):
            probability(f"train.{key}", getattr(self, key))
        number("train.lr", self.lr, 0, low_open=True)
        for key in ("entropy_coeff", "critic_coeff", "max_grad_norm", "clip_epsilon", "msg_entropy_coeff"):
            number(f"train.{key}", getattr(self, key), 0)


def check_message_entropy(objs: Mapping[str, Any]) -> None:
    """``train.msg_entropy_coeff`` needs a channel with symbols (it is their entropy); training's
    faults are flips and erasures (a delay needs the previous step's message, only execution has it)."""
    from dcomm.channels import build_channel

    faults = objs.get("faults")
    if faults is not None:
        faults.check_training(rl=True)

    train, channel = objs.get("train"), objs.get("channel")
    if train is not None and channel is not None and getattr(train, "msg_entropy_coeff", 0.0) \
            and build_channel(channel).alphabet_size is None:
        raise ValueError(f"train.msg_entropy_coeff needs a channel that sends symbols; channel={channel.name} "
                         "sends none (set train.msg_entropy_coeff=0)")


__all__ = ["A2CTrainConfig", "check_message_entropy"]
