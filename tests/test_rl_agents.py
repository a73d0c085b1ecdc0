"""Communicating agents on the grid task: where gradients go, exact replay of the channel noise,
one TorchRL update end to end, and (slow) discrete messages beat no messages."""

from __future__ import annotations

import math

import pytest
import torch
from omegaconf import OmegaConf

from dcomm.channels import BernoulliChannel, DiscreteChannel, GumbelChannel, NoneChannel, RealChannel
from dcomm.channels.noise import SharedNoise
from dcomm.rl import GridNavConfig, GridNavEnv
from dcomm.rl.agents import LOGITS, MSG_LOG_PROB, MSG_NOISE, OBS, CommModelConfig, FreshNoise, make_agents
from dcomm.tasks.gridnav import A2CTrainConfig, build, update

SIZE = 5
CHANNELS = {
    "real": RealChannel,
    "discrete": lambda: DiscreteChannel(16),
    "bernoulli": lambda: BernoulliChannel(12),
    "gumbel": lambda: GumbelChannel(4),
    "none": NoneChannel,
}


def model_cfg(**over) -> CommModelConfig:
    return CommModelConfig(**{"name": "ffcomm", "message_size": 6, "conv1": 4, "conv2": 8, "hidden": 32,
                              "critic_hidden": 32, "sender_gain": 1.0, "receiver_gain": 4.0, **over})


def env_cfg(**over) -> GridNavConfig:
    return GridNavConfig(**{"name": "gridnav", "size": SIZE, "agents": 2, "max_steps": 20, "num_envs": 16,
                            "w_progress": 1.0, "w_step": 0.1, "w_stay": 0.1, **over})


def observations(n: int = 16, seed: int = 0):
    return GridNavEnv(env_cfg(num_envs=n), seed=seed).reset()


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
    env = GridNavEnv(env_cfg(num_envs=3), seed=0)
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


def _objs(channel_cfg, algo: str = "a2c", lam: float = 0.0, **train_over):
    from dcomm.config import LengthLossConfig

    train = A2CTrainConfig(**{"name": "a2c", "algo": algo, "env_steps": 256, "steps_per_update": 4,
                              "gamma": 0.95, "lmbda": 0.95, "lr": 2e-3, "entropy_coeff": 0.01,
                              "critic_coeff": 1.0, "max_grad_norm": 0.0, "normalize_advantage": False,
                              "ppo_epochs": 2, "clip_epsilon": 0.2, "eval_every": 64, "threads": 0,
                              "checkpoint_every": 0, **train_over})
    return {"env": env_cfg(), "model": model_cfg(), "train": train, "channel": channel_cfg,
            "loss": LengthLossConfig("length", lam, 0, 0)}


@pytest.mark.parametrize("algo", ["a2c", "ppo"])
@pytest.mark.parametrize("chan", ["discrete", "bernoulli", "gumbel"])
def test_one_torchrl_update_changes_parameters(chan, algo):
    from torchrl.collectors import Collector

    from dcomm.channels import CHANNELS as REGISTRY

    cfg_cls = REGISTRY[chan][1]
    chan_cfg = {"discrete": lambda: cfg_cls("discrete", 8, "shared", "error", None),
                "bernoulli": lambda: cfg_cls("bernoulli", 12),
                "gumbel": lambda: cfg_cls("gumbel", 4, 1.0)}[chan]()
    objs = _objs(chan_cfg, algo=algo, lam=0.1)
    torch.manual_seed(0)
    env, channel, actor, comm, critic, loss, gae, opt = build(objs, seed=0)
    collector = Collector(env, FreshNoise(actor), frames_per_batch=16 * 4, total_frames=-1,
                          auto_register_policy_transforms=False)
    batch = next(iter(collector))
    collector.shutdown()
    assert batch.batch_size == (16, 4)
    assert MSG_NOISE in batch.keys(True)
    before = {k: v.clone() for k, v in loss.named_parameters()}
    out = update(batch, comm, loss, gae, opt, objs["train"], lam=0.1)
    assert all(math.isfinite(v) for v in out.values()), out
    changed = {k for k, v in loss.named_parameters() if not torch.equal(v, before[k])}
    sender = [k for k in before if "sender" in k]
    critic_keys = [k for k in before if "critic" in k]
    assert sender and set(sender) <= changed, (sender, changed)
    assert critic_keys and set(critic_keys) <= changed
    if chan != "bernoulli":
        assert out["penalty"] > 0


