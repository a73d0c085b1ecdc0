"""dcomm/tasks/cora/partitioned.py: partition-parallel training (``train.partitions``) against one process.

One partition is the run in one process bit for bit; two partitions (spawned ranks over gloo on
127.0.0.1) train the same curve, select the same model and count the same bits to float rounding, and
the bytes handed to gloo are the channel's own streams of the cut links' messages (``train.wire=coded``)
or a fixed width per element (``train.wire=fixed``).
"""

from __future__ import annotations

import contextlib
import csv
import gc
import json
import multiprocessing
import os
import signal
import subprocess
import threading
import time

import psutil
import pytest
import torch
from torch_geometric.utils import remove_self_loops

from dcomm.checkpoint import CHECKPOINT, MODEL_FILE, load_checkpoint
from dcomm.config import ConfigError
from dcomm.gnn.cut_codec import CutCodec
from dcomm.graphs.build import build_graph
from dcomm.graphs.partition import owners
from dcomm.link.watchdog import LostRank
from dcomm.runner import run
from dcomm.tasks.cora.partitioned import PartitionedCoraTask
from dcomm.tasks.cora.task import eval_logits

GRAPH = ("task.dataset=synthetic", "task.split.kind=random", "task.synthetic.nodes=200", "task.synthetic.features=16",
         "task.synthetic.degree=6", "model.heads=2", "model.hidden=4", "train.epochs=6", "train.log_every=0",
         "train.threads=1", "logger=csv")
WALL = ("train_seconds", "seconds_per_epoch")
DISTRIBUTED = ("partitions", "cut_links", "wire_bytes_per_epoch", "wire_bytes_per_forward", "seconds_per_epoch")  # what only a partitioned run reports


