"""Communicating agents on the grid task (``dcomm.tasks.gridnav.agents``): where gradients go, the codec between
the heads and the channel, exact replay of the channel noise, RCL's message log-probability.
(One TorchRL update end to end and the learning test are in tests/tasks/test_gridnav.py.)"""

from __future__ import annotations


import pytest
import torch

from dcomm.channels import BernoulliChannel, DiscreteChannel, GumbelChannel, NoneChannel, RealChannel
from dcomm.channels.noise import SharedNoise
from dcomm.tasks.gridnav.env import GridNavEnv
from dcomm.tasks.gridnav.agents import make_agents, message_length
from dcomm.rl.keys import LOGITS, MSG_BITS, MSG_LOG_PROB, MSG_NOISE, OBS
from dcomm.rl.policy import FreshNoise

from grid_configs import SIZE, env_cfg, model_cfg

CHANNELS = {
    "real": RealChannel,
    "discrete": lambda: DiscreteChannel(16),
    "bernoulli": lambda: BernoulliChannel(12),
    "gumbel": lambda: GumbelChannel(4),
    "none": NoneChannel,
}




def observations(n: int = 16, seed: int = 0):
    return GridNavEnv.from_config(env_cfg(num_envs=n), seed=seed).reset()


@pytest.mark.parametrize("name", list(CHANNELS))
def test_gradient_crosses_the_channel_only_when_differentiable(name):
    """d(receiver's action logits)/d(sender head) is nonzero exactly for real, discrete, gumbel.

    Robot 0's action logits depend on robot 1's message; with robot 1's own path cut (its
    features detached in the action head are not enough, so we look at a cross term), the
    gradient of robot 0's logits w.r.t. the sender head can only come through the channel.
    """
    torch.manual_seed(0)
    actor, comm, _ = make_agents(SIZE, CHANNELS[name](), model_cfg())
    td = observations()
    comm(td)
    # robot 0's logits: its own message never reaches its own action head, so any gradient on
    # the sender head comes through robot 1's message, i.e. through the channel
    comm.zero_grad()
    td[LOGITS][:, 0].pow(2).sum().backward(retain_graph=True)
    grad = comm.sender.weight.grad
    crossed = grad is not None and bool(grad.abs().sum() > 0)
    assert crossed == (name in ("real", "discrete", "gumbel")), (name, grad)
    # the encoder always gets gradient from the robot's own features
    assert comm.encoder[0][0].weight.grad.abs().sum() > 0


@pytest.mark.parametrize("name", ["real", "discrete", "bernoulli", "gumbel"])
def test_goal_sender_ignores_the_senders_own_cell(name):
    """message_from=goal: moving a robot leaves its sender output unchanged (it still changes its
    own action logits), a different goal changes it, and the receiver's loss trains the goal
    encoder (through the channel, or through the message log-probability for RCL)."""
    torch.manual_seed(0)
    _, comm, _ = make_agents(SIZE, CHANNELS[name](), model_cfg(message_from="goal"))
    env = GridNavEnv.from_config(env_cfg(num_envs=3), seed=0)
    goal = torch.tensor([[4, 4], [1, 3]])
    tds, u = [], []
    for r in range(3):  # robot 0 at rows 0, 1, 2; the goals stay
        tds.append(comm(env.set_state(torch.tensor([[r, 0], [2, 2]]), goal)))
        u.append(comm.last_sender_input.detach())
    assert torch.equal(u[0][:, 0], u[1][:, 0]) and torch.equal(u[0][:, 0], u[2][:, 0])  # robot 0 moved
    assert not torch.equal(tds[0][LOGITS][:, 0], tds[1][LOGITS][:, 0])  # ... and acts differently
    other = comm(env.set_state(torch.tensor([[0, 0], [2, 2]]), torch.tensor([[4, 4], [3, 1]])))
    assert not torch.equal(comm.last_sender_input[:, 0].detach(), u[0][:, 0])  # robot 0 sees goal 1
    comm.zero_grad()
    if name == "bernoulli":  # no gradient crosses the channel: the sender learns from its log-probability
        other[MSG_LOG_PROB].sum().backward()
    else:  # robot 0's action depends on robot 1's message
        other[LOGITS][:, 0].pow(2).sum().backward()
    assert comm.goal_encoder[0][0].weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="model.message_from must be one of observation, goal"):
        model_cfg(message_from="cell")


def test_rcl_trains_the_sender_through_the_message_log_prob():
    torch.manual_seed(0)
    actor, comm, _ = make_agents(SIZE, BernoulliChannel(12), model_cfg())
    td = observations()
    comm(td)
    assert td[MSG_LOG_PROB].shape == (16, 2) and bool((td[MSG_LOG_PROB] < 0).all())
    td[MSG_LOG_PROB].sum().backward()
    assert comm.sender.weight.grad.abs().sum() > 0
    # ... and the actor's distribution adds it to the action log-probability
    td2 = observations()
    dist = actor.get_dist(td2)
    action = torch.zeros(16, 2, dtype=torch.int64)
    plain = torch.distributions.Categorical(logits=td2[LOGITS]).log_prob(action)
    torch.testing.assert_close(dist.log_prob(action), plain + td2[MSG_LOG_PROB])


