"""What every communicating RL policy shares: the action distribution that carries the message's
log-probability (RCL), and the collector's view of an actor that draws its noise anew each step.

Replay: whatever randomness the channel used (the dither ``eps`` of the discrete channel, the bits
of the Bernoulli channel, the Gumbel noise) is written to ``("agents", "msg_noise")`` at collection
time. When that key is present the channel is fed the stored noise (``channel(u, eps=...)``), so the
loss recomputes the message value bit for bit; :class:`FreshNoise` wraps the actor for the
collector and drops a stale key (carried over by TorchRL's ``step_mdp``) before each step.

Channels without a gradient (RCL): the message log-probability ``log p(b_i | o_i)`` is written to
``("agents", "msg_log_prob")`` and added to the action log-probability by
:class:`MessageCategorical`, so TorchRL's policy-gradient losses train the sender with the same
advantage as the action (REINFORCE on the joint ``(action, message)``).
"""

from __future__ import annotations

from typing import Any, Optional

from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor
from torch.distributions import Categorical

from dcomm.rl.keys import LOGITS, MESSAGE, OBS, RECEIVED, REPLAYED_KEYS


class MessageCategorical(Categorical):
    """Categorical over actions whose ``log_prob`` adds the message log-probability (RCL).

    ``msg_log_prob`` (``(...)``, the batch shape) is constant in the action, so sampling, the mode
    and the entropy are those of the action distribution; only the score function gains the
    message term. For channels with a differentiable (or no) message it is zero.
    """

    def __init__(self, logits: Tensor, msg_log_prob: Tensor | None = None, validate_args: bool | None = None):
        super().__init__(logits=logits, validate_args=validate_args)
        self.msg_log_prob = msg_log_prob

    def log_prob(self, value: Tensor) -> Tensor:
        lp = super().log_prob(value)
        return lp if self.msg_log_prob is None else lp + self.msg_log_prob

    @property
    def deterministic_sample(self) -> Tensor:
        return self.mode


class CommAgent(TensorDictModuleBase):
    """A communicating policy: :meth:`speak` (features and message head of the observations), its
    :class:`~dcomm.rl.comm.Communication` at ``comm`` (encode, channel, decode, route), then :meth:`act`
    (action logits of the features and what each agent received). Execution calls the two halves
    apart (:class:`dcomm.deploy.agent.AgentEnd`); a subclass sets ``comm`` and implements both."""

    comm: Any

    def speak(self, obs: Tensor, index: Optional[int] = None) -> tuple[Tensor, Tensor]:
        raise NotImplementedError

    def act(self, h: Tensor, received: Tensor, index: Optional[int] = None) -> Tensor:
        raise NotImplementedError

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        h, a = self.speak(tensordict.get(OBS))
        tensordict.set(MESSAGE, a)
        self.comm(tensordict)
        tensordict.set(LOGITS, self.act(h, tensordict.get(RECEIVED)))
        return tensordict


class FreshNoise(TensorDictModuleBase):
    """The collector's view of the actor: drops any stored ``msg_noise`` and ``msg_intact`` (the
    channel's and the faults' draws) so each step draws anew."""

    def __init__(self, actor: TensorDictModuleBase) -> None:
        super().__init__()
        self.actor = actor
        self.in_keys = [k for k in actor.in_keys if k not in REPLAYED_KEYS]
        self.out_keys = list(actor.out_keys)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict = tensordict.exclude(*REPLAYED_KEYS)
        return self.actor(tensordict)


__all__ = ["CommAgent", "FreshNoise", "MessageCategorical"]
