"""Receivers of any number of messages (``dcomm.rl.receivers``): slots keep today's layout; the mean and
attention pools are invariant to the senders' order, ignore the slots that hold none, and read zeros where
nobody is heard."""

from __future__ import annotations

import pytest
import torch

from dcomm.rl.receivers import Slots, build_receiver
from dcomm.rl.topology import Topology

N, F = 4, 8  # message elements, receiver features


def inputs(agents: int, k: int, batch: int = 5, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(batch, agents, F, generator=g), torch.randn(batch, agents, k * N, generator=g)


def permute_slots(received: torch.Tensor, order: torch.Tensor, k: int) -> torch.Tensor:
    return received.unflatten(-1, (k, N))[..., order, :].flatten(-2)


@pytest.mark.parametrize("kind", ["mean", "attention"])
@pytest.mark.parametrize("share", [True, False])
def test_a_pool_is_invariant_to_the_order_of_the_senders(kind, share):
    torch.manual_seed(0)
    agents, k = 6, 5
    pool = build_receiver(kind, N, k, F, agents, share)
    h, received = inputs(agents, k)
    heard = torch.ones(agents, k, dtype=torch.bool)
    out = pool(h, received, heard)
    assert out.shape == (5, agents, pool.width) and pool.width == (N if kind == "mean" else F)
    for seed in range(3):
        order = torch.randperm(k, generator=torch.Generator().manual_seed(seed))
        torch.testing.assert_close(pool(h, permute_slots(received, order, k), heard), out)


@pytest.mark.parametrize("kind", ["mean", "attention"])
def test_a_pool_ignores_empty_slots_and_reads_zeros_from_nobody(kind):
    """A graph where agent 0 hears nobody, agent 1 hears 0 and 2, agent 2 hears 1 (one empty slot): whatever
    an empty slot holds changes nothing, and agent 0 reads zeros."""
    torch.manual_seed(0)
    topology = Topology.graph(3, [[0, 1], [2, 1], [1, 2]])
    heard = topology.heard()
    assert heard.tolist() == [[False, False], [True, True], [True, False]]
    pool = build_receiver(kind, N, 2, F, 3, True)
    h, received = inputs(3, 2)
    junk = received.clone().unflatten(-1, (2, N))
    junk[:, 0] = 7.0
    junk[:, 2, 1] = -3.0
    junk = junk.flatten(-2)
    torch.testing.assert_close(pool(h, junk, heard), pool(h, received, heard))
    assert torch.equal(pool(h, received, heard)[:, 0], torch.zeros(5, pool.width))
    if kind == "mean":  # agent 2 hears only agent 1: the mean is its message
        torch.testing.assert_close(pool(h, received, heard)[:, 2], received[:, 2, :N])


def test_one_pool_reads_any_team_size():
    """The width of a pool does not depend on how many it hears: one set of weights reads 3 or 15 senders."""
    torch.manual_seed(0)
    small = build_receiver("attention", N, 3, F, 4, True)
    big = build_receiver("attention", N, 15, F, 16, True)
    big.load_state_dict(small.state_dict())
    h, received = inputs(4, 3)
    wide = torch.cat((received, torch.zeros(5, 4, 12 * N)), -1).repeat(1, 4, 1)  # 16 agents, 12 empty slots
    heard = torch.zeros(16, 15, dtype=torch.bool)
    heard[:, :3] = True
    torch.testing.assert_close(big(h.repeat(1, 4, 1), wide, heard)[:, :4], small(h, received, torch.ones(4, 3).bool()))


def test_slots_are_the_routed_messages_as_they_are():
    h, received = inputs(3, 2)
    assert torch.equal(Slots(N, 2)(h, received, torch.ones(3, 2).bool()), received)
    with pytest.raises(ValueError, match="model.receiver must be one of slots, mean, attention"):
        build_receiver("max", N, 2, F, 3, True)