def _rows(path) -> list[dict[str, str]]:
    with (path / "train.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _timeless(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """The rows without each rank's wall seconds (``seconds_<phase>_<rank>``)."""
    return [{k: v for k, v in row.items() if not k.startswith("seconds_")} for row in rows]


def _model(path, objs, data):
    from dcomm.channels import build_channel

    channel = build_channel(objs["channel"])
    model = objs["model"].build(data.num_features, int(data.y.max()) + 1, channel)
    state = load_checkpoint(path / MODEL_FILE, "cora")
    model.load_state_dict(state["model"])
    channel.set_state(state["channel"])
    return model, channel


def test_one_partition_is_the_run_in_one_process_bit_for_bit(tmp_path, compose):
    one = run(compose(*GRAPH, "loss.lam=0.1"), tmp_path / "one", seed=1)
    part = run(compose(*GRAPH, "loss.lam=0.1", "train.partitions=1"), tmp_path / "part", seed=1)
    assert {k: v for k, v in one.items() if k not in WALL} == {k: v for k, v in part.items() if k not in WALL}
    assert (tmp_path / "one" / "train.csv").read_text() == (tmp_path / "part" / "train.csv").read_text()
    saved = [json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("one", "part")]
    assert saved[0]["config"] == saved[1]["config"]  # train.partitions=1 is the same run
    a, b = (load_checkpoint(tmp_path / d / MODEL_FILE, "cora")["model"] for d in ("one", "part"))
    assert all(torch.equal(a[k], b[k]) for k in a)


M4 = ("channel=discrete", "channel.levels=4", "loss.lam=0.1", "loss.rate=0.01")


@pytest.mark.parametrize("channel", [("channel=real",), (*M4, "train.link_mbit=0.4"), (*M4, "train.wire=fixed")],
                         ids=["real", "M=4-penalty-rate-throttled", "M=4-fixed-wire"])
def test_two_partitions_train_as_one_process_to_float_rounding(tmp_path, compose, channel):
    """Measured (synthetic graph of 200 nodes, GAT 2x4, 6 epochs, seed 1, METIS, torch 2.13 CPU): the logged
    loss, task loss, penalty, rate and validation loss of every epoch differ by at most 4.8e-7 (real) and
    1.8e-7 (M=4 with the penalty and the rate term on), the accuracies not at all; the selected models'
    parameters by at most 3.0e-8 (real) and 1.8e-7 (M=4), their eval logits by 2.4e-7 (the same
    predictions); every bits-per-edge metric is equal but ``rate_bits_per_edge`` (M=4: 4.7e-10 relative,
    the priors being fitted from symbol counts summed over the ranks). The bounds asserted are looser."""
    objs = compose(*GRAPH, *channel)
    one = run(objs, tmp_path / "one", seed=1)
    two = run(compose(*GRAPH, *channel, "train.partitions=2"), tmp_path / "two", seed=1)
    assert multiprocessing.active_children() == []  # rank 1 is gone
    rows = [_rows(tmp_path / d) for d in ("one", "two")]
    assert len(rows[0]) == len(rows[1]) == 6
    for a, b in zip(*rows):
        for key in ("train_acc", "val_acc", "test_acc"):
            assert a[key] == b[key]
        for key in ("loss", "task_loss", "penalty", "rate", "val_loss"):
            assert abs(float(a[key]) - float(b[key])) <= 1e-6, (a["epoch"], key)
    for key, value in one.items():
        if key in WALL or key == "config":
            continue
        if isinstance(value, float):
            assert two[key] == pytest.approx(value, rel=1e-6, abs=1e-9), key
        else:
            assert two[key] == value, key
    assert set(two) - set(one) == set(DISTRIBUTED) and two["partitions"] == 2

    data = build_graph(objs["task"], objs["data"], 1)
    (ma, ca), (mb, cb) = (_model(tmp_path / d, objs, data) for d in ("one", "two"))
    params = max(float((pa - pb).abs().max()) for pa, pb in zip(ma.state_dict().values(), mb.state_dict().values()))
    la, lb = eval_logits(ma, data, ca), eval_logits(mb, data, cb)
    assert params <= 1e-5 and float((la - lb).abs().max()) <= 1e-4
    assert torch.equal(la.argmax(-1), lb.argmax(-1))

    # The bytes handed to gloo per epoch: a training step's forward and backward, an evaluation's forward.
    # Every cut link's gradient crosses once per step backward, as float32. Forward, per layer and rank pair:
    # a real channel's float32 values (its framed stream: no header, no size); M=4's entropy-coded stream of
    # the pair's links, preceded by its 4-byte size (coded), or a byte per symbol (fixed).
    owner = owners(data.num_nodes, 2, data.edge_index, "metis")
    src, dst = remove_self_loops(data.edge_index)[0]
    rows = {(a, b): torch.nonzero((owner[src] == a) & (owner[dst] == b)).squeeze(-1) for a, b in ((0, 1), (1, 0))}
    elements = 2 * 4 + 1 * 4  # heads x hidden in the first layer, out_heads x classes in the second
    real, fixed = "channel=real" in channel, "train.wire=fixed" in channel
    per_epoch = two["wire_bytes_per_epoch"]
    for (a, b), r in rows.items():
        assert per_epoch[f"backward_{a}_to_{b}"] == r.numel() * elements * 4
        if real or fixed:
            assert per_epoch[f"forward_{a}_to_{b}"] == 2 * r.numel() * elements * (4 if real else 1)
        else:
            assert per_epoch[f"size_{a}_to_{b}"] == 2 * 2 * 4  # two layers, two forward passes
            assert 2 * 2 * 23 < per_epoch[f"forward_{a}_to_{b}"] < r.numel() * elements  # under 4 bits a symbol
    assert set(per_epoch) == {f"{k}_{a}_to_{b}" for (a, b) in rows for k in ("forward", "backward")} | (
        set() if real or fixed else {f"size_{a}_to_{b}" for (a, b) in rows})
    assert two["cut_links"] == [sum(r.numel() for r in rows.values())] * 2
    # The selected model's measured forward (the draw its bits are counted on), rebuilt here in one process: what
    # entered gloo is, exactly, the channel's stream of each layer's cut links (framed for real, entropy-coded under
    # the layer's prior for M=4, headers included) and the streams' sizes
    expected = {}
    for conv, m in zip((mb.conv1, mb.conv2), mb.messages()):  # eval_logits left the measured draw's messages
        assert torch.equal(m.src, src)
        codec = CutCodec(cb, conv.codec.prior, "fixed" if fixed else "coded")
        for (a, b), r in rows.items():
            stream = codec.encode(m.sent.index_select(0, r), None if m.eps is None else m.eps.index_select(0, r))
            expected[f"forward_{a}_to_{b}"] = expected.get(f"forward_{a}_to_{b}", 0) + stream.numel()
            if codec.sized:
                expected[f"size_{a}_to_{b}"] = expected.get(f"size_{a}_to_{b}", 0) + 4
    assert two["wire_bytes_per_forward"] == expected

    # Each epoch's wall seconds per rank, split; throttled to 0.4 Mbit/s (50 kB/s), a rank's gloo time is at least
    # what its sends take at that rate (the last epoch's bytes are those of wire_bytes_per_epoch)
    logged = _rows(tmp_path / "two")
    for row in logged:
        for r in range(2):
            assert all(float(row[f"seconds_{ph}_{r}"]) >= 0 for ph in ("compute", "codec", "comm"))
            assert float(row[f"seconds_codec_{r}"]) > 0
    assert set(two["seconds_per_epoch"]) == {f"seconds_{ph}_{r}" for ph in ("compute", "codec", "comm") for r in (0, 1)}
    if "train.link_mbit=0.4" in channel:
        for r in range(2):
            sent = sum(n for k, n in per_epoch.items() if k.split("_")[1] == str(r))
            assert float(logged[-1][f"seconds_comm_{r}"]) >= sent / 50e3 > 0.05
    if real:  # a real channel's framed stream is its float32 values: one forward carries its framed bits of the cut
        assert sum(expected.values()) == sum(r.numel() for r in rows.values()) * one["framed_bits_per_edge"] / 8


RESUMABLE = (*GRAPH, "train.epochs=4", "train.checkpoint_every=2", "train.partitions=2")


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory, shared_data_root):
    """The partitioned run of :data:`RESUMABLE` from start to end: its metrics and its train.csv rows."""
    from composing import compose_config
    from dcomm.config import to_objects

    path = tmp_path_factory.mktemp("whole")
    metrics = run(to_objects(compose_config(f"data.root={shared_data_root}", *RESUMABLE)), path, seed=1)
    return metrics, _rows(path)


