"""The grid task (``dcomm.tasks.gridnav``): one TorchRL update end to end, the task's iteration loop
and its target rule, evaluation episodes, wire bits of the messages, the composed config, and (slow)
discrete messages beat no messages."""

from __future__ import annotations

import math

import pytest
import torch
from omegaconf import OmegaConf
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType

import dcomm.tasks.gridnav.task as task_module
from dcomm.channels import CHANNELS, DiscreteChannel, build_channel
from dcomm.channels.discrete import DiscreteChannelConfig
from dcomm.channels.real import NoneChannelConfig, RealChannelConfig
from dcomm.bits.framed import encode_stream
from dcomm.config import ConfigError
from dcomm.bits.ans import HEADER_BITS as ENTROPY_HEADER_BITS
from dcomm.bits.huffman import HEADER_BITS, MessageCodebook
from dcomm.losses import LengthLossConfig
from dcomm.tasks.gridnav.env import GridNavEnv
from dcomm.tasks.gridnav.agents import make_agents, message_length
from dcomm.rl.keys import MSG_NOISE
from dcomm.rl.policy import FreshNoise
from dcomm.runner import run
from dcomm.tasks.gridnav import (FIELDS, A2CTrainConfig, GridNavTask, GridNavTaskConfig, build, entropy_bits, evaluate, update,
                                 vocabulary_bits, message_code_bits)

from grid_configs import SIZE, env_cfg, model_cfg


def _objs(channel_cfg, algo: str = "a2c", lam: float = 0.0, **train_over):
    train = A2CTrainConfig(**{"name": "a2c", "algo": algo, "env_steps": 256, "steps_per_update": 4,
                              "gamma": 0.95, "lmbda": 0.95, "lr": 2e-3, "entropy_coeff": 0.01,
                              "critic_coeff": 1.0, "max_grad_norm": 0.0, "normalize_advantage": False,
                              "ppo_epochs": 2, "clip_epsilon": 0.2, "eval_every": 64, "threads": 0,
                              "checkpoint_every": 0, **train_over})
    return {"env": env_cfg(), "model": model_cfg(), "train": train, "channel": channel_cfg,
            "loss": LengthLossConfig("length", lam, 0, 0), "task": GridNavTaskConfig("gridnav", 1.2)}


@pytest.mark.parametrize("algo", ["a2c", "ppo"])
@pytest.mark.parametrize("chan", ["discrete", "bernoulli", "gumbel"])
def test_one_torchrl_update_changes_parameters(chan, algo):
    cfg_cls = CHANNELS[chan].config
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


def test_config_composes_for_gridnav(compose, compose_cfg):
    objs = compose("task=gridnav", "channel=discrete", "channel.levels=16")
    assert objs["task"].name == "gridnav" and objs["model"].name == "ffcomm" and objs["train"].name == "a2c"
    assert objs["env"].num_envs == 256 and objs["channel"].levels == 16
    # the thesis's grid channels, keys written out: (channel, message length)
    for keys, (name, n) in {("channel=bernoulli", "channel.bits=40"): ("bernoulli", 40),
                            ("channel=discrete", "channel.levels=2", "model.message_size=2"): ("discrete", 2),
                            ("channel=real",): ("real", 10),
                            ("channel=gumbel", "channel.levels=16"): ("gumbel", 10),
                            ("channel=none",): ("none", 10)}.items():
        objs = compose("task=gridnav", *keys)
        assert objs["task"].name == "gridnav" and objs["channel"].name == name
        assert message_length(build_channel(objs["channel"]), objs["model"]) == n
    with pytest.raises(ConfigError, match="loss.rate is not used by task=gridnav"):
        compose("task=gridnav", "loss.rate=0.1")
    # the default run is still Cora
    cfg = compose_cfg()
    assert cfg.task.name == "cora" and "env" not in cfg
    assert OmegaConf.select(cfg, "model.name") == "gat"


def test_evaluation_records_each_messages_predecessor():
    torch.manual_seed(0)
    channel = DiscreteChannel(4, dither="none")
    actor, comm, _ = make_agents(SIZE, channel, model_cfg())
    out = evaluate(GridNavEnv.from_config(env_cfg(num_envs=8, max_steps=6), seed=3), actor, ExplorationType.RANDOM,
                   comm)
    sym, prev = out["symbols"], out["previous"]
    assert sym.shape == prev.shape and sym.shape[1] == 6
    first = (prev == -1).all(1)
    assert int(first.sum()) == 16 and bool(first[:16].all())  # one episode start per sender, at t = 0
    # at t = 1 every env is still running (6-step episodes, 5x5 grid: some start far from the goal
    # or not); the predecessors are the t = 0 messages of the same senders, in the same order
    n1 = min(16, len(sym) - 16)
    known = {tuple(r) for r in sym[:16].tolist()}
    assert all(tuple(r) in known for r in prev[16:16 + n1].tolist())
    bits = message_code_bits(channel, sym, sym, prev, prev)
    assert bits["repeat_rate"] == float((sym == prev).all(1).float().mean())
    assert bits["huffman_repeat_bits_per_message"] > 0


