"""A dcomm task in one package plus its YAML, outside the package: name an item through the channel.

Load it with ``DCOMM_PLUGINS=relay_task`` (this folder's parent on ``PYTHONPATH``), then
``dcomm task=relay channel=discrete channel.levels=4`` trains it; the runner keeps the files,
logs, checkpoints and resume, ``dcomm-report`` reports it. ``conf/task/relay.yaml`` selects the
task's ``model`` and ``train`` options, whose dataclass defaults are the options themselves.

A sender sees an item ``i`` in ``0..items-1`` (a learned embedding, ``message_size``
pre-activations), sends it through the codec and the channel, and a receiver maps what it got to
logits over the items; cross-entropy plus ``loss.lam`` times the channel's length penalty.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

import torch
import torch.nn.functional as F
from torch import nn

from dcomm.channels import Channel, build_channel
from dcomm.channels.transceiver import Transceiver
from dcomm.registry import TASKS, add_config_dir, register_config
from dcomm.tasks.base import Objects, Task
from dcomm.validate import integer

EVAL_SEED = 7


@dataclass
class RelayTaskConfig:
    name: str = "relay"
    items: int = 16

    def __post_init__(self) -> None:
        integer("task.items", self.items, 2)


@register_config("model", "relay")
@dataclass
class RelayModelConfig:
    name: str = "relay"
    message_size: int = 4
    sender_gain: float = 1.0
    receiver_gain: float = 1.0
    receiver_offset: float = 0.5


@register_config("train", "relay")
@dataclass
class RelayTrainConfig:
    name: str = "relay"
    steps: int = 300
    batch: int = 128
    lr: float = 0.05
    eval_every: int = 50
    threads: int = 0
    checkpoint_every: int = 0

    def __post_init__(self) -> None:
        for key in ("steps", "batch", "eval_every"):
            integer(f"train.{key}", getattr(self, key), 1)


class Relay(nn.Module):
    """Sender embedding -> codec -> channel -> codec -> receiver logits."""

    def __init__(self, items: int, channel: Channel, cfg: RelayModelConfig) -> None:
        super().__init__()
        self.channel = channel
        n = channel.fixed_length or cfg.message_size
        self.codec = Transceiver(channel, sender_gain=cfg.sender_gain, receiver_gain=cfg.receiver_gain,
                           receiver_offset=cfg.receiver_offset, logits="raw")
        self.sender = nn.Embedding(items, self.codec.sender_width(n))
        self.receiver = nn.Linear(n, items)

    def forward(self, item: torch.Tensor):
        u, _ = self.codec.encode(self.sender(item))
        t = self.channel(u)
        return self.receiver(self.codec.decode(t.value)), u, t


@TASKS.register("relay", RelayTaskConfig)
class RelayTask(Task):
    fields = ["step", "loss", "accuracy", "payload_bits_per_message"]
    step_key = "step"
    unit = "step"
    summary_keys = ("accuracy", "payload_bits_per_message", "framed_bits_per_message")
    report = "relay_task.report"  # dcomm-report: its table and figure (relay_task/report.py)
    smoke = ("train.steps=60", "train.eval_every=20")
    execution = "relay_task.deploy"  # dcomm-eval / dcomm-deploy / dcomm-robustness: sender and receiver as a team

    def __init__(self, objs: Objects, channel: Channel, model: Relay) -> None:
        self.cfg, self.train, self.loss_cfg = objs["task"], objs["train"], objs["loss"]
        self.channel, self.model = channel, model
        self.opt = torch.optim.Adam(model.parameters(), lr=self.train.lr)
        self.step = 0

    @classmethod
    def from_config(cls, objs: Objects, seed: int) -> "RelayTask":
        channel = build_channel(objs["channel"])
        return cls(objs, channel, Relay(objs["task"].items, channel, objs["model"]))

    @property
    def iteration(self) -> int:
        return self.step

    @property
    def position(self) -> int:
        return self.step

    @property
    def total(self) -> int:
        return self.train.steps

    @property
    def finished(self) -> bool:
        return self.step >= self.train.steps

    @torch.no_grad()
    def _evaluate(self) -> dict[str, Any]:
        items = torch.arange(self.cfg.items)
        with self.channel.replay(EVAL_SEED):
            logits, _, t = self.model(items)
        return {"accuracy": float((logits.argmax(-1) == items).float().mean()),
                "payload_bits_per_message": float(self.channel.payload_bits(t).sum(-1).mean()),
                "framed_bits_per_message": self.channel.wire_bits(t.sent) / self.cfg.items}

    def train_iteration(self) -> Optional[dict[str, Any]]:
        item = torch.randint(0, self.cfg.items, (self.train.batch,))
        logits, u, _ = self.model(item)
        loss = F.cross_entropy(logits, item)
        lam = self.loss_cfg.weight(self.step)
        if lam:
            loss = loss + lam * self.channel.penalty(u).mean()
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        self.step += 1
        if self.step % self.train.eval_every and self.step < self.train.steps:
            return None
        ev = self._evaluate()
        return {"step": self.step, "loss": loss.item(), "accuracy": ev["accuracy"],
                "payload_bits_per_message": ev["payload_bits_per_message"]}

    def final_metrics(self) -> dict[str, Any]:
        return {"lam": self.loss_cfg.lam, "items": self.cfg.items, **self._evaluate()}

    def state_dict(self) -> dict[str, Any]:
        return {"step": self.step, "model": self.model.state_dict(), "optimizer": self.opt.state_dict(),
                "channel": self.channel.get_state()}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.step = int(state["step"])
        self.model.load_state_dict(state["model"])
        self.opt.load_state_dict(state["optimizer"])
        self.channel.set_state(state["channel"])

    def model_state(self) -> dict[str, Any]:
        return {"model": self.model.state_dict(), "channel": self.channel.get_state()}


add_config_dir(Path(__file__).parent / "conf")
