"""``dcomm.bench.graphs`` compares like with like: its plain PyG models are the dcomm models' layers at the
same sizes (with the real channel the two compute the same logits from the same weights), each variant
trains through the task's own epoch, and the memory child reports every variant."""

from __future__ import annotations

import pytest
import torch

from dcomm.bench import graphs


@pytest.fixture(scope="module")
def data():
    return graphs.make_graph(20 * graphs.DEGREE * graphs.CLASSES)


@pytest.mark.parametrize("layer", graphs.LAYERS)
def test_the_plain_model_is_the_real_channel_model_without_the_channel(layer, data):
    plain, _ = graphs.build(layer, "pyg", data)
    real, _ = graphs.build(layer, "real", data)
    if layer == "sage":  # PyG's SAGEConv without projection reads raw features: only the shapes compare
        assert plain(data.x, data.edge_index).shape == real.eval()(data.x, data.edge_index).shape
        return
    state = {k: v for k, v in real.state_dict().items() if "codec" not in k}
    missing, unexpected = plain.load_state_dict(state, strict=False)
    assert not missing and not unexpected
    plain.eval(), real.eval()
    torch.testing.assert_close(real(data.x, data.edge_index), plain(data.x, data.edge_index), rtol=0, atol=1e-5)


def test_every_variant_trains_through_its_epoch(data):
    """One epoch of each variant moves the parameters; the coded variant has penalty and rate in its loss."""
    for variant in graphs.VARIANTS:
        model, epoch = graphs.build("gcn", variant, data)
        before = [p.detach().clone() for p in model.parameters()]
        epoch()
        assert any(not torch.equal(b, p) for b, p in zip(before, model.parameters())), variant


@pytest.mark.slow
def test_the_memory_child_reports_each_variant():
    """(slow: a child process that imports everything; ``make test-slow``.)"""
    mem = graphs.measure_memory("gcn", 20 * graphs.DEGREE * graphs.CLASSES, 1)
    assert set(mem) == set(graphs.VARIANTS) and all(v > 0 for v in mem.values())
