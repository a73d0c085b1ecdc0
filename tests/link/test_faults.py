"""Link faults (``dcomm.link.faults``): the config's one-line errors, flip and erasure rates, delay, seeding,
and randomized fault injection over 10,000 streams: no crash, and no desync past the corrupted message."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from dcomm.channels import CHANNELS
from dcomm.config import effective_config
from dcomm.link.faults import FaultConfig, LinkFaults, link_seed
from dcomm.link.frames import pack_many, unpack


@pytest.mark.parametrize("kwargs, message", [
    ({"flip": 1.5}, "faults.flip must lie in [0, 1], got 1.5"),
    ({"erase": -0.1}, "faults.erase must lie in [0, 1], got -0.1"),
    ({"flip": 0.1, "flip_01": 0.1}, "set either faults.flip (symmetric) or faults.flip_01"),
    ({"delay": -1}, "faults.delay must be an integer in 0..255"),
    ({"delay": 1.5}, "faults.delay must be an integer"),
    ({"hold": "yes"}, "faults.hold must be true or false, got 'yes'"),
])
def test_bad_fault_configs_are_one_line_errors(kwargs, message):
    with pytest.raises(ValueError) as exc:
        FaultConfig(**kwargs)
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_a_perfect_link_drops_out_of_the_effective_config():
    none = {"name": "none", "flip": 0.0, "flip_01": 0.0, "flip_10": 0.0, "erase": 0.0, "delay": 0}
    assert "faults" not in effective_config({"faults": none})
    bsc = {**none, "name": "bsc", "flip": 0.05}
    assert effective_config({"faults": bsc})["faults"] == {k: v for k, v in bsc.items() if k != "name"}
    assert effective_config({"faults": {**bsc, "hold": False}})["faults"] == {k: v for k, v in bsc.items() if k != "name"}
    assert "faults" not in effective_config({"faults": {**none, "hold": True}})  # nothing to hold on a perfect link
    assert FaultConfig(erase=0.1, hold=True).label() == "erase=0.1, receiver holds"


def _sigma_ok(count: int, trials: int, p: float) -> bool:
    return abs(count - trials * p) <= 5 * math.sqrt(trials * p * (1 - p)) + 1


def test_flips_have_their_rates_in_each_direction_and_erasures_theirs():
    faults = LinkFaults(FaultConfig(flip_01=0.10, flip_10=0.05, erase=0.2), seed=3)
    zeros, ones = [bytes(50)] * 400, [b"\xff" * 50] * 400
    out = faults.corrupt(zeros + ones)
    arrived = [(i, f) for i, f in enumerate(out) if f]
    assert _sigma_ok(800 - len(arrived), 800, 0.2)
    bits0 = np.concatenate([np.unpackbits(np.frombuffer(f, np.uint8)) for i, f in arrived if i < 400])
    bits1 = np.concatenate([np.unpackbits(np.frombuffer(f, np.uint8)) for i, f in arrived if i >= 400])
    assert _sigma_ok(int(bits0.sum()), bits0.size, 0.10)
    assert _sigma_ok(int((1 - bits1).sum()), bits1.size, 0.05)
    assert all(len(f) == 50 for _, f in arrived)  # flips never change a frame's length


def test_delay_delivers_each_slot_late_and_the_same_seed_repeats_the_faults():
    link = LinkFaults(FaultConfig(delay=2), seed=0)
    slots = [[bytes((t, e)) for e in range(3)] for t in range(5)]
    arrived = [link(s) for s in slots]
    assert arrived[:2] == [[b""] * 3] * 2 and arrived[2:] == slots[:3]
    cfg = FaultConfig(flip=0.05, erase=0.1)
    frames = [bytes(range(20))] * 200
    a, b = LinkFaults(cfg, link_seed(4, 2, 0, 1)), LinkFaults(cfg, link_seed(4, 2, 0, 1))
    c = LinkFaults(cfg, link_seed(4, 2, 1, 0))
    assert a(frames) == b(frames) and a(frames) != c(frames)


CHANNELS_UNDER_TEST = [("discrete", {"levels": 16}), ("bernoulli", {"bits": 40}), ("real", {}), ("gumbel", {"levels": 8})]
FAULTS_UNDER_TEST = [FaultConfig(flip=0.01), FaultConfig(flip=0.05), FaultConfig(flip=0.1),
                     FaultConfig(flip_01=0.10, flip_10=0.05), FaultConfig(erase=0.3, flip=0.02),
                     FaultConfig(flip=0.05, delay=1)]


def test_randomized_fault_injection_never_crashes_or_desyncs():
    """10,080 streams (one per env slot of a link), 12 slots each: every frame that arrives intact
    decodes to exactly the message of the slot it was sent in; a broken frame costs only itself."""
    streams, slots, n = 420, 12, 6
    total, checked, broken, undetected = 0, 0, 0, 0
    rng = torch.Generator().manual_seed(0)
    for c, (name, kwargs) in enumerate(CHANNELS_UNDER_TEST):
        ch = CHANNELS.build(CHANNELS[name].config(**kwargs))
        for f, cfg in enumerate(FAULTS_UNDER_TEST):
            link = LinkFaults(cfg, link_seed(0, c, f))
            u = ch.unit_to_input(torch.rand(slots, streams, n, generator=rng))
            sent = [ch(u[t]).sent for t in range(slots)]
            frames = [pack_many(ch, t, sent[t]) for t in range(slots)]
            for t in range(slots):
                for e, frame in enumerate(link(frames[t])):
                    got = unpack(ch, frame, n, t)  # must never raise
                    origin = t - cfg.delay
                    if origin < 0:
                        assert frame == b"" and got is None
                        continue
                    intact = frame == frames[origin][e]
                    if intact:  # decoded exactly, with the dither of the slot it was sent in
                        checked += 1
                        assert got is not None and got[0] == origin
                        assert torch.equal(got[1].to(sent[origin].dtype), sent[origin][e].reshape(-1))
                    elif got is None:
                        broken += 1
                    else:  # a broken frame the check missed: it costs at most its own message
                        undetected += 1
            total += streams
    assert total >= 10_000 and checked > 10_000 and broken > 50_000, (total, checked, broken)
    assert undetected <= 5  # CRC-16 misses about 1 in 65,536 broken frames
