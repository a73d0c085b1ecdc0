"""The benchmarks build what the package runs today (a bench that no longer constructs its models
is found here, not in ``make bench``); their timings are not tested."""

from __future__ import annotations

import re

import pytest
import torch

from omegaconf import OmegaConf

from dcomm.bench.__main__ import gat_defaults
from dcomm.bench.__main__ import main as bench_main
from dcomm.bench.rl import gridnav_objects, training_seconds
from dcomm.bench.rl import main as bench_rl_main
from dcomm.cli import CONF_DIR


def test_gat_bench_uses_the_yaml_defaults():
    yaml = OmegaConf.load(CONF_DIR / "model" / "gat.yaml")
    cfg = gat_defaults()
    for key, value in yaml.items():
        if key != "defaults":
            assert getattr(cfg, key) == value, key


def _ratios(text: str) -> dict[str, float]:
    return {m[1].strip(): float(m[2]) for m in re.finditer(r"^  (\S.*?)\s+[\d.]+ ms\s+([\d.]+)x$", text, re.M)}


def test_gat_and_channel_bench_print_ratios_to_their_baselines(tmp_path, seed_dir, capsys):
    bench_main(["--rounds", "1", "--elements", "20000", "--data-root", str(tmp_path / "data")])
    ratios = _ratios(capsys.readouterr().out)
    assert set(ratios) == {"GATConv (baseline)", "ChannelGAT real", "ChannelGAT discrete M=16",
                           "sigmoid (baseline)", "real", "discrete M=16", "gumbel M=16"}
    assert ratios["GATConv (baseline)"] == ratios["sigmoid (baseline)"] == 1.0
    assert all(v > 0 for v in ratios.values())


def test_env_bench_prints_both_rates_and_their_ratio(capsys):
    bench_rl_main(["--envs", "32", "--steps", "5", "--rounds", "1", "--batches", "0"])
    out = capsys.readouterr().out
    rates = {m[1]: float(m[2].replace(",", "")) for m in re.finditer(r"^  (torchrl|plain)\s+([\d,]+) env steps/s", out, re.M)}
    ratio = float(re.search(r"ratio torchrl/plain = ([\d.]+)", out)[1])
    assert set(rates) == {"torchrl", "plain"} and abs(ratio - rates["torchrl"] / rates["plain"]) < 2e-3
    assert "gridnav training" not in out


def test_training_bench_times_the_task_defaults_with_overrides(capsys):
    objs = gridnav_objects(["env.num_envs=4", "train.steps_per_update=2"])
    sec = training_seconds(objs, batches=2)
    assert sec["frames"] == 4 * 2 * 2 and sec["collect"] > 0 and sec["update"] > 0
    bench_rl_main(["--envs", "8", "--steps", "2", "--rounds", "1", "--batches", "1",
                   "--train-override", "env.num_envs=4", "--train-override", "train.steps_per_update=2"])
    out = capsys.readouterr().out
    assert "N=4 envs x 2 steps per update, channel M=16, a2c" in out  # the channel's label
    rows = dict(re.findall(r"^  (env alone|collection|training) .*?([\d.]+)x$", out, re.M))
    assert set(rows) == {"env alone", "collection", "training"} and float(rows["env alone"]) == 1.0
    assert float(rows["training"]) < float(rows["collection"])


def test_training_bench_explains_a_bad_override_in_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        bench_rl_main(["--envs", "8", "--steps", "2", "--rounds", "1", "--train-override", "env.num_env=3"])
    assert exc.value.code == 2
    out, err = capsys.readouterr()
    assert "grid env" not in out  # checked before any timing
    assert "--train-override: env.num_env: Key 'num_env' not in 'GridNavConfig'" in err and "Traceback" not in err


@pytest.mark.parametrize(("flag", "value"), [("--steps", "0"), ("--warmup", "-1"), ("--envs", "0")])
def test_env_bench_rejects_a_bad_count_in_one_line(capsys, flag, value):
    with pytest.raises(SystemExit) as exc:
        bench_rl_main([flag, value, "--batches", "0"])
    assert exc.value.code == 2
    out, err = capsys.readouterr()
    assert out == "" and f"{flag} must be >= " in err and "Traceback" not in err


def test_env_bench_loops_carry_their_envs_over_between_rounds():
    """Two calls of 4 steps leave the TorchRL env where one call of 8 steps does: rounds continue
    the episodes rather than starting new ones."""
    from dcomm.bench.rl import TorchRLLoop, _cfg

    actions = torch.randint(0, 5, (8, 16, 2), generator=torch.Generator().manual_seed(0))
    split, whole = TorchRLLoop(_cfg(16, 10)), TorchRLLoop(_cfg(16, 10))
    assert split(actions[:4]) > 0 and split(actions[4:]) > 0 and whole(actions) > 0
    assert torch.equal(split.env.loc, whole.env.loc) and torch.equal(split.env.goal, whole.env.goal)
    assert torch.equal(split.env.step_count, whole.env.step_count) and int(whole.env.step_count.max()) == 8


def test_the_plain_a2c_loop_makes_the_torchrl_update():
    """The baseline of ``python -m dcomm.bench.a2c`` trains the same model the same way: from the same
    initial weights and one collected batch, its hand-written GAE and A2C loss move every parameter
    exactly as :func:`dcomm.rl.onpolicy.update` does."""
    from dcomm.bench import compose_objects
    from dcomm.bench.a2c import PlainA2C, TorchRLA2C
    from dcomm.rl.onpolicy import update

    objs = compose_objects(["task=gridnav", "env.size=4", "env.num_envs=8", "env.max_steps=3",
                            "train.steps_per_update=4", "model.message_size=3", "model.hidden=16",
                            "model.critic_hidden=16", "model.conv1=4", "model.conv2=4"])
    trl, plain = TorchRLA2C(objs), PlainA2C(objs)
    task = trl.task
    batch = next(iter(task.collector))
    task.collector.shutdown()
    assert batch["next", "done"].any()  # episodes end inside the batch
    b = {"obs": batch["agents", "observation"], "state": batch["state"], "next_state": batch["next", "state"],
         "action": batch["agents", "action"], "noise": batch["agents", "msg_noise"],
         "reward": batch["next", "agents", "reward"][..., 0, 0], "terminated": batch["next", "terminated"][..., 0],
         "done": batch["next", "done"][..., 0]}
    theirs = dict(task.comm.named_parameters()) | {f"critic.{k}": v for k, v in task.critic.module.named_parameters()}
    mine = dict(plain.comm.named_parameters()) | {f"critic.{k}": v for k, v in plain.critic.named_parameters()}
    assert theirs.keys() == mine.keys() and all(torch.equal(mine[k], theirs[k]) for k in theirs)  # same init
    before = {k: v.detach().clone() for k, v in theirs.items()}
    update(batch, task.comm, task.loss_module, task.gae, task.opt, task.train, 0.0)
    plain.update(b)
    for k in theirs:
        torch.testing.assert_close(mine[k], theirs[k], rtol=1e-5, atol=1e-6, msg=k)
    assert all(not torch.equal(theirs[k], before[k]) for k in theirs)  # and the update moved every parameter