def _resumes(objs, path, uninterrupted) -> None:
    """The run at ``path``, cut in epoch 3 (its last checkpoint epoch 2's), resumed: the uninterrupted run."""
    gc.collect()
    assert multiprocessing.active_children() == []  # the cut run's ranks are gone with its task
    assert load_checkpoint(path / CHECKPOINT, "cora")["task"]["epoch"] == 2
    resumed = run(objs, path, seed=1, resume=True)
    whole, rows = uninterrupted
    assert _timeless(_rows(path)) == _timeless(rows) and len(rows) == 4
    assert {k: v for k, v in resumed.items() if k not in WALL} == {k: v for k, v in whole.items() if k not in WALL}


def test_an_interrupted_partitioned_run_resumes_to_the_uninterrupted_result(tmp_path, compose, monkeypatch,
                                                                           interrupt, uninterrupted):
    """Rank 0 broadcasts the checkpoint's state and its generator state: the resumed ranks go on bit for bit;
    the ranks of the interrupted run are ended when its task goes."""
    o = compose(*RESUMABLE)
    interrupt(PartitionedCoraTask, "_train_step", at_call=3)  # in epoch 3: the last checkpoint is epoch 2's
    with pytest.raises(KeyboardInterrupt):
        run(o, tmp_path / "cut", seed=1)
    monkeypatch.undo()
    _resumes(o, tmp_path / "cut", uninterrupted)


def test_a_rank_killed_mid_epoch_ends_the_run_in_one_line_and_it_resumes_exactly(tmp_path, compose, monkeypatch,
                                                                                uninterrupted):
    """kill -9 of rank 1 while both ranks are in epoch 3's training step: rank 0's next exchange fails and the
    run ends with the lost rank's error (the CLI's one line); the resumed run is the uninterrupted one."""
    o = compose(*RESUMABLE)
    real, calls, kill = PartitionedCoraTask._train_step, [0], {}

    def step(self, progress):
        calls[0] += 1
        if calls[0] == 3:
            (rank1,) = multiprocessing.active_children()
            kill.update(pid=rank1.pid, at=time.monotonic())
            os.kill(rank1.pid, signal.SIGKILL)
        return real(self, progress)

    monkeypatch.setattr(PartitionedCoraTask, "_train_step", step)
    with pytest.raises(LostRank) as lost:
        run(o, tmp_path / "cut", seed=1)
    assert time.monotonic() - kill["at"] < 30
    assert str(lost.value).startswith(f"partition-parallel training: rank 1 (pid {kill['pid']}) lost; the run ends")
    del lost
    monkeypatch.undo()
    _resumes(o, tmp_path / "cut", uninterrupted)
    assert not psutil.pid_exists(kill["pid"])