def test_cli_config_composes_for_gridnav():
    from hydra import compose, initialize_config_dir

    from dcomm.cli import CONF_DIR
    from dcomm.config import register_schemas, to_objects

    register_schemas()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["task=gridnav", "channel=discrete", "channel.levels=16"])
        objs = to_objects(cfg)
        assert objs["task"].name == "gridnav" and objs["model"].name == "ffcomm" and objs["train"].name == "a2c"
        assert objs["env"].num_envs == 256 and objs["channel"].levels == 16
        for arm, (name, n) in {"rcl40": ("bernoulli", 40), "m2_n2": ("discrete", 2), "real": ("real", 10),
                               "gumbel16": ("gumbel", 10), "none": ("none", 10)}.items():
            cfg = compose("config", overrides=[f"experiment=grid_channels", f"grid_arm={arm}"])
            objs = to_objects(cfg)
            assert objs["task"].name == "gridnav" and objs["channel"].name == name
            from dcomm.channels import build_channel
            from dcomm.rl.agents import message_length

            assert message_length(build_channel(objs["channel"]), objs["model"]) == n
        # the default run is still Cora
        cfg = compose("config")
        assert cfg.task.name == "cora" and "env" not in cfg
        assert OmegaConf.select(cfg, "model.name") == "gat"


def _learn(channel_cfg, env_steps: int, seed: int = 0) -> dict:
    """Train on a 5x5 grid and return the last evaluation row."""
    import tempfile
    from pathlib import Path

    from dcomm.tasks.gridnav import GridNavTaskConfig, run

    objs = _objs(channel_cfg, env_steps=env_steps, steps_per_update=8, eval_every=env_steps // 4)
    objs["env"] = env_cfg(num_envs=128, max_steps=50)
    objs["model"] = model_cfg(message_size=10, conv1=16, conv2=32, hidden=128, critic_hidden=128)
    objs["task"] = GridNavTaskConfig("gridnav", 1.2)
    with tempfile.TemporaryDirectory() as tmp:
        return run(objs, Path(tmp), seed)


@pytest.mark.slow
def test_discrete_messages_beat_no_messages():
    from dcomm.channels.discrete import DiscreteChannelConfig
    from dcomm.channels.real import NoneChannelConfig

    torch.set_num_threads(1)
    steps = 300_000
    disc = _learn(DiscreteChannelConfig("discrete", 16, "shared", "error", None), steps)
    none = _learn(NoneChannelConfig("none"), steps)
    summary = {k: (disc[k], none[k]) for k in ("eval_success_rate", "eval_len_over_oracle", "eval_mean_return")}
    assert disc["eval_success_rate"] > none["eval_success_rate"] + 0.3, summary
    assert disc["eval_len_over_oracle"] < none["eval_len_over_oracle"] - 2.0, summary
    assert disc["eval_mean_return"] > none["eval_mean_return"] + 3.0, summary


def test_evaluation_records_each_messages_predecessor():
    from torchrl.envs.utils import ExplorationType

    from dcomm.tasks.gridnav import evaluate, wire_bits

    torch.manual_seed(0)
    actor, comm, _ = make_agents(SIZE, DiscreteChannel(4, dither="none"), model_cfg())
    out = evaluate(GridNavEnv(env_cfg(num_envs=8, max_steps=6), seed=3), actor, ExplorationType.RANDOM, comm)
    sym, prev = out["symbols"], out["previous"]
    assert sym.shape == prev.shape and sym.shape[1] == 6
    first = (prev == -1).all(1)
    assert int(first.sum()) == 16 and bool(first[:16].all())  # one episode start per sender, at t = 0
    # at t = 1 every env is still running (6-step episodes, 5x5 grid: some start far from the goal
    # or not); the predecessors are the t = 0 messages of the same senders, in the same order
    n1 = min(16, len(sym) - 16)
    known = {tuple(r) for r in sym[:16].tolist()}
    assert all(tuple(r) in known for r in prev[16:16 + n1].tolist())
    bits = wire_bits(sym, sym, 4, prev, prev)
    assert bits["repeat_rate"] == float((sym == prev).all(1).float().mean())
    assert bits["wire_bits_per_message_memory"] > 0