def test_evaluation_without_comm_returns_no_symbols():
    torch.manual_seed(0)
    actor, _, _ = make_agents(SIZE, DiscreteChannel(4), model_cfg())
    env = GridNavEnv.from_config(env_cfg(num_envs=8, max_steps=6), seed=3)
    out = evaluate(env, actor, ExplorationType.DETERMINISTIC)
    assert "symbols" not in out and out["episodes"] == 8
    assert 1 <= out["mean_length"] <= 6 and 0.0 <= out["success_rate"] <= 1.0
    assert out["payload_bits_per_message"] <= 6 * 2  # at most floor(log2 4) = 2 bits per element


def test_wire_bits_encode_for_real_and_fit_on_held_out_messages():
    g = torch.Generator().manual_seed(4)
    vocab = torch.randint(0, 2, (20, 10), generator=g)
    fit, test = vocab[torch.randint(0, 20, (500,), generator=g)], vocab[torch.randint(0, 20, (300,), generator=g)]
    test[0] = 1 - vocab[0]  # most likely unseen: escaped
    out = message_code_bits(DiscreteChannel(2), fit, test)  # the alphabet comes from the channel now
    book = MessageCodebook.fit(fit, 2)
    assert out["huffman_bits_per_message"] == 8 * len(book.encode(test)) / 300
    assert out["framed_bits_per_message"] == 8 * len(encode_stream(test, 2)) / 300
    assert out["distinct_messages"] == int(torch.unique(test, dim=0).shape[0])
    assert out["huffman_bits_per_message"] < math.log2(20) + 1 + HEADER_BITS / 300 + 0.2
    assert "huffman_repeat_bits_per_message" not in out


# -- the task's loop ------------------------------------------------------------------------------
def test_task_iterations_rows_and_state():
    objs = _objs(DiscreteChannelConfig("discrete", 4, "shared", "error", 3), env_steps=192, eval_every=128)
    torch.manual_seed(0)
    task = GridNavTask.from_config(objs, seed=0)
    task.clock = lambda: 1.0  # the runner sets the clock
    assert (task.iteration, task.position, task.total, task.finished) == (0, 0, 192, False)
    rows = [task.train_iteration() for _ in range(3)]  # 64 env steps per update
    assert rows[0] is None and rows[2] is not None and rows[1]["env_steps"] == 128
    assert set(rows[1]) == set(FIELDS) and rows[2]["env_steps"] == 192 and rows[2]["updates"] == 3
    assert task.finished and (task.iteration, task.position) == (3, 192)
    state = task.state_dict()
    # the channel's shared-noise stream moved once per collected step (the collector also probes the
    # policy once); the checkpoint keeps its position
    assert state["loop"]["steps"] == 192 and state["channel"]["noise_step"] >= 3 * 4
    assert state["channel"] == task.channel.get_state()
    metrics = task.final_metrics()
    assert metrics["env_steps"] == 192 and metrics["message_size"] == 6 and metrics["steps_to_target"] is None
    assert {"eval_huffman_bits_per_message", "eval_huffman_repeat_bits_per_message", "greedy_mean_return",
            "final_mean_return"} <= set(metrics)
    assert set(task.model_state()) == {"model", "channel"}
    assert metrics["env_steps_per_s"] == 192.0


def test_task_final_metrics_without_a_runner_clock():
    """Driven without the runner (the Task default clock reads 0 s), the rate is NaN, not a crash."""
    objs = _objs(RealChannelConfig("real"), env_steps=64, eval_every=64)
    task = GridNavTask.from_config(objs, seed=0)
    task.train_iteration()
    metrics = task.final_metrics()
    assert metrics["env_steps"] == 64 and math.isnan(metrics["env_steps_per_s"])


