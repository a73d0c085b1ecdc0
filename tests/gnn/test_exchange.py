"""dcomm/gnn/exchange.py: the cut links' symbols as bytes, rebuilt with the shared dither, and their
gradients back; two ranks in two threads of this process, over gloo on 127.0.0.1."""

from __future__ import annotations

import pytest
import torch

from dcomm.channels import DiscreteChannel, RealChannel
from dcomm.gnn.exchange import CutExchange, CutLinks, pack, unpack, wire_dtype

OWNER = torch.tensor([0, 0, 1, 1, 0])
SRC = torch.tensor([0, 2, 1, 3, 1, 4, 2, 4])
DST = torch.tensor([2, 0, 0, 1, 3, 0, 3, 2])


def test_packed_symbols_take_the_smallest_type_and_come_back():
    for levels, dtype in ((4, torch.uint8), (256, torch.uint8), (1000, torch.int16), (1 << 16, torch.int32)):
        channel = DiscreteChannel(levels)
        k = torch.randint(levels, (5, 3))
        data = pack(channel, k)
        assert wire_dtype(channel) == dtype and data.dtype == torch.uint8
        assert data.numel() == 15 * torch.empty(0, dtype=dtype).element_size()
        assert torch.equal(unpack(channel, data, (5, 3)), k)
    values = torch.randn(4, 2)
    assert pack(RealChannel(), values).numel() == 32 and torch.equal(unpack(RealChannel(), pack(RealChannel(), values),
                                                                             (4, 2)), values)


def test_the_cut_is_the_links_between_two_ranks_in_link_order():
    cut = CutLinks(OWNER, 0, SRC, DST)
    assert {q: r.tolist() for q, r in cut.out_rows.items()} == {1: [0, 4, 7]}  # 0->2, 1->3, 4->2
    assert {q: r.tolist() for q, r in cut.in_rows.items()} == {1: [1, 3]}  # 2->0, 3->1
    assert cut.incoming.tolist() == [1, 3] and cut.links == 8
    assert {q: r.tolist() for q, r in CutLinks(OWNER, 1, SRC, DST).in_rows.items()} == {0: [0, 4, 7]}


@pytest.mark.parametrize("channel", [DiscreteChannel(4), RealChannel()], ids=["M=4", "real"])
def test_each_rank_reads_the_one_process_values_and_the_gradients_sum_to_its_own(gloo_ranks, channel):
    torch.manual_seed(0)
    u = torch.rand(5, 3)
    eps = channel.shared_noise(torch.Size((SRC.numel(), 3)), u.device)  # drawn alike on every rank
    weight = torch.randn(SRC.numel(), 3)
    ref_u = u.clone().requires_grad_()
    ref = channel.transmit_rows(ref_u, SRC, eps)
    (weight * ref.value).sum().backward()

    def work(wire):
        owned = OWNER == wire.rank
        mine = (u * owned.unsqueeze(-1)).requires_grad_()  # the other rank's senders at zero
        sent = channel.transmit_rows(mine, SRC, eps)
        value = CutExchange(wire, OWNER, channel, layer=0)(sent, sent.value, SRC, DST)
        into = owned[DST]  # this rank's loss: the links into its nodes
        (weight[into] * value[into]).sum().backward()
        return value.detach(), mine.grad, dict(wire.sent)

    out = gloo_ranks(2, work)
    for rank, (value, grad, sent) in out.items():
        into, owned = OWNER[DST] == rank, OWNER == rank
        assert torch.equal(value[into], ref.value.detach()[into])  # bit for bit, the dither shared
        assert torch.allclose(grad[owned], ref_u.grad[owned], atol=1e-6)
    item = 1 if channel.alphabet_size else 4
    # rank 0 sends 3 links' messages (3 elements each) and the gradients of the 2 it received; rank 1 the converse
    assert out[0][2] == {(1, "forward"): 3 * 3 * item, (1, "backward"): 2 * 3 * 4}
    assert out[1][2] == {(0, "forward"): 2 * 3 * item, (0, "backward"): 3 * 3 * 4}


def test_one_rank_sends_nothing(gloo_ranks):
    channel = DiscreteChannel(4)
    u = torch.rand(5, 3, requires_grad=True)
    sent = channel.transmit_rows(u, SRC)
    value = gloo_ranks(1, lambda wire: CutExchange(wire, torch.zeros(5, dtype=torch.long), channel, 0)(
        sent, sent.value, SRC, DST))[0]
    assert value is sent.value
