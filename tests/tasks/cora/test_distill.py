"""Distillation (``teacher=real``, :mod:`dcomm.tasks.cora.distill`): the term's numerics, the teacher as
the run it names (bit for bit), the cache, the random state left alone, the config's rules."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from dcomm.checkpoint import MODEL_FILE, load_checkpoint
from dcomm.config import ConfigError, effective_config
from dcomm.runner import config_dicts, run
from dcomm.tasks.cora import distill
from dcomm.tasks.cora.task import CoraTask, eval_logits, train_selected

# 2-head GATs, the student's and the teacher's: the checks do not depend on the head count
TEACHER = 'teacher.overrides=["channel=real","train.epochs=6","train.log_every=0","model.heads=2"]'


@pytest.fixture(scope="module")
def data_root(tmp_path_factory):
    """One data root (processed Cora, the teachers' cache) for the module's tests."""
    return tmp_path_factory.mktemp("distill")


@pytest.fixture
def objs(compose, seed_dir, data_root):
    return lambda *overrides: compose("train.log_every=0", "model.heads=2", f"data.seed_dir={seed_dir}",
                                      f"data.root={data_root}", *overrides)


def test_distill_loss_is_scaled_kl():
    torch.manual_seed(0)
    logits, other = torch.randn(5, 3, requires_grad=True), torch.randn(5, 3)
    target = F.softmax(other / 2, -1)
    q = F.softmax(logits / 2, -1)
    expected = 4 * (target * (target.log() - q.log())).sum(-1).mean()
    value = distill.distill_loss(logits, target, 2.0)
    assert torch.allclose(value, expected)
    value.backward()  # d/dlogits of T^2 KL = T (q - p) / N
    assert torch.allclose(logits.grad, 2 * (q - target).detach() / 5, atol=1e-6)
    own = F.softmax(logits.detach() / 2, -1)
    assert float(distill.distill_loss(logits.detach(), own, 2.0)) == pytest.approx(0, abs=1e-6)


def test_teacher_is_the_run_it_names_bit_for_bit(tmp_path, objs):
    student = objs("channel.levels=4", "teacher=real", TEACHER)
    teacher = distill.teacher_objects(student, 3)
    assert teacher["channel"].name == "real" and teacher["train"].epochs == 6 and "teacher" not in teacher
    state = torch.get_rng_state()
    trained = distill.teacher_logits(teacher, 3, train_selected)
    assert torch.equal(torch.get_rng_state(), state)  # the student's draws do not depend on the cache
    metrics = run(objs("channel=real", "train.epochs=6"), tmp_path / "real", seed=3)
    assert (trained["val_acc"], trained["test_acc"], trained["best_epoch"]) == \
        (metrics["val_acc"], metrics["test_acc"], metrics["best_epoch"])
    saved = load_checkpoint(tmp_path / "real" / MODEL_FILE, "cora")
    task = CoraTask.from_config(teacher, 3)
    task.model.load_state_dict(saved["model"])
    assert torch.equal(eval_logits(task.model, task.data, task.channel), trained["logits"])


def test_cache_is_reused_and_keyed_on_config_and_seed(objs):
    student = objs("teacher=real", TEACHER)
    first = distill.teacher_logits(distill.teacher_objects(student, 3), 3, train_selected)  # trained by the test above
    again = distill.teacher_logits(distill.teacher_objects(student, 3), 3,
                                   lambda *a: pytest.fail("the cached teacher was retrained"))
    assert torch.equal(first["logits"], again["logits"])
    key = distill.cache_key(distill.teacher_objects(student, 3), 3)
    assert key != distill.cache_key(distill.teacher_objects(student, 4), 4)
    other = objs("teacher=real", 'teacher.overrides=["channel=real","train.epochs=7"]')
    assert key != distill.cache_key(distill.teacher_objects(other, 3), 3)


def test_ensemble_averages_the_teachers_at_the_temperature(objs):
    student = objs("teacher=real", TEACHER, "teacher.ensemble=2", "teacher.temperature=3")
    probs = distill.teacher_probs(student, 3, train_selected)
    each = [distill.teacher_logits(distill.teacher_objects(student, s), s, train_selected)["logits"] for s in (3, 3 + distill.SEED_STRIDE)]
    assert not torch.equal(each[0], each[1])
    assert torch.allclose(probs, (F.softmax(each[0] / 3, -1) + F.softmax(each[1] / 3, -1)) / 2)


def test_student_loss_adds_the_weighted_term(objs):
    student = objs("channel.levels=4", "teacher=real", TEACHER, "teacher.weight=0.5", "train.epochs=3")
    task = CoraTask.from_config(student, 3)
    assert task.fields[-1] == "distill" and task.distill.weight == 0.5
    row = task.train_iteration()
    assert row["loss"] == pytest.approx(row["task_loss"] + 0.5 * row["distill"], rel=1e-5)
    assert row["distill"] > 0


def test_config_rules(objs, compose):
    plain, off = objs(), objs("teacher=real", "teacher.weight=0")
    assert effective_config(config_dicts(off)) == effective_config(config_dicts(plain))
    assert CoraTask.from_config(off, 0).distill is None
    with pytest.raises(ConfigError, match="teacher.overrides"):
        objs("teacher=real", 'teacher.overrides=["seed=3"]')
    with pytest.raises(ConfigError, match="teacher.temperature"):
        objs("teacher=real", "teacher.temperature=0")
    with pytest.raises(ConfigError, match="no teacher"):
        compose("task=gridnav", "teacher=real")


def test_every_teacher_trains_on_the_students_random_split(objs):
    """``task.split.seed=null`` seeds the split by the run: an ensemble's teachers (other seeds) keep the
    student's split, so none has trained on the student's test nodes."""
    student = objs("task.dataset=synthetic", "task.split.kind=random", "task.synthetic.nodes=300", "teacher=real",
                   TEACHER, "teacher.ensemble=2")
    other = distill.teacher_objects(student, 3 + distill.SEED_STRIDE, 3)
    assert other["task"].split.seed == 3 and student["task"].split.seed is None
    assert distill.teacher_objects(student, 3, 3)["task"] == other["task"]