def test_steps_to_target_is_the_first_of_two_hits_in_a_row(monkeypatch):
    """An eval point hits when len_over_oracle <= target_ratio (once every env had time for a whole
    episode: num_envs x max_steps = 16 x 20 = 320 steps); steps_to_target is the first point of the
    first two hits in a row, and stop_at_target ends training there."""
    ratios = iter([1.0, 1.5, 1.1, 1.3, 1.1, 1.0, 1.0])  # a hit at 64 is too early to count
    monkeypatch.setattr(task_module, "update", lambda *a, **k: {"loss_objective": 0.0, "loss_critic": 0.0,
                                                                  "entropy": 0.0, "penalty": 0.0})
    objs = _objs(RealChannelConfig("real"), env_steps=64 * 7, eval_every=64)
    objs["task"] = GridNavTaskConfig("gridnav", 1.2, stop_at_target=True)
    task = GridNavTask.from_config(objs, seed=0)
    real_summary = task.stats.summary
    monkeypatch.setattr(task.stats, "summary", lambda: {**real_summary(), "episodes": 1,
                                                        "len_over_oracle": next(ratios)})
    hits = []
    while not task.finished:
        row = task.train_iteration()
        hits.append((row["env_steps"], task.loop["steps_to_target"]))
    assert hits == [(64, None), (128, None), (192, None), (256, None), (320, None), (384, 320)]
    task.collector.shutdown()


def _learn(channel_cfg, env_steps: int, tmp_path, seed: int = 0) -> dict:
    """Train on a 5x5 grid and return the run's metrics."""
    objs = _objs(channel_cfg, env_steps=env_steps, steps_per_update=8, eval_every=env_steps // 4)
    objs["env"] = env_cfg(num_envs=128, max_steps=50)
    objs["model"] = model_cfg(message_size=10, conv1=16, conv2=32, hidden=128, critic_hidden=128)
    return run(objs, tmp_path / channel_cfg.name, seed)


@pytest.mark.slow
def test_discrete_messages_beat_no_messages(tmp_path):
    torch.set_num_threads(1)
    steps = 300_000
    disc = _learn(DiscreteChannelConfig("discrete", 16, "shared", "error", None), steps, tmp_path)
    none = _learn(NoneChannelConfig("none"), steps, tmp_path)
    summary = {k: (disc[k], none[k]) for k in ("eval_success_rate", "eval_len_over_oracle", "eval_mean_return")}
    assert disc["eval_success_rate"] > none["eval_success_rate"] + 0.3, summary
    assert disc["eval_len_over_oracle"] < none["eval_len_over_oracle"] - 2.0, summary
    assert disc["eval_mean_return"] > none["eval_mean_return"] + 3.0, summary


def test_send_on_change_codes_an_episode_goal_once_and_silence_as_flags():
    """Episodes whose sender repeats one message: per episode, about the message's information
    (uniform over 16 goals: 4 bits) plus near-free 'no change' flags; every step coded costs more."""
    g = torch.Generator().manual_seed(0)

    def episodes(count: int, steps: int = 10):
        goals = torch.randint(0, 16, (count,), generator=g)
        msgs = torch.stack([(goals >> b) & 1 for b in range(4)], -1)  # 4 binary elements, fixed per episode
        sym = msgs.repeat_interleave(steps, 0)
        prev = sym.roll(1, 0)
        prev[::steps] = -1
        return sym, prev

    (fit, fit_prev), (test, test_prev) = episodes(2000), episodes(500)
    out = entropy_bits(DiscreteChannel(2), fit, test, fit_prev, test_prev)
    assert out["messages_sent_per_episode"] == 1.0 and out["steps_per_episode"] == 10.0
    headers = 2 * ENTROPY_HEADER_BITS / 500
    assert 4.0 - 0.2 <= out["on_change_bits_per_episode"] - headers <= 4.0 + 0.3  # 9 flags at p(change) ~ 1/4000
    assert out["entropy_bits_per_message"] == pytest.approx(4.0, abs=0.1)  # every step pays the 4 bits
    test[5] = 1 - test[5]  # one change in the middle of an episode: one more message and a costly flag
    test_prev[6] = test[5]
    changed = entropy_bits(DiscreteChannel(2), fit, test, fit_prev, test_prev)
    assert changed["messages_sent_per_episode"] == pytest.approx(1 + 2 / 500)  # changed, then changed back
    assert changed["on_change_bits_per_episode"] > out["on_change_bits_per_episode"]


def test_vocabulary_bits_code_whole_messages_near_their_entropy_and_escape_unseen_ones():
    g = torch.Generator().manual_seed(6)
    vocab = torch.randint(0, 16, (20, 10), generator=g)
    fit, test = vocab[torch.randint(0, 20, (4000,), generator=g)], vocab[torch.randint(0, 20, (1000,), generator=g)]
    bits = vocabulary_bits(fit, test, 16)
    assert 1000 * (math.log2(20) - 0.1) <= bits - ENTROPY_HEADER_BITS <= 1000 * (math.log2(20) + 0.1) + 64
    test[0] = 15 - vocab[0]  # unseen: the escape, then its elements under the factorized prior
    assert vocabulary_bits(fit, test, 16) > bits + ENTROPY_HEADER_BITS
