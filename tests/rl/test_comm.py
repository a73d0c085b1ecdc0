"""The communication component (``dcomm.rl.comm``), on every registered channel: routing by topology,
exact replay of the stored noise inside a second forward, the rollout keys, and where gradients go."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from dcomm.channels import CHANNELS
from dcomm.channels.transceiver import Transceiver
from dcomm.link.faults import FaultConfig
from dcomm.link.frames import pack_many
from dcomm.rl.comm import Communication, Topology
from dcomm.rl.keys import group_keys

N = 5
K = group_keys("agents")


def channel(name: str):
    return CHANNELS.build(CHANNELS[name].config())


def message(comm: Communication, batch: int = 32, agents: int = 2, seed: int = 0) -> TensorDict:
    a = torch.randn(batch, agents, comm.sender_width, generator=torch.Generator().manual_seed(seed))
    return TensorDict({K["message"]: a.requires_grad_()}, [batch])


# -- topologies -----------------------------------------------------------------------------------------
def test_topologies_name_the_senders_each_receiver_hears():
    assert Topology.pairs(4).senders.tolist() == [[1], [0], [3], [2]]
    assert Topology.all(3).senders.tolist() == [[1, 2], [0, 2], [0, 1]]
    assert Topology.graph(3, [[0, 1], [2, 1], [1, 2]]).senders.tolist() == [[-1, -1], [0, 2], [1, -1]]
    assert Topology.build("all", 2).senders.tolist() == Topology.build("pairs", 2).senders.tolist() == [[1], [0]]


@pytest.mark.parametrize("make, message", [
    (lambda: Topology.pairs(3), "even number of agents"),
    (lambda: Topology.all(1), ">= 2 agents"),
    (lambda: Topology.graph(2, [[0, 0]]), "cannot hear itself"),
    (lambda: Topology.graph(2, [[0, 1], [0, 1]]), "listed twice"),
    (lambda: Topology.graph(2, [[0, 2]]), "pairs of agents 0..1"),
    (lambda: Topology.graph(2, []), "no edges"),
    (lambda: Topology.build("star", 2), "one of pairs, all, ring, knearest, graph"),
])
def test_a_bad_topology_is_a_one_line_value_error(make, message):
    with pytest.raises(ValueError, match=message) as info:
        make()
    assert "\n" not in str(info.value)


def test_route_concatenates_each_receivers_senders_and_zeros_a_missing_one():
    value = torch.arange(2 * 3 * 2, dtype=torch.float32).view(2, 3, 2)  # (batch, agents, n)
    out = Topology.graph(3, [[0, 1], [2, 1], [1, 2]]).route(value)
    assert out.shape == (2, 3, 4)
    assert torch.equal(out[:, 1], torch.cat((value[:, 0], value[:, 2]), -1))
    assert torch.equal(out[:, 2], torch.cat((value[:, 1], torch.zeros(2, 2)), -1))
    assert torch.equal(out[:, 0], torch.zeros(2, 4))


# -- the component on every channel ---------------------------------------------------------------------
@pytest.mark.parametrize("name", CHANNELS.names())
def test_receivers_read_the_decoded_messages_of_their_senders(name):
    ch = channel(name)
    comm = Communication(ch, N, Topology.all(3), codec=Transceiver(ch, receiver_gain=2.0, receiver_offset=0.5))
    td = comm(message(comm, agents=3))
    u = comm.last_sender_input
    assert torch.equal(u, comm.codec.encode(td[K["message"]])[0])
    t = ch(u, eps=td.get(K["msg_noise"], None))
    value = comm.codec.decode(t.value)
    received = td[K["received"]]
    assert received.shape == (32, 3, 2 * comm.n) and comm.received_width == 2 * comm.n
    assert torch.equal(received[:, 0], torch.cat((value[:, 1], value[:, 2]), -1))
    assert torch.equal(received[:, 2], torch.cat((value[:, 0], value[:, 1]), -1))
    assert torch.equal(td[K["msg_bits"]], ch.payload_bits(t).sum(-1))
    assert set(comm.out_keys) <= set(td.keys(True, True))
    if ch.alphabet_size is not None:
        assert torch.equal(td[K["msg_symbols"]], t.symbols) and td[K["msg_symbols"]].dtype == torch.int64
    else:
        assert K["msg_symbols"] not in td.keys(True, True)


@pytest.mark.parametrize("name", CHANNELS.names())
def test_the_stored_noise_replays_the_same_reconstruction(name):
    """What a TorchRL loss does: run the actor again on the rollout, which holds msg_noise."""
    ch = channel(name)
    comm = Communication(ch, N, Topology.pairs(2))
    torch.manual_seed(1)
    first = comm(message(comm))
    again = comm(first.exclude(K["received"], K["msg_log_prob"], K["msg_bits"], K["msg_symbols"]).clone())
    for key in (K["received"], K["msg_log_prob"], K["msg_bits"]):
        assert torch.equal(again[key], first[key]), key
    fresh = comm(first.select(K["message"]).clone())  # no stored noise: a new draw
    if comm.replays_noise and name != "none":
        assert not torch.equal(fresh[K["msg_noise"]], first[K["msg_noise"]])


@pytest.mark.parametrize("name", CHANNELS.names())
def test_a_receiver_hears_its_partner_only_and_gradients_cross_when_the_channel_allows(name):
    ch = channel(name)
    comm = Communication(ch, N, Topology.pairs(2))
    td = comm(message(comm))
    a = td[K["message"]]
    heard = td[K["received"]][:, 1].sum()
    grad = torch.autograd.grad(heard, a, allow_unused=True, retain_graph=True)[0] if heard.requires_grad else None
    grad = torch.zeros_like(a) if grad is None else grad
    assert not grad[:, 1].any()  # agent 1 never reads its own message
    assert bool(grad[:, 0].abs().sum() > 0) == (ch.differentiable and name != "none")
    log_prob = td[K["msg_log_prob"]]
    if name == "none":  # nothing is sent, nothing to learn
        assert not log_prob.requires_grad and not log_prob.any()
    elif not ch.differentiable:  # trained by policy gradient: the log-probability carries the gradient
        assert torch.autograd.grad(log_prob.sum(), a)[0].abs().sum() > 0


def test_a_channel_that_imposes_its_length_sets_the_message_length():
    ch = CHANNELS.build(CHANNELS["bernoulli"].config())
    comm = Communication(ch, 3, Topology.pairs(2))
    assert comm.n == ch.fixed_length != 3
    assert comm.sender_width == comm.codec.sender_width(ch.fixed_length)


# -- faults in training ---------------------------------------------------------------------------------
def _faulty(name: str, faults: FaultConfig, topology: Topology = Topology.pairs(2)) -> Communication:
    return Communication(channel(name), N, topology, faults=faults)


@pytest.mark.parametrize("name", ["discrete", "real", "bernoulli"])
def test_erased_messages_read_as_zeros_and_carry_no_gradient(name):
    comm = _faulty(name, FaultConfig(erase=0.5))
    td = comm(message(comm, batch=400))
    intact, received = td[K["msg_intact"]], td[K["received"]]
    assert intact.shape == (400, 2, 1) and 0.4 < intact.float().mean() < 0.6
    assert (received[~intact[..., 0]] == 0).all()
    if comm.channel.differentiable:
        received.sum().backward()
        grad = td[K["message"]].grad  # sender s is heard by receiver 1 - s only
        lost = ~intact[..., 0].flip(-1)
        assert (grad[lost] == 0).all() and (grad[~lost].abs().sum(-1) > 0).all()
    # the loss replays the same draw: the stored msg_intact and msg_noise give the same values
    again = comm(TensorDict({k: td[k].detach() for k in comm.in_keys if k in td.keys(True)}, [400]))
    assert torch.equal(again[K["received"]], received.detach())


@pytest.mark.parametrize("name", ["discrete", "real"])
def test_a_frame_survives_bit_flips_with_the_probability_of_its_length(name):
    p = 0.01
    comm = _faulty(name, FaultConfig(flip=p))
    torch.manual_seed(1)
    td = comm(message(comm, batch=3000, seed=2))
    frames = pack_many(comm.channel, 0, (td[K["msg_symbols"]] if comm.sends_symbols
                                         else comm.codec.encode(td[K["message"]])[0]).detach().reshape(-1, N))
    expected = sum((1 - p) ** (8 * len(f)) for f in frames)  # agent-major order does not matter for a sum
    got = int(td[K["msg_intact"]].sum())
    assert abs(got - expected) < 5 * expected ** 0.5 + 1, (got, expected)


def test_faults_in_training_are_config_checked(compose_cfg):
    from dcomm.config import ConfigError, to_objects

    with pytest.raises(ConfigError, match=r"^faults.delay applies at execution only"):
        to_objects(compose_cfg("task=gridnav", "faults=bsc", "faults.delay=1"))
    with pytest.raises(ConfigError, match=r"^faults.delay applies to the RL tasks at execution only"):
        to_objects(compose_cfg("faults=freed", "faults.delay=1"))
    for task in ("gridnav", "vmas"):
        with pytest.raises(ConfigError, match=r"^faults.hold applies at execution only"):
            to_objects(compose_cfg(f"task={task}", "faults=bsc", "faults.hold=true"))
    with pytest.raises(ConfigError, match=r"^faults.hold applies to the RL tasks at execution only"):
        to_objects(compose_cfg("faults=bsc", "faults.hold=true"))
    assert to_objects(compose_cfg("task=gridnav", "faults=freed"))["faults"].p01 == 0.10
