"""SharedNoise: both ends draw the same dither from a common seed and step, never sending it."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import kstest

from dcomm.channels import SharedNoise

P_MIN = 1e-3


def test_shared_noise_deterministic_per_seed_and_step() -> None:
    a, b = SharedNoise(7), SharedNoise(7)
    shape = (1000, 7)
    x = a.draw(shape, step=3)
    assert x.dtype == torch.float32 and x.shape == shape
    assert torch.equal(x, a.draw(shape, step=3))
    assert torch.equal(x, b.draw(shape, step=3))
    assert not torch.equal(x, a.draw(shape, step=4))
    assert not torch.equal(x, SharedNoise(8).draw(shape, step=3))
    assert not torch.equal(a.draw(shape, 0), SharedNoise(0).draw(shape, 0))
    # next() is draw() at the running step, and draw() does not move the step
    assert a.step == 0
    assert torch.equal(a.next(shape), b.draw(shape, 0))
    assert torch.equal(a.next(shape), b.draw(shape, 1))
    assert a.step == 2 and b.step == 0


def test_shared_noise_range_and_distribution() -> None:
    x = torch.cat([SharedNoise(s).draw((50_000,), step=s) for s in range(4)])
    assert float(x.min()) >= -0.5 and float(x.max()) < 0.5
    assert float(kstest((x.double() + 0.5).numpy(), "uniform").pvalue) > P_MIN


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**62), step=st.integers(0, 2**40))
def test_shared_noise_any_seed_step(seed: int, step: int) -> None:
    x = SharedNoise(seed).draw((256,), step)
    assert torch.equal(x, SharedNoise(seed).draw((256,), step))
    assert float(x.min()) >= -0.5 and float(x.max()) < 0.5


def test_shared_noise_rejects_bad_seed() -> None:
    for bad in (-1, 1.5, "7"):
        with pytest.raises(ValueError):
            SharedNoise(bad)  # type: ignore[arg-type]
