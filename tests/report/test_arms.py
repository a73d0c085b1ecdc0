"""dcomm.report.arms: arms are effective configs minus the seed, named by the channel and what differs."""

from __future__ import annotations

import shutil

from dcomm.report.arms import MAX_LABEL, group
from dcomm.report.collect import collect

from report_synth import CORA_BASE, compose, write_run


def labels(path) -> list[str]:
    return [a.label for a in group(collect(path).runs)]


def test_labels_name_only_what_tells_arms_apart(sweeps):
    assert labels(sweeps["levels"]) == ["real", "M=16", "m2_wide", "M=2"]  # m2_wide: conf/arm/m2_wide.yaml
    assert labels(sweeps["grid"]) == ["M=16", "M=2"]  # message sizes differ, but the names already do
    assert labels(sweeps["penalty"]) == [
        "real model.hidden=8", "real model.hidden=1",
        "M=16 λ=0 model.hidden=8", "M=16 λ=0.001 model.hidden=8", "M=16 λ=0.1 model.hidden=8",
        "M=16 λ=0.3 model.hidden=8", "M=16 λ=0 model.hidden=4", "M=16 λ=0.1 model.hidden=4",
        "M=8 λ=0", "M=8 λ=0.1"]
    arms = group(collect(sweeps["penalty"]).runs)
    assert arms[2].series_label == "M=16 model.hidden=8" and arms[8].series_label == "M=8"
    assert all(sorted(r.seed for r in a.runs) == [0, 1, 2] for a in arms)


def test_the_same_computation_under_two_presets_is_one_arm(sweeps):
    """cora_penalty sets loss.delay/ramp, which do nothing at lambda 0: its real8 and m16_lam0 jobs are
    cora_levels' real8 and m16 again, seed for seed: merged, counted once."""
    arms = {a.label: a for a in group(collect(sweeps["cora"]).runs)}
    assert len(arms) == 12
    real8 = arms["real model.hidden=8"]
    assert [r.seed for r in real8.finished] == [0, 1, 2] and len(real8.duplicates) == 3
    assert {r.path.parent.name for r, _ in real8.duplicates} == {"cora_penalty"}
    assert {k.path.parent.name for _, k in real8.duplicates} == {"cora_levels"}  # first in path order
    m16 = arms["M=16 λ=0 model.hidden=8"]
    assert len(m16.runs) == 3 and len(m16.duplicates) == 3
    assert not any(a.duplicates for label, a in arms.items() if label not in (real8.label, m16.label))


def test_a_finished_duplicate_is_preferred(sweeps, tmp_path):
    shutil.copytree(sweeps["cora"], tmp_path / "cora")
    interrupted = next((tmp_path / "cora" / "cora_levels").glob("0_arm=real8,seed=0"))
    (interrupted / "metrics.json").unlink()
    real8 = next(a for a in group(collect(tmp_path / "cora").runs) if a.label == "real model.hidden=8")
    kept = {r.seed: r for r in real8.runs}
    assert kept[0].status == "finished" and kept[0].path.parent.name == "cora_penalty"
    assert kept[1].path.parent.name == "cora_levels" and not real8.unfinished
    assert (interrupted, kept[0]) in [(r.path, k) for r, k in real8.duplicates]


def test_new_seeds_of_one_config_in_two_sweeps_pool(tmp_path):
    for sweep, seeds in (("a", (0, 1)), ("b", (2, 3))):
        for s in seeds:
            over = ["arm=m8", f"seed={s}"]
            write_run(tmp_path / sweep / f"s{s}", compose(over), over)
    (arm,) = group(collect(tmp_path).runs)
    assert arm.label == "M=8" and [r.seed for r in arm.finished] == [0, 1, 2, 3] and not arm.duplicates


def test_without_a_channel_label_the_channel_name(tmp_path):
    over = ["arm=m2", "seed=0"]
    write_run(tmp_path / "r", compose(over), over, label=False)
    assert labels(tmp_path / "r") == ["discrete"]


def test_unknown_task_and_channel(sweeps):
    arms = group(collect(sweeps["swarm"]).runs)
    assert [a.label for a in arms] == ["pigeon post r=5 model.width=64", "pigeon post r=5 model.width=32"]
    assert [(a.task, a.channel) for a in arms] == [("swarm", "pigeon")] * 2


