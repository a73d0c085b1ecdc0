"""dcomm/gnn/exchange.py: the cut links' messages as the channel's streams, rebuilt with the shared dither, and
their gradients back; two ranks in two threads of this process, over gloo on 127.0.0.1."""

from __future__ import annotations

import pytest
import torch

from dcomm.bits.priors import SymbolPrior
from dcomm.channels import DiscreteChannel, RealChannel
from dcomm.gnn.cut_codec import CutCodec
from dcomm.gnn.exchange import CutExchange, CutLinks

OWNER = torch.tensor([0, 0, 1, 1, 0])
SRC = torch.tensor([0, 2, 1, 3, 1, 4, 2, 4])
DST = torch.tensor([2, 0, 0, 1, 3, 0, 3, 2])


def test_the_cut_is_the_links_between_two_ranks_in_link_order():
    cut = CutLinks(OWNER, 0, SRC, DST)
    assert {q: r.tolist() for q, r in cut.out_rows.items()} == {1: [0, 4, 7]}  # 0->2, 1->3, 4->2
    assert {q: r.tolist() for q, r in cut.in_rows.items()} == {1: [1, 3]}  # 2->0, 3->1
    assert cut.incoming.tolist() == [1, 3] and cut.links == 8
    assert {q: r.tolist() for q, r in CutLinks(OWNER, 1, SRC, DST).in_rows.items()} == {0: [0, 4, 7]}


def _prior() -> SymbolPrior:
    prior = SymbolPrior((3,), 4, decay=0.0)
    prior.fit_counts(torch.tensor([[5.0, 3.0, 1.0, 0.0]] * 3))
    return prior


@pytest.mark.parametrize("channel, prior, wire", [(DiscreteChannel(4), _prior(), "coded"),
                                                  (DiscreteChannel(4), None, "coded"),
                                                  (DiscreteChannel(4), _prior(), "fixed"),
                                                  (RealChannel(), None, "coded"), (RealChannel(), None, "fixed")],
                         ids=["M=4-entropy", "M=4-framed", "M=4-fixed", "real", "real-fixed"])
def test_each_rank_reads_the_one_process_values_and_the_gradients_sum_to_its_own(gloo_ranks, channel, prior, wire):
    torch.manual_seed(0)
    u = torch.rand(5, 3)
    eps = channel.shared_noise(torch.Size((SRC.numel(), 3)), u.device)  # drawn alike on every rank
    weight = torch.randn(SRC.numel(), 3)
    ref_u = u.clone().requires_grad_()
    ref = channel.transmit_rows(ref_u, SRC, eps)
    (weight * ref.value).sum().backward()

    def work(wire_):
        owned = OWNER == wire_.rank
        mine = (u * owned.unsqueeze(-1)).requires_grad_()  # the other rank's senders at zero
        sent = channel.transmit_rows(mine, SRC, eps)
        value = CutExchange(wire_, OWNER, channel, 0, prior, wire)(sent, sent.value, SRC, DST)
        into = owned[DST]  # this rank's loss: the links into its nodes
        (weight[into] * value[into]).sum().backward()
        return value.detach(), mine.grad, dict(wire_.sent)

    out = gloo_ranks(2, work)
    for rank, (value, grad, sent) in out.items():
        into, owned = OWNER[DST] == rank, OWNER == rank
        assert torch.equal(value[into], ref.value.detach()[into])  # bit for bit: the symbols decoded, the dither shared
        assert torch.allclose(grad[owned], ref_u.grad[owned], atol=1e-6)
    # what enters gloo forward is the channel's own stream of the cut links' messages (rank 0 sends links 0, 4, 7
    # to rank 1, rank 1 links 1, 3 to rank 0), preceded by its 4-byte size when its length depends on the symbols;
    # backward, the gradients of the links received (3 float32 each)
    codec = CutCodec(channel, prior, wire)
    for rank, rows, back in ((0, [0, 4, 7], [1, 3]), (1, [1, 3], [0, 4, 7])):
        rows_ = torch.tensor(rows)
        stream = codec.encode(ref.sent.detach().index_select(0, rows_), None if eps is None else eps[rows_])
        if codec.kind == "entropy":
            assert stream.numpy().tobytes() == channel.entropy_compress(ref.sent[rows_], prior.table())
        elif codec.kind == "framed":
            assert stream.numpy().tobytes() == channel.compress(ref.sent[rows_])
        else:
            assert stream.numel() == len(rows) * 3 * (1 if channel.alphabet_size else 4)
        expected = {(1 - rank, "forward"): stream.numel(), (1 - rank, "backward"): len(back) * 3 * 4}
        if codec.sized:
            expected[(1 - rank, "size")] = 4
        assert out[rank][2] == expected


def test_one_rank_sends_nothing(gloo_ranks):
    channel = DiscreteChannel(4)
    u = torch.rand(5, 3, requires_grad=True)
    sent = channel.transmit_rows(u, SRC)
    value = gloo_ranks(1, lambda wire: CutExchange(wire, torch.zeros(5, dtype=torch.long), channel, 0)(
        sent, sent.value, SRC, DST))[0]
    assert value is sent.value
