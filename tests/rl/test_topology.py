"""Who hears whom in a team of N agents (``dcomm.rl.topology``): the neighbour sets of every topology, the
k nearest by position, routing, and one-line errors."""

from __future__ import annotations

import pytest
import torch

from dcomm.channels import CHANNELS
from dcomm.rl.comm import Communication
from dcomm.rl.keys import group_keys
from dcomm.rl.topology import Nearest, Topology
from tensordict import TensorDict

K = group_keys("agents")


@pytest.mark.parametrize("agents", [2, 3, 4, 8, 16])
def test_every_fixed_topology_names_each_receivers_neighbours(agents):
    ring = Topology.build("ring", agents).senders.tolist()
    assert ring == ([[1], [0]] if agents == 2 else [[(i - 1) % agents, (i + 1) % agents] for i in range(agents)])
    every = Topology.build("all", agents).senders.tolist()
    assert every == [[j for j in range(agents) if j != i] for i in range(agents)]
    edges = [[i, (i + 1) % agents] for i in range(agents)]  # a directed ring as explicit edges
    assert Topology.build("graph", agents, edges).senders.tolist() == [[(i - 1) % agents] for i in range(agents)]
    for topology in (Topology.build("ring", agents), Topology.build("all", agents)):
        assert topology.heard().all() and not topology.dynamic


def test_the_k_nearest_are_the_closest_others_nearest_first():
    pos = torch.tensor([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [0.0, 0.5], [10.0, 10.0]])  # (A, 2)
    senders = Topology.build("knearest", 5, k=2).senders_at(pos)
    assert senders.tolist() == [[3, 1], [0, 3], [1, 0], [0, 1], [2, 1]]
    batch = torch.stack((pos, pos.flip(0)))  # (2, A, 2): per env its own neighbours
    got = Nearest(5, 2).senders_at(batch)
    assert got[0].tolist() == senders.tolist() and got[1].tolist() == (4 - senders.flip(0)).tolist()


def test_k_nearest_routes_each_receivers_neighbours_messages_and_needs_positions():
    value = torch.arange(5 * 3, dtype=torch.float32).view(1, 5, 3)  # (env, agents, n)
    pos = torch.tensor([[[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [0.0, 0.5], [10.0, 10.0]]])
    out = Nearest(5, 2).route(value, pos)
    assert out.shape == (1, 5, 6)
    assert torch.equal(out[0, 0], torch.cat((value[0, 3], value[0, 1])))
    assert torch.equal(out[0, 4], torch.cat((value[0, 2], value[0, 1])))
    with pytest.raises(ValueError, match="needs the agents' positions"):
        Nearest(5, 2).route(value)


def test_the_component_reads_positions_for_k_nearest():
    channel = CHANNELS.build(CHANNELS["real"].config())
    comm = Communication(channel, 3, Nearest(4, 1))
    assert K["position"] in comm.in_keys
    a = torch.randn(6, 4, comm.sender_width)
    pos = torch.randn(6, 4, 2)
    td = comm(TensorDict({K["message"]: a, K["position"]: pos}, [6]))
    nearest = Nearest(4, 1).senders_at(pos)[..., 0]  # (6, 4)
    sent = comm.codec.decode(channel(comm.codec.encode(a)[0]).value)
    assert torch.equal(td[K["received"]], sent.gather(1, nearest.unsqueeze(-1).expand(-1, -1, 3)))


@pytest.mark.parametrize("make, message", [
    (lambda: Topology.build("ring", 1), "ring needs >= 2 agents"),
    (lambda: Topology.build("knearest", 4), "needs model.k, an integer in 1..3"),
    (lambda: Topology.build("knearest", 4, k=4), "needs model.k, an integer in 1..3"),
    (lambda: Nearest(4, 2).senders, "no fixed senders"),
    (lambda: Topology.build("star", 4), "one of pairs, all, ring, knearest, graph"),
])
def test_a_bad_topology_is_one_line(make, message):
    with pytest.raises(ValueError, match=message) as info:
        make()
    assert "\n" not in str(info.value)
