"""The tensordict keys every multi-agent RL task shares: one agent group, ``"agents"``, and the keys
the communication component (:mod:`dcomm.rl.comm`), the policies and the on-policy update read and write."""

from __future__ import annotations

from typing import Final

GROUP: Final = "agents"

#: who hears whom (:class:`dcomm.rl.topology.Topology`)
TOPOLOGIES: Final[tuple[str, ...]] = ("pairs", "all", "ring", "knearest", "graph")
#: how a receiver reads its senders' messages (:mod:`dcomm.rl.receivers`)
RECEIVERS: Final[tuple[str, ...]] = ("slots", "mean", "attention")
#: drawn at collection, replayed by the loss
REPLAYED: Final[tuple[str, ...]] = ("msg_noise", "msg_intact")


def group_keys(group: str) -> dict[str, tuple[str, str]]:
    """The component's keys in ``group``: message, received, msg_noise, msg_intact, msg_symbols,
    msg_log_prob, msg_bits, position (the agents' positions, read by a topology by position)."""
    names = ("message", "received", "msg_noise", "msg_intact", "msg_symbols", "msg_log_prob", "msg_bits", "position")
    return {name: (group, name) for name in names}


OBS: Final = (GROUP, "observation")
LOGITS: Final = (GROUP, "logits")
ACTION: Final = (GROUP, "action")
VALUE: Final = (GROUP, "state_value")
_COMM = group_keys(GROUP)
MESSAGE: Final = _COMM["message"]
RECEIVED: Final = _COMM["received"]
MSG_LOG_PROB: Final = _COMM["msg_log_prob"]
MSG_NOISE: Final = _COMM["msg_noise"]
MSG_BITS: Final = _COMM["msg_bits"]
MSG_SYMBOLS: Final = _COMM["msg_symbols"]
POSITION: Final = _COMM["position"]
REPLAYED_KEYS: Final = tuple(_COMM[name] for name in REPLAYED)
#: what TorchRL's GAE and losses read, in the group
LOSS_KEYS: Final = dict(reward=(GROUP, "reward"), done=(GROUP, "done"), terminated=(GROUP, "terminated"), value=VALUE,
                        advantage=(GROUP, "advantage"), value_target=(GROUP, "value_target"))

__all__ = ["ACTION", "GROUP", "LOGITS", "LOSS_KEYS", "MESSAGE", "MSG_BITS", "MSG_LOG_PROB", "MSG_NOISE", "MSG_SYMBOLS",
           "OBS", "POSITION", "RECEIVED", "RECEIVERS", "REPLAYED", "REPLAYED_KEYS", "TOPOLOGIES", "VALUE", "group_keys"]