@pytest.mark.parametrize("name", ["discrete", "bernoulli", "gumbel"])
def test_stored_noise_reproduces_the_message_exactly(name):
    torch.manual_seed(0)
    actor, comm, _ = make_agents(SIZE, CHANNELS[name](), model_cfg())
    td = observations()
    with torch.no_grad():
        comm(td)
    t = comm.channel(comm.last_sender_input, eps=td[MSG_NOISE])
    replay = td.select(OBS, MSG_NOISE).clone()
    with torch.no_grad():
        comm(replay)
    assert torch.equal(replay[LOGITS], td[LOGITS])
    assert torch.equal(replay[MSG_LOG_PROB], td[MSG_LOG_PROB])
    assert torch.equal(replay[MSG_NOISE], td[MSG_NOISE])
    # a fresh draw (what the collector does through FreshNoise) gives a different message
    fresh = FreshNoise(actor)(td.select(OBS, MSG_NOISE).clone())
    assert not torch.equal(fresh[MSG_NOISE], td[MSG_NOISE])
    assert t.value.shape[-1] == comm.n


def test_discrete_replay_is_exact_zhat_with_shared_noise():
    """The stored dither gives bit-identical zhat, also for a channel with a SharedNoise stream."""
    ch = DiscreteChannel(16, noise=SharedNoise(3))
    torch.manual_seed(0)
    _, comm, _ = make_agents(SIZE, ch, model_cfg())
    td = observations()
    with torch.no_grad():
        comm(td)
        u = comm.last_sender_input
        first = ch(u, eps=td[MSG_NOISE])
        again = ch(u, eps=td[MSG_NOISE].clone())
    assert torch.equal(first.value, again.value)
    assert torch.equal(first.symbols, again.symbols)
    assert torch.equal(first.value, ch.decode(first.symbols, td[MSG_NOISE]))


@pytest.mark.parametrize("name", list(CHANNELS))
def test_sender_width_and_message_length_follow_the_channel(name):
    """The sender head emits channel.input_size(n) raw outputs (gumbel: M logits per element); RCL
    imposes its own length (channel.bits) over model.message_size."""
    ch = CHANNELS[name]()
    _, comm, _ = make_agents(SIZE, ch, model_cfg())
    n = 12 if name == "bernoulli" else 6
    assert comm.n == message_length(ch, model_cfg()) == n
    assert comm.sender.out_features == comm.codec.sender_width(n) == ch.input_size(n)
    assert comm.codec.logits == "raw" and comm.action_head[0].in_features == 32 + n
    td = comm(observations())
    assert td[MSG_BITS].shape == (16, 2)
    assert comm.last_sender_input.shape == (16, 2, ch.input_size(n))
    assert (comm.last_symbols is None) == (ch.alphabet_size is None)


@pytest.mark.parametrize("offset", [0.5, 0.25, 0.0])
def test_receiver_reads_the_other_robots_message_through_the_codec(offset):
    """The action head of robot i reads receiver_gain * (m_{1-i} - receiver_offset) for a bounded
    channel (model.receiver_offset, new), and the sender's u is sigmoid(sender_gain * head)."""
    torch.manual_seed(0)
    ch = DiscreteChannel(16)
    cfg = model_cfg(receiver_offset=offset, sender_gain=2.0, receiver_gain=4.0)
    _, comm, _ = make_agents(SIZE, ch, cfg)
    assert (comm.codec.receiver_offset, comm.codec.receiver_gain, comm.codec.sender_gain) == (offset, 4.0, 2.0)
    seen = []
    comm.action_head.register_forward_hook(lambda mod, inp, out: seen.append(inp[0].detach()))
    with torch.no_grad():
        td = comm(observations())
        h = comm.encoder(td[OBS].reshape(-1, 2, SIZE, SIZE)).view(16, 2, -1)
        assert torch.equal(comm.last_sender_input, torch.sigmoid(2.0 * comm.sender(h)))
        value = ch(comm.last_sender_input, eps=td[MSG_NOISE]).value
    received = seen[0][..., 32:]
    torch.testing.assert_close(received, (4.0 * (value - offset)).flip(-2), rtol=0, atol=0)
    torch.testing.assert_close(seen[0][..., :32], h, rtol=0, atol=0)


def test_real_channel_message_is_read_as_is():
    torch.manual_seed(0)
    _, comm, _ = make_agents(SIZE, RealChannel(), model_cfg(receiver_offset=0.5, receiver_gain=4.0))
    seen = []
    comm.action_head.register_forward_hook(lambda mod, inp, out: seen.append(inp[0].detach()))
    with torch.no_grad():
        comm(observations())
    torch.testing.assert_close(seen[0][..., 32:], comm.last_sender_input.flip(-2), rtol=0, atol=0)


@pytest.mark.parametrize("bad, message", [
    (dict(receiver_offset=float("nan")), "model.receiver_offset must be a finite float, got nan"),
    (dict(receiver_gain=0.0), "model.receiver_gain must be a finite float > 0, got 0.0"),
    (dict(message_size=0), "model.message_size must be an integer >= 1, got 0"),
    (dict(hidden=True), "model.hidden must be an integer >= 1, got True"),
])
def test_model_config_ranges(bad, message):
    with pytest.raises(ValueError) as exc:
        model_cfg(**bad)
    assert str(exc.value) == message
    assert model_cfg().receiver_offset == 0.5  # the default when the YAML leaves it out
