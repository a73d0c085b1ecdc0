"""The shared RL update (``dcomm.rl.onpolicy``): the message-entropy bonus that makes RCL a fair baseline,
its config rules, and that at 0 it leaves the effective config as it was."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict

from dcomm.channels import CHANNELS, BernoulliChannel, DiscreteChannel
from dcomm.config import ConfigError, effective_config
from dcomm.tasks.gridnav.agents import make_agents
from dcomm.rl.onpolicy import passes, annealed_lr, make_loss, message_entropy
from dcomm.runner import config_dicts
from dcomm.tasks.gridnav import GridNavTask

from grid_configs import SIZE, model_cfg


def test_message_entropy_is_the_sum_of_the_bits_binary_entropies():
    u = torch.tensor([[0.0, 2.0, -1.0]])
    p = torch.sigmoid(u)
    want = -(p * p.log() + (1 - p) * (1 - p).log()).sum(-1)
    torch.testing.assert_close(message_entropy(BernoulliChannel(3), u), want)
    assert message_entropy(BernoulliChannel(1), torch.zeros(1, 1)).item() == pytest.approx(math.log(2))


def test_message_entropy_of_the_dithered_channel_is_that_of_its_two_neighbouring_levels():
    ch = DiscreteChannel(5)
    z = torch.tensor([[0.375]])  # half way from level 1 to level 2: k is 1 or 2, each with p 1/2
    assert message_entropy(ch, ch.unit_to_input(z)).item() == pytest.approx(math.log(2), abs=1e-5)
    assert message_entropy(ch, ch.unit_to_input(torch.tensor([[0.25]]))).item() == pytest.approx(0.0, abs=1e-5)


def test_the_bonus_pushes_rcl_bits_toward_coin_flips(compose):
    """A few updates with a strong bonus: the bits' probabilities move toward 1/2; without it they don't."""
    objs = compose("task=gridnav", "channel=bernoulli", "channel.bits=6", "env.size=4", "env.num_envs=16",
                   "env.max_steps=8", "train.steps_per_update=4", "train.lr=0.01", "arm=rcl_fair")
    spread = {}
    for coeff in (0.0, 5.0):
        torch.manual_seed(0)
        objs["train"].msg_entropy_coeff = coeff
        task = GridNavTask(objs, seed=0)
        with torch.no_grad():  # start far from 1/2
            task.comm.sender.bias.fill_(3.0)
        for _ in range(5):
            task.train_iteration()
        td = task.env.reset()
        task.comm(td)
        spread[coeff] = float((torch.sigmoid(task.comm.last_sender_input.detach()) - 0.5).abs().mean())
    assert spread[5.0] < spread[0.0] - 0.05, spread


def test_a_bonus_without_symbols_is_one_line(compose):
    for task in ("gridnav", "vmas"):
        with pytest.raises(ConfigError, match="train.msg_entropy_coeff needs a channel that sends symbols") as info:
            compose(f"task={task}", "channel=real", "train.msg_entropy_coeff=0.1")
        assert "\n" not in str(info.value)


def test_at_zero_the_bonus_is_not_part_of_the_effective_config(compose):
    plain = effective_config(config_dicts(compose("task=gridnav")))
    assert "msg_entropy_coeff" not in plain["train"]
    fair = effective_config(config_dicts(compose("task=gridnav", "arm=rcl_fair")))
    assert "msg_entropy_coeff" not in fair["train"]  # the arm leaves the bonus off
    assert (fair["model"]["receiver_gain"], fair["model"]["receiver_offset"]) == (2.0, 0.5)
    bonus = effective_config(config_dicts(compose("task=gridnav", "arm=rcl_fair", "train.msg_entropy_coeff=0.01")))
    assert bonus["train"]["msg_entropy_coeff"] == 0.01


def test_make_loss_builds_a2c_or_ppo_with_the_agents_keys():
    actor, comm, critic = make_agents(SIZE, CHANNELS.build(CHANNELS["discrete"].config()), model_cfg())

    class Train:
        algo, entropy_coeff, critic_coeff, clip_epsilon, gamma, lmbda, lr = "ppo", 0.01, 1.0, 0.2, 0.9, 0.9, 1e-3

    loss, gae, opt = make_loss(Train, actor, critic)
    assert type(loss).__name__ == "ClipPPOLoss" and loss.tensor_keys.reward == ("agents", "reward")
    assert gae.tensor_keys.value == ("agents", "state_value")
    assert sum(p.numel() for g in opt.param_groups for p in g["params"]) == sum(p.numel() for p in loss.parameters())


def test_an_annealed_update_at_half_way_is_the_constant_update_at_half_the_rate(compose):
    """Adam's step is proportional to its rate: annealing from 0.01, an update half way through the budget
    moves every parameter exactly as a constant rate of 0.005 does."""
    base = ("task=gridnav", "channel=discrete", "env.size=4", "env.num_envs=16", "env.max_steps=8",
            "train.steps_per_update=4", "train.env_steps=1024")
    params = {}
    for name, extra in (("annealed", ("train.lr=0.01", "train.lr_anneal=true")), ("half", ("train.lr=0.005",))):
        objs = compose(*base, *extra)
        torch.manual_seed(0)
        task = GridNavTask(objs, seed=0)
        task.loop["steps"] = 512
        task.train_iteration()
        params[name] = [p.detach().clone() for p in task.loss_module.parameters()]
        assert task.opt.param_groups[0]["lr"] == 0.005
    assert all(torch.equal(a, b) for a, b in zip(params["annealed"], params["half"]))
    objs = compose(*base, "train.lr=0.01", "train.lr_anneal=true")
    assert [annealed_lr(objs["train"], t) for t in (0, 256, 1024, 2048)] == [0.01, 0.0075, 0.0, 0.0]


def test_a_constant_rate_and_whole_batch_steps_are_not_part_of_the_effective_config(compose):
    plain = effective_config(config_dicts(compose("task=vmas", "train.lr_anneal=false")))["train"]
    assert "lr_anneal" not in plain and "minibatch_size" not in plain
    tuned = effective_config(config_dicts(compose("task=vmas", "train.lr_anneal=true", "train.minibatch_size=512")))
    assert tuned["train"]["lr_anneal"] is True and tuned["train"]["minibatch_size"] == 512


def test_minibatch_passes_visit_every_env_step_once_per_epoch():
    batch = TensorDict({"i": torch.arange(24).reshape(4, 6), "agents": TensorDict(
        {"x": torch.arange(48.0).reshape(4, 6, 2)}, batch_size=(4, 6, 2))}, batch_size=(4, 6))
    torch.manual_seed(0)
    parts = list(passes(batch, epochs=3, size=5))
    assert [p.shape[0] for p in parts] == [5, 5, 5, 5, 4] * 3
    for epoch in range(3):
        seen = torch.cat([p["i"] for p in parts[5 * epoch:5 * epoch + 5]])
        assert sorted(seen.tolist()) == list(range(24))
        assert all(torch.equal(p["agents", "x"][:, 0], 2.0 * p["i"]) for p in parts)  # rows stay whole
    assert [p["i"].tolist() for p in parts[:5]] != [p["i"].tolist() for p in parts[5:10]]  # reshuffled
    assert list(passes(batch, epochs=2, size=0)) == [batch, batch]


def _ppo_update(compose, *extra):
    """The gradients of each optimizer step of one PPO update of a small grid task."""
    objs = compose("task=gridnav", "channel=discrete", "env.size=4", "env.num_envs=16", "env.max_steps=8",
                   "train.steps_per_update=4", "train.algo=ppo", "train.ppo_epochs=1", *extra)
    torch.manual_seed(0)
    task = GridNavTask(objs, seed=0)
    grads = []
    params = list(task.loss_module.parameters())
    task.opt.register_step_pre_hook(lambda *_: grads.append([p.grad.clone() for p in params if p.grad is not None]))
    task.train_iteration()
    return grads


def test_one_minibatch_of_the_whole_batch_is_the_full_batch_step_and_smaller_ones_step_more(compose):
    """The loss of the shuffled batch is the loss of the batch: the same gradients (to rounding);
    minibatches of a quarter take 4 steps a pass."""
    (full,) = _ppo_update(compose)
    (whole,) = _ppo_update(compose, "train.minibatch_size=64")  # 16 envs x 4 steps, shuffled
    assert len(full) == len(whole) and all(torch.allclose(a, b, rtol=1e-4, atol=1e-7) for a, b in zip(full, whole))
    quarter = _ppo_update(compose, "train.minibatch_size=16", "train.ppo_epochs=2")
    assert len(quarter) == 8
    assert not all(torch.allclose(a, b, rtol=1e-2, atol=1e-5) for a, b in zip(full, quarter[0]))
