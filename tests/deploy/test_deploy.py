"""Execution (``dcomm.deploy``): agents alone with their observations rebuild the trained policy's
messages from bytes and the seed; one process per agent over ZeroMQ gives the same episodes, actions
and wire bits as one process; the commands' JSON and one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
import multiprocessing
import os

import pytest
import torch
from omegaconf import OmegaConf

from composing import compose_config
from dcomm.deploy.agent import AgentEnd
from dcomm.deploy.cli import deploy_main, eval_main
from dcomm.deploy.eval import evaluate
from dcomm.deploy.processes import deploy
from dcomm.deploy.transport import LINK_HEADER
from dcomm.deploy.base import load_run
from dcomm.link.faults import FaultConfig
from dcomm.link.frames import OVERHEAD_BYTES
from dcomm.rl.keys import MSG_NOISE, RECEIVED

from deploy_runs import trained  # noqa: F401  (the module-scoped tiny runs)


CHANNELS = [("channel=discrete",), ("channel=discrete", "channel.dither=none"), ("channel=real",),
            ("channel=bernoulli", "channel.bits=6"), ("channel=gumbel", "channel.levels=4"), ("channel=none",)]


@pytest.mark.parametrize("overrides", CHANNELS, ids=lambda o: "-".join(x.split("=")[1] for x in o))
def test_agents_alone_receive_what_the_batched_policy_receives(trained, overrides):
    r = load_run(trained(*overrides))
    env = r.env(16, seed=3)
    obs = env.reset()["agents", "observation"]
    ends = [AgentEnd(r.policy, i, seed=5, envs=16) for i in range(2)]
    active = torch.ones(16, dtype=torch.bool)
    out = [a.speak(0, obs[:, a.index], active) for a in ends]
    got = torch.stack([a.read(1 - a.index, out[1 - a.index][a.index], 0, active) for a in ends], 1)
    td = env.reset().empty()
    td.set(("agents", "observation"), obs)
    noise = [a._noise(a.index, 0) for a in ends]
    if noise[0] is not None:
        td.set(MSG_NOISE, torch.stack(noise, 1))
    with torch.no_grad():
        joint = r.policy(td)[RECEIVED]
    if r.policy.channel.input_kind == "logit" and noise[0] is None:  # sampled bits: each agent draws its own
        assert got.shape == joint.shape and set(got.unique().tolist()) <= set(joint.unique().tolist()) | {0.0}
    else:
        assert torch.allclose(got, joint, atol=1e-5)


@pytest.mark.parametrize("overrides, faults", [
    pytest.param(("channel=discrete",), FaultConfig(flip_01=0.02, flip_10=0.01, delay=1), marks=pytest.mark.slow),
    pytest.param(("channel=real",), FaultConfig(erase=0.2), marks=pytest.mark.slow),
    (("channel=discrete",), FaultConfig()),
], ids=["discrete-asymmetric-delay", "real-erase", "discrete-perfect"])
def test_deploy_in_processes_equals_eval_in_one(trained, overrides, faults):
    r = load_run(trained(*overrides))
    one = evaluate(r, episodes=12, seed=4, faults=faults)
    many = deploy(r, episodes=12, seed=4, faults=faults)
    assert multiprocessing.active_children() == []  # every agent process stopped
    for key in ("episodes", "actions_sha256", "frame_bits", "messages", "frames", "erased", "received"):
        assert many[key] == one[key], key
    assert one["processes"] == [os.getpid()]
    assert len(set(many["processes"])) == 2 and os.getpid() not in many["processes"]
    assert 0 < many["agent_compute_ms"]["mean"] <= many["step_ms"]["mean"]  # a step holds its agents' compute
    if not faults.active:  # every byte handed to the sockets is a frame or a link header
        assert one["erased"] == 0
        links = 2 * one["steps"]
        assert many["socket_bytes"] == one["frame_bytes"] + LINK_HEADER.size * links
        assert many["parts"] == links + one["frames"]  # a link header, then a part per active env slot
        assert many["zmtp_header_bytes"] == 2 * many["parts"]
        assert one["frame_bits"] == 8 * (one["frame_bytes"] - OVERHEAD_BYTES * one["frames"])
    else:
        assert 0 < one["erased"] < one["received"]


def test_a_different_seed_changes_the_episodes_and_an_erased_message_reads_as_zeros(trained):
    r = load_run(trained("channel=discrete"))
    a, b = evaluate(r, episodes=12, seed=4), evaluate(r, episodes=12, seed=5)
    assert a["episodes"] != b["episodes"]
    lost = evaluate(r, episodes=12, seed=4, faults=FaultConfig(erase=1.0))
    assert lost["erased"] == lost["received"] > 0
    ends = [AgentEnd(r.policy, i, seed=5, envs=4, faults=FaultConfig(erase=1.0)) for i in range(2)]
    obs, active = r.env(4, seed=3).reset()["agents", "observation"], torch.ones(4, dtype=torch.bool)
    frames = ends[0].speak(0, obs[:, 0], active)[1]
    assert frames == [b""] * 4 and torch.equal(ends[1].read(0, frames, 0, active), torch.zeros(4, 4))


def test_a_holding_receiver_reads_an_erased_message_as_the_last_intact_one(trained):
    """Over steps with half the frames lost: every slot a frame reached reads what a plain receiver reads,
    and every erased slot reads the same as at the step before (zeros before anything arrived)."""
    r = load_run(trained("channel=discrete"))
    env = r.env(32, seed=3)
    obs, active = env.reset()["agents", "observation"], torch.ones(32, dtype=torch.bool)
    plain, holding = ([AgentEnd(r.policy, i, seed=5, envs=32, faults=FaultConfig(erase=0.5, hold=hold))
                       for i in range(2)] for hold in (False, True))
    before, held_any = torch.zeros(32, 4), False
    for t in range(6):
        frames = plain[0].speak(t, obs[:, 0], active)[1]
        assert holding[0].speak(t, obs[:, 0], active)[1] == frames  # the same link faults
        got, want = holding[1].read(0, frames, t, active), plain[1].read(0, frames, t, active)
        lost = torch.tensor([not f for f in frames])
        assert 0 < int(lost.sum()) < 32
        assert torch.equal(got[~lost], want[~lost]) and torch.equal(got[lost], before[lost])
        assert torch.equal(want[lost], torch.zeros_like(want[lost]))
        held_any |= bool(before[lost].abs().sum() > 0)
        before = got
    assert held_any  # some erased slot read a message it had heard before, not zeros
    one = evaluate(r, episodes=12, seed=4, faults=FaultConfig(erase=0.5, hold=True))
    assert one["faults"] == "erase=0.5, receiver holds"


@pytest.mark.slow  # two agent processes (seconds of imports each); make test checks one process per agent
# against one process in test_deploy_in_processes_equals_eval_in_one[discrete-perfect], and the holding
# receiver, the same AgentEnd in both, in test_a_holding_receiver_reads_an_erased_message_as_the_last_intact_one
def test_deploy_with_a_holding_receiver_equals_eval_in_one(trained):
    r = load_run(trained("channel=discrete"))
    one = evaluate(r, episodes=12, seed=4, faults=FaultConfig(erase=0.5, hold=True))
    many = deploy(r, episodes=12, seed=4, faults=FaultConfig(erase=0.5, hold=True))
    for key in ("episodes", "actions_sha256", "erased", "received"):
        assert many[key] == one[key], key


def test_eval_command_writes_its_json(trained, tmp_path, capsys):
    out = tmp_path / "e.json"
    assert eval_main([str(trained("channel=discrete")), "--episodes", "5", "--seed", "1", "--out", str(out),
                      "--flip", "0.01"]) == 0
    data = json.loads(out.read_text())
    assert len(data["episodes"]) == 5 and set(data["episodes"][0]) == {"return", "length"}
    assert data["faults"] == "flip=0.01" and data["processes"] == [os.getpid()] and data["frame_bits"] > 0
    assert "5 episodes" in capsys.readouterr().out


@pytest.mark.parametrize("case, message", [
    ("missing", "not a finished run (needs run_info.json and model.pt)"),
    ("unknown", "unreadable config (task.name must be one of"),
    ("flip", "argument --flip: must lie in [0, 1], got 2.0"),
    ("episodes", "argument --episodes: must be >= 1, got 0"),
    ("partitions", "--partitions does not apply to a task=gridnav run (it takes: --episodes, --greedy,"),
])
def test_bad_runs_and_options_are_one_line_errors(trained, tmp_path, capsys, case, message):
    run_dir, extra = trained("channel=discrete"), []
    if case == "missing":
        run_dir = tmp_path / "nothing"
    elif case == "unknown":
        run_dir = tmp_path / "unknown"
        run_dir.mkdir()
        cfg = OmegaConf.to_container(compose_config(f"data.root={tmp_path / 'data'}"), resolve=True)
        cfg["task"]["name"] = "nope"
        (run_dir / "run_info.json").write_text(json.dumps({"config": cfg}))
        (run_dir / "model.pt").write_bytes(b"")
    extra = {"flip": ["--flip", "2"], "episodes": ["--episodes", "0"], "partitions": ["--partitions", "2"]}.get(case, [])
    try:
        code = eval_main([str(run_dir), "--out", str(tmp_path / "o.json"), *extra])
    except SystemExit as exc:  # argparse refuses a bad value before anything is loaded
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "o.json").exists()


def test_a_bad_argument_is_refused_before_torch_is_imported(tmp_path):
    """``dcomm-eval <run> --episodes 0`` exits 2 without importing torch (the heavy imports come after
    the arguments are checked)."""
    code = ("import sys\nfrom dcomm.deploy.cli import eval_main\ntry:\n    eval_main(['x', '--episodes', '0', '--out', 'o'])"
            "\nexcept SystemExit as e:\n    assert e.code == 2\nassert 'torch' not in sys.modules, 'torch imported'\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("scenario", ["simple_reference", "simple_speaker_listener"])
def test_vmas_agents_alone_receive_what_the_team_receives(trained, scenario):
    r = load_run(trained("task=vmas", f"env.scenario={scenario}", "channel=discrete"))
    env = r.env(8, seed=2)
    obs = env.reset()["agents", "observation"]
    ends = [AgentEnd(r.policy, i, seed=5, envs=8) for i in range(r.agents)]
    active = torch.ones(8, dtype=torch.bool)
    out = [a.speak(0, obs[:, a.index], active) for a in ends]
    inbox = [{a.index: sent[e.index] for a, sent in zip(ends, out) if e.index in sent} for e in ends]
    got = torch.stack([torch.cat([torch.zeros(8, e.n) if s < 0 else e.read(s, inbox[e.index][s], 0, active)
                                  for s in e.hears], -1) for e in ends], 1)
    td = env.reset().empty()
    td.set(("agents", "observation"), obs)
    td.set(MSG_NOISE, torch.stack([a._noise(a.index, 0) for a in ends], 1))
    with torch.no_grad():
        joint = r.policy(td)[RECEIVED]
    assert torch.allclose(got, joint, atol=1e-5)


@pytest.mark.slow
def test_vmas_deploy_equals_eval(trained):
    r = load_run(trained("task=vmas", "env.scenario=simple_speaker_listener", "channel=discrete"))
    faults = FaultConfig(flip=0.01)
    one, many = evaluate(r, episodes=6, seed=1, faults=faults), deploy(r, episodes=6, seed=1, faults=faults)
    for key in ("episodes", "actions_sha256", "frame_bits", "erased"):
        assert many[key] == one[key], key
    assert "return_over_oracle" not in one and len(set(many["processes"])) == r.agents


def test_a_vmas_run_on_the_envs_own_communication_evaluates_but_does_not_deploy(trained, tmp_path, capsys):
    run_dir = trained("task=vmas", "channel=none", "env.comm=4")
    out = tmp_path / "e.json"
    assert eval_main([str(run_dir), "--episodes", "3", "--seed", "0", "--out", str(out)]) == 0
    assert len(json.loads(out.read_text())["episodes"]) == 3
    capsys.readouterr()
    assert deploy_main([str(run_dir), "--episodes", "3", "--out", str(tmp_path / "d.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert "talks through the env's own communication (env.comm)" in err and "\n" not in err


def test_killing_an_agent_of_a_trained_run_ends_deploy_in_one_line_and_leaves_no_process(trained, tmp_path, capsys):
    """As a new user would try it: ``kill -9`` one agent of ``dcomm-deploy`` on a trained grid run. The
    command (its ``deploy_main``, in this process: the world of ``dcomm-deploy``) names the lost agent in one
    line, exits 2, and no process it started is left (multiprocessing's resource tracker, which belongs to
    the process that spawned and holds nothing of ours, aside)."""
    import signal
    import threading
    import time

    import psutil

    run_dir = trained("channel=discrete")
    me = psutil.Process()
    before = {p.pid for p in me.children(recursive=True)}
    found: dict[str, object] = {}

    def ours() -> dict:
        """``{process: its command line}`` of what deploy started (the resource tracker aside)."""
        out = {}
        for c in me.children(recursive=True):
            try:
                line = " ".join(c.cmdline())
            except psutil.NoSuchProcess:  # gone (or a zombie) meanwhile
                continue
            if c.pid not in before and "resource_tracker" not in line:
                out[c] = line
        return out

    def kill_an_agent() -> None:
        deadline = time.monotonic() + 60
        while "agent" not in found and time.monotonic() < deadline:  # an agent, while it loads the run
            procs = ours()
            agent = next((c for c, line in procs.items() if "spawn_main" in line), None)
            if agent is not None:
                found["others"] = [c for c in procs if c.pid != agent.pid]
                found["agent"] = agent
                agent.send_signal(signal.SIGKILL)
            time.sleep(0.05)

    killer = threading.Thread(target=kill_an_agent, daemon=True)
    capsys.readouterr()
    killer.start()
    try:
        code = deploy_main([str(run_dir), "--episodes", "4", "--out", str(tmp_path / "d.json")])
    finally:
        killer.join(70)
    assert "agent" in found, "no agent process started"
    assert code == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("dcomm-deploy: error: dcomm-agent-") and "killed by signal 9" in lines[0]
    assert multiprocessing.active_children() == []
    gone = psutil.wait_procs(found["others"] + list(ours()), timeout=10)[1]
    assert not gone, f"left running: {[p.pid for p in gone]}"
    assert not (tmp_path / "d.json").exists()
