"""Channel faults on the frames of a link: bit flips, erasures and delay, seeded per link.

:class:`FaultConfig` (config group ``faults``, and the ``--flip/--erase/--delay`` options of
``dcomm-eval`` and ``dcomm-deploy``) names the faults; :class:`LinkFaults` applies them to the
frames (:mod:`dcomm.link.frames`) one link carries in one time slot:

* **bit flips**: each bit of a frame flips independently, ``0 -> 1`` with probability ``p01`` and
  ``1 -> 0`` with ``p10`` (``flip = p`` sets both: the binary symmetric channel; Freed et al.'s
  asymmetric channel is ``flip_01 = 0.10, flip_10 = 0.05``);
* **erasures**: a frame is lost with probability ``erase`` (it arrives empty);
* **delay**: every frame arrives ``delay`` slots late (nothing arrives in the first ``delay``
  slots); the receiver decodes it with the dither of the slot it was sent in.

What the receiver does with a frame the faults broke is :func:`dcomm.link.frames.unpack`'s rule: a
missing or failed frame is erased and reads as zeros; at execution, ``hold`` (``--hold``) makes an RL
receiver read the sender's last intact message instead (zeros until one arrived).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, fields
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np

from dcomm.registry import register_config
from dcomm.validate import integer, probability


@dataclass
class FaultConfig:
    """Schema of ``conf/faults/*.yaml``: the faults of every link (all zero: a perfect link)."""

    name: str = "none"
    flip: float = 0.0  # binary symmetric: p01 = p10 = flip
    flip_01: float = 0.0  # asymmetric flips (with flip = 0)
    flip_10: float = 0.0
    erase: float = 0.0
    delay: int = 0  # slots; execution only
    hold: bool = False  # execution only (RL): an erased message reads as the sender's last intact one

    def __post_init__(self) -> None:
        for key in ("flip", "flip_01", "flip_10", "erase"):
            setattr(self, key, probability(f"faults.{key}", getattr(self, key)))
        if self.flip and (self.flip_01 or self.flip_10):
            raise ValueError("set either faults.flip (symmetric) or faults.flip_01 / faults.flip_10, not both")
        integer("faults.delay", self.delay, 0, 255)
        if not isinstance(self.hold, bool):
            raise ValueError(f"faults.hold must be true or false, got {self.hold!r}")

    @property
    def p01(self) -> float:
        return self.flip or self.flip_01

    @property
    def p10(self) -> float:
        return self.flip or self.flip_10

    @property
    def active(self) -> bool:
        return bool(self.p01 or self.p10 or self.erase or self.delay)

    def check_training(self, rl: bool) -> None:
        """Training draws flips and erasures only: a delay and a holding receiver need the messages of
        earlier steps, which only execution has (``rl``: the RL tasks' wording; Cora has neither)."""
        for key, off in (("delay", "0"), ("hold", "false")):
            if getattr(self, key):
                where = (f"at execution only (dcomm-eval --{key}, dcomm-deploy --{key})" if rl
                         else "to the RL tasks at execution only")
                raise ValueError(f"faults.{key} applies {where}; set faults.{key}={off}")

    @staticmethod
    def irrelevant_keys(values: Mapping[str, Any]) -> list[str]:
        """A perfect link changes nothing: the whole group drops out of the effective config (and so does
        ``hold`` when off, as before the key existed)."""
        rates = [values.get(k, 0) for k in ("flip", "flip_01", "flip_10", "erase", "delay")]
        return list(values) if not any(rates) else ["name"] + ([] if values.get("hold") else ["hold"])

    def label(self) -> str:
        parts = [f"{f.name}={getattr(self, f.name):g}" for f in fields(self)
                 if f.name not in ("name", "hold") and getattr(self, f.name)]
        return ", ".join(parts + (["receiver holds"] if self.hold else [])) or "no faults"


register_config("faults", "none")(FaultConfig)


@register_config("faults", "bsc")
@dataclass
class BscFaultConfig(FaultConfig):
    """``faults=bsc``: every bit of a frame flips with probability ``flip``."""

    name: str = "bsc"
    flip: float = 0.05


@register_config("faults", "freed")
@dataclass
class FreedFaultConfig(FaultConfig):
    """``faults=freed``: Freed et al.'s asymmetric flips, ``0 -> 1`` at 0.10 and ``1 -> 0`` at 0.05."""

    name: str = "freed"
    flip_01: float = 0.10
    flip_10: float = 0.05


def torch_uniform(size: int) -> np.ndarray:
    """``size`` draws of ``U(0, 1)`` from torch's global generator (which a run's checkpoint keeps)."""
    import torch

    return torch.rand(size, dtype=torch.float64).numpy()


def link_seed(seed: int, *path: int) -> int:
    """A 63-bit seed for the stream at ``path`` (e.g. ``(kind, sender, receiver)``) under ``seed``."""
    return int(np.random.SeedSequence([int(seed), *map(int, path)]).generate_state(2, np.uint64)[0] >> np.uint64(1))


class LinkFaults:
    """The faults of one directed link: :meth:`__call__` takes the frames of one slot and returns
    what arrives in that slot (same count; an erased frame is ``b""``).

    Args:
        cfg: the fault rates.
        seed: the link's seed (:func:`link_seed`); the same seed gives the same faults.
        uniform: the source of ``U(0, 1)`` draws (``size -> array``) instead of a generator of ``seed``.
    """

    def __init__(self, cfg: FaultConfig, seed: int = 0, *, uniform: Optional[Callable[[int], np.ndarray]] = None) -> None:
        self.cfg = cfg
        if uniform is None:
            uniform = np.random.Generator(np.random.PCG64(seed)).random
        self.uniform = uniform
        self.queue: deque[list[bytes]] = deque()

    def corrupt(self, frames: Sequence[bytes]) -> list[bytes]:
        """``frames`` after bit flips and erasures (no delay)."""
        cfg = self.cfg
        out = list(frames)
        sizes = np.fromiter((len(f) for f in out), dtype=np.int64, count=len(out))
        if (cfg.p01 or cfg.p10) and sizes.sum():
            bits = np.unpackbits(np.frombuffer(b"".join(out), dtype=np.uint8))
            draw = self.uniform(bits.size)
            flip = np.where(bits == 1, draw < cfg.p10, draw < cfg.p01)
            data = np.packbits(bits ^ flip.astype(np.uint8)).tobytes()
            ends = np.cumsum(sizes)
            out = [data[e - s:e] for s, e in zip(sizes.tolist(), ends.tolist())]
        if cfg.erase:
            lost = self.uniform(len(out)) < cfg.erase
            out = [b"" if gone else f for f, gone in zip(out, lost.tolist())]
        return out

    def __call__(self, frames: Sequence[bytes], count: int | None = None) -> list[bytes]:
        """What arrives in this slot: ``frames`` corrupted and, with a delay, the frames of ``delay``
        slots ago (``count`` empty frames while the line fills; default ``len(frames)``)."""
        out = self.corrupt(frames)
        if not self.cfg.delay:
            return out
        self.queue.append(out)
        if len(self.queue) > self.cfg.delay:
            return self.queue.popleft()
        return [b""] * (len(frames) if count is None else count)


__all__ = ["BscFaultConfig", "FaultConfig", "FreedFaultConfig", "LinkFaults", "link_seed", "torch_uniform"]
