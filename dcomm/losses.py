"""The ``loss`` group: task loss plus the length penalty and the rate term, on one schedule."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

from dcomm.registry import register_config
from dcomm.validate import integer, number


@register_config("loss", "length")
@dataclass
class LengthLossConfig:
    """Schema of ``conf/loss/length.yaml``:
    ``task loss + s(progress) * (lam * mean length penalty + rate * mean rate)``, where the rate is
    the expected entropy-coded bits per element under the learned prior (:meth:`Channel.rate`) and
    ``s`` the schedule (0 for ``delay``, then a linear ramp to 1 over ``ramp``)."""

    name: str
    lam: float
    delay: int
    ramp: int
    rate: float = 0.0

    def __post_init__(self) -> None:
        for key in ("lam", "rate"):
            number(f"loss.{key}", getattr(self, key), 0)
        for key in ("delay", "ramp"):
            integer(f"loss.{key}", getattr(self, key), 0)

    @staticmethod
    def irrelevant_keys(values: Mapping[str, Any]) -> set[str]:
        """At ``lam = rate = 0`` the schedule changes nothing, and ``rate = 0`` is training without the
        rate term, as before it existed (see :func:`dcomm.config.effective_config`)."""
        rate = set() if values.get("rate") else {"rate"}
        return rate if values.get("lam") or values.get("rate") else rate | {"delay", "ramp"}

    def weight(self, progress: int) -> float:
        """Penalty weight after ``progress`` epochs (Cora) or env steps (RL): 0 for ``delay``,
        then linear up to ``lam`` over ``ramp``."""
        return self._scheduled(self.lam, progress)

    def rate_weight(self, progress: int) -> float:
        """The rate term's weight on the same schedule, up to ``rate``."""
        return self._scheduled(self.rate, progress)

    def full(self, progress: int) -> bool:
        """Whether both weights have reached their final values (always, when both are 0)."""
        return self.weight(progress) >= self.lam and self.rate_weight(progress) >= self.rate

    def _scheduled(self, value: float, progress: int) -> float:
        if progress < self.delay:
            return 0.0
        if self.ramp == 0:
            return value
        return value * min(1.0, (progress - self.delay) / self.ramp)


def add_weighted(loss: Any, weighted: tuple[tuple[float, Callable[[], Any]], ...]) -> tuple[Any, list[float]]:
    """``loss + w_1 * t_1() + w_2 * t_2() + ...`` in that order, and each term's value. A term whose weight
    is 0 is evaluated (its value is logged) but kept out of the graph."""
    import torch

    values = []
    for weight, term in weighted:
        if weight:
            value = term()
            loss = loss + weight * value
        else:
            with torch.no_grad():
                value = term()
        values.append(value.item())
    return loss, values
