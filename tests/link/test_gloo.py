"""dcomm/link/gloo.py: one run's ranks over gloo on 127.0.0.1 (two threads of this process), the bytes counted."""

from __future__ import annotations

import pytest
import torch

from dcomm.link.gloo import GlooWire, gloo_failure


def test_ranks_meet_exchange_bytes_sum_and_take_rank_0s_commands(gloo_ranks):
    def work(wire: GlooWire):
        peer = 1 - wire.rank
        out = torch.empty(3 + peer, dtype=torch.uint8)
        works = [wire.send(torch.full((3 + wire.rank,), 7 + wire.rank, dtype=torch.uint8), peer, 5, "forward"),
                 wire.recv(out, peer, 5, "forward")]
        for w in works:
            w.wait()
        total = wire.allreduce_(torch.tensor([1.5 * (wire.rank + 1)]))
        cmd = wire.broadcast_object(("train", {"epoch": 3}) if wire.rank == 0 else None)
        return out.tolist(), float(total), cmd, wire.bytes()

    out = gloo_ranks(2, work)
    assert out[0][:3] == ([8, 8, 8, 8], 4.5, ("train", {"epoch": 3}))
    assert out[1][:3] == ([7, 7, 7], 4.5, ("train", {"epoch": 3}))
    assert out[0][3] == {"forward_0_to_1": 3, "forward_1_to_0": 4}
    assert out[1][3] == {"forward_1_to_0": 4, "forward_0_to_1": 3}


def test_ranks_tell_whether_they_hold_the_same_tensors(gloo_ranks):
    same = torch.arange(6.0).reshape(2, 3)
    out = gloo_ranks(2, lambda wire: (wire.identical([same, torch.ones(2)]),
                                      wire.identical([same, torch.tensor([1.0, 1.0 + wire.rank * 1e-7])])))
    assert out == {0: (True, False), 1: (True, False)}


def test_a_world_of_one_reduces_and_broadcasts_to_itself(tmp_path):
    wire = GlooWire(str(tmp_path / "store"), 0, 1)
    try:
        assert wire.allreduce_(torch.tensor([2.0])).item() == 2.0 and wire.broadcast_object([1]) == [1]
    finally:
        wire.close()
    with pytest.raises(ValueError, match="rank 2 outside a world of 2"):
        GlooWire(str(tmp_path / "other"), 2, 2)


def test_gloos_own_failures_are_told_from_the_callers():
    import torch.distributed as dist

    closed = RuntimeError("[../third_party/gloo/gloo/transport/tcp/pair.cc:553] Connection closed by peer")
    assert gloo_failure(closed) and gloo_failure(dist.DistBackendError("timeout"))
    assert not gloo_failure(RuntimeError("mat1 and mat2 shapes cannot be multiplied"))