def _launch(tmp_path, dcomm_cmd, cli_env, partitions: int) -> tuple[subprocess.Popen, list[psutil.Process]]:
    """``dcomm`` training without end at ``partitions`` ranks, once its first checkpoint is written: the process
    and its ranks (rank 0 first)."""
    (tmp_path / "cwd").mkdir()
    (tmp_path / "tmp").mkdir()  # the ranks' rendezvous folder is made here
    cmd = dcomm_cmd(*GRAPH, "train.epochs=100000", "train.patience=0", "train.checkpoint_every=2",
                    f"train.partitions={partitions}", "channel.levels=4", f"hydra.run.dir={tmp_path}/run",
                    f"data.root={tmp_path}/data")
    proc = subprocess.Popen(cmd, cwd=tmp_path / "cwd", env={**cli_env, "TMPDIR": str(tmp_path / "tmp")},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:  # a run without end: it must not outlive a failed check
        end = time.monotonic() + 120
        while not (tmp_path / "run" / CHECKPOINT).is_file():
            assert proc.poll() is None and time.monotonic() < end, proc.communicate()
            time.sleep(0.05)
        ranks = [psutil.Process(proc.pid), *sorted(_rank_processes(proc.pid), key=lambda p: p.create_time())]
        assert len(ranks) == partitions
    except BaseException:
        with contextlib.suppress(psutil.NoSuchProcess):
            for p in [*psutil.Process(proc.pid).children(recursive=True), psutil.Process(proc.pid)]:
                with contextlib.suppress(psutil.NoSuchProcess):
                    p.kill()
        proc.communicate()
        raise
    return proc, ranks


def _rank_processes(pid: int) -> list[psutil.Process]:
    """The ranks rank 0 (``pid``) started: the children of its fork server (or, spawned, its own children)."""
    children = psutil.Process(pid).children()
    servers = [p for p in children if "forkserver" in " ".join(p.cmdline())]
    if servers:
        return servers[0].children()
    return [p for p in children if "spawn_main" in " ".join(p.cmdline())]


def _ended(proc: subprocess.Popen, since: float) -> tuple[list[tuple[float, str]], float]:
    """Each stderr line of ``proc`` (its ranks write there too) with its time after ``since``, until every
    writer has closed it; and when ``proc`` exited."""
    lines: list[tuple[float, str]] = []
    reader = threading.Thread(target=lambda: lines.extend((time.monotonic() - since, ln) for ln in proc.stderr))
    reader.start()
    proc.wait(60)
    exited = time.monotonic() - since
    reader.join(30)
    return lines, exited


@pytest.mark.slow  # flaky (about 1 run in 3 in a clean clone): rank 0 may end rank 2 at its own exit before rank 2's
# watchdog prints its line; make test keeps the kill at two ranks (test_a_rank_killed_mid_epoch_..., rank 0's line)
def test_a_killed_rank_ends_every_other_rank_in_one_line_within_seconds(tmp_path, dcomm_cmd, cli_env):
    proc, ranks = _launch(tmp_path, dcomm_cmd, cli_env, 3)
    family = [*ranks, *ranks[0].children(recursive=True)]  # what rank 0 started (fork server, resource tracker)
    killed = time.monotonic()
    ranks[1].send_signal(signal.SIGKILL)
    lines, exited = _ended(proc, killed)
    assert proc.returncode == 1 and exited < 30
    errors = [ln for _, ln in lines if "rank 1" in ln]
    assert sorted(errors) == sorted([
        f"dcomm: error: partition-parallel training: rank 1 (pid {ranks[1].pid}) lost; the run ends "
        "(resume=true continues from its last checkpoint)\n",
        f"dcomm: error: partition-parallel training: rank 1 (pid {ranks[1].pid}) lost (seen by rank 2); the run ends "
        "(resume=true continues from its last checkpoint)\n"]), lines
    assert all(t < 30 for t, _ in lines) and not any("Traceback" in ln for _, ln in lines)
    psutil.wait_procs(family, timeout=10)
    assert not any(p.is_running() for p in family)  # no orphan (nor zombie: reaped), the fork server included
    assert (tmp_path / "run" / CHECKPOINT).is_file()  # the run dir stays for resume=true
    assert list((tmp_path / "tmp").glob("dcomm-ranks-*")) == []  # the rendezvous folder does not


def test_a_killed_rank_0_ends_the_others_quietly(tmp_path, dcomm_cmd, cli_env):
    proc, ranks = _launch(tmp_path, dcomm_cmd, cli_env, 2)
    family = ranks[0].children(recursive=True)  # the ranks, and the fork server
    killed = time.monotonic()
    ranks[0].send_signal(signal.SIGKILL)
    lines, _ = _ended(proc, killed)
    gone, alive = psutil.wait_procs(family, timeout=5)
    assert not alive and time.monotonic() - killed < 10
    assert [ln for t, ln in lines if t >= 0 and ("error" in ln or "Traceback" in ln)] == []
    assert list((tmp_path / "tmp").glob("dcomm-ranks-*")) == []  # rank 0's rendezvous folder, removed by the others


@pytest.mark.parametrize("overrides, message", [
    (("train.batch=8",), "train.partitions trains full-batch: train.batch must be null"),
    (("model.prior=dithered",), "train.partitions fits the priors from symbol counts summed over the ranks: "
                                "model.prior must be factorized, got dithered"),
    (("teacher=real",), "train.partitions does not distil a teacher yet: teacher must be null"),
    (("train.partitions=0",), "train.partitions must be"),
])
def test_what_partitions_do_not_do_yet_is_one_line(compose, overrides, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        compose(*GRAPH, "train.partitions=2", *overrides)