WIRE_BEST = {"channel": {"levels": 4}, "loss": {"rate": 0.15, "delay": 100, "ramp": 100},
             "model": {"hidden": 4, "receiver_offset": 0.5, "prior": "side", "rate_prior": "dithered"}}


def _wire_run(path, extra: list[str]) -> None:
    """A run made with ``arm=wire_best`` (as conf/arm/wire_best.yaml sets it) and ``extra`` overrides."""
    cfg = compose(extra, compose([], CORA_BASE) | {k: {**CORA_BASE[k], **v} for k, v in WIRE_BEST.items()})
    cfg["arm"] = "wire_best"
    write_run(path, cfg, ["arm=wire_best", *extra, "seed=0"])


def test_an_arm_made_with_a_preset_is_named_by_it_and_what_differs(tmp_path):
    """The 150-character label of the cora_wire page (``M=4 λ=0 model.hidden=4 model.rate_prior=dithered
    model.receiver_offset=0.5 model.sender_gain=10 train.weight_decay=0.0005 loss.rate=0.15``) is wire_best."""
    _wire_run(tmp_path / "best", [])
    _wire_run(tmp_path / "wd", ["train.weight_decay=0.002"])
    _wire_run(tmp_path / "gain", ["model.sender_gain=5"])
    _wire_run(tmp_path / "m16", ["channel.levels=16", "model.hidden=8"])
    _wire_run(tmp_path / "wd_gain", ["train.weight_decay=0.001", "model.sender_gain=3"])
    over = ["channel.levels=4", "model.hidden=4", "model.rate_prior=dithered", "model.receiver_offset=0.5",
            "model.sender_gain=10", "train.weight_decay=0.0005", "loss.rate=0.15"]
    write_run(tmp_path / "plain", compose(over), over)  # the same channel, no preset: named by the channel
    arms = {a.runs[0].path.name: a for a in group(collect(tmp_path).runs)}
    got = {k: a.label for k, a in arms.items()}
    assert got["best"] == "wire_best"
    assert got["wd"] == "wire_best train.weight_decay=0.002" and got["gain"] == "wire_best model.sender_gain=5"
    # 54 characters, 42 with the keys' last parts: numbered (its overrides are in the page's Arms table)
    order = [a.runs[0].path.name for a in group(collect(tmp_path).runs) if a.name == "wire_best"]
    assert got["wd_gain"] == f"wire_best #{order.index('wd_gain') + 1}"
    assert got["m16"] == "wire_best channel.levels=16" and got["plain"] == "M=4"  # levels alone tell it apart
    assert all(len(label) <= MAX_LABEL for label in got.values())


def test_long_labels_name_keys_by_their_last_part_then_are_numbered(tmp_path):
    grid = [(g, wd, b) for g in (10, 5) for wd in (0.001, 0.002) for b in (20, 10)]
    for i, (g, wd, b) in enumerate(grid):
        over = [f"model.sender_gain={g}", f"train.weight_decay={wd}"] + (["model.bias_gain=10"] if b == 10 else [])
        write_run(tmp_path / f"r{i}", compose(over), over)
    arms = group(collect(tmp_path).runs)
    got = {a.runs[0].path.name: a.label for a in arms}
    # three keys tell the eight arms apart: "M=16 sender_gain=10 weight_decay=0.001 bias_gain=20" is 51
    assert sorted(got.values()) == sorted(f"M=16 #{i}" for i in range(1, 9))
    assert [k for k, _ in arms[0].parts] == ["model.bias_gain", "model.sender_gain", "train.weight_decay"]
    for i in range(4):  # two keys: the keys' last parts fit
        shutil.rmtree(tmp_path / f"r{2 * i + 1}")
    got = sorted(a.label for a in group(collect(tmp_path).runs))
    assert got == sorted(f"M=16 sender_gain={g} weight_decay={wd}" for g in (10, 5) for wd in (0.001, 0.002))


def test_arms_of_two_layers_are_named_by_the_layer(tmp_path):
    """GAT and GCN arms also differ in dropout and in keys only the GAT has: the model's name tells them
    apart, written as its override."""
    for model, extra in (("gat", []), ("gcn", ["model.dropout=0.5"])):
        for s in (0, 1):
            over = ["channel=real", f"model.name={model}", *extra, f"seed={s}"]
            write_run(tmp_path / f"{model}{s}", compose(over), over)
    assert sorted(labels(tmp_path)) == ["real model=gat", "real model=gcn"]
