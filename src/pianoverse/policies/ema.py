"""An exponential moving average (EMA) of a policy's weights, used at inference and saved with the weights.

EMA of weights is standard in Diffusion Policy (Chi et al., ``diffusion_policy/model/diffusion/ema_model.py``)
and RP1M's DP-U baseline trains with it, EMA power 0.75 [RP1M-paper App. C; docs/references.md]. The decay
follows Diffusion Policy's warm-up schedule, so early in training the average follows the weights closely::

    k = max(0, n - 1)                   # n = updates before this one
    decay = 0 if k == 0 else clamp(1 - (1 + k / inv_gamma) ** -power, min_decay, max_decay)
    ema = decay * ema + (1 - decay) * weights

The LeRobot way: ``lerobot-train`` calls ``policy.update()`` after every optimiser step when the policy has it
(``lerobot/scripts/lerobot_train.py``, ``update_policy``), which :class:`pianoverse.policies.common.ChunkedPolicyMixin`
forwards to :meth:`WeightsEMA.update`. The averages are buffers of the ``ema`` submodule, so they are in the
state dict (``model.safetensors``, resume), never in the optimiser; :func:`uses_ema_weights` swaps them in for
the duration of ``predict_action_chunk`` when the policy is in eval mode, and back out afterwards.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from typing import Any

import torch
from torch import nn


class WeightsEMA(nn.Module):
    """Shadow copies of a module's parameters (buffers named after them), updated by :meth:`update`."""

    def __init__(
        self,
        params: list[tuple[str, nn.Parameter]],
        power: float,
        max_decay: float,
        min_decay: float = 0.0,
        inv_gamma: float = 1.0,
    ):
        super().__init__()
        if not 0.0 <= min_decay <= max_decay < 1.0:
            raise ValueError(
                f"EMA decays must satisfy 0 <= min_decay <= max_decay < 1, got {min_decay}, {max_decay}"
            )
        if power <= 0 or inv_gamma <= 0:
            raise ValueError(f"EMA power and inv_gamma must be positive, got {power}, {inv_gamma}")
        self.power, self.max_decay, self.min_decay, self.inv_gamma = power, max_decay, min_decay, inv_gamma
        self._keys = [name.replace(".", "__") for name, _ in params]
        self._params = [p for _, p in params]  # a plain list: the policy owns (and registers) them
        for key, p in zip(self._keys, self._params, strict=True):
            self.register_buffer(key, p.detach().clone())
        self.register_buffer("n_updates", torch.zeros((), dtype=torch.long))

    @classmethod
    def for_policy(cls, policy: nn.Module, config: Any) -> WeightsEMA | None:
        """The EMA of every parameter of ``policy`` when ``config.use_ema``, else None."""
        if not getattr(config, "use_ema", False):
            return None
        params = [(n, p) for n, p in policy.named_parameters() if p.requires_grad]
        return cls(params, config.ema_power, config.ema_max_decay, config.ema_min_decay, config.ema_inv_gamma)

    def decay(self, n_updates: int) -> float:
        """The decay of the update that follows ``n_updates`` earlier ones (Diffusion Policy's schedule)."""
        k = max(0, n_updates - 1)
        if k == 0:
            return 0.0
        value = 1.0 - (1.0 + k / self.inv_gamma) ** -self.power
        return max(self.min_decay, min(value, self.max_decay))

    def shadows(self) -> list[torch.Tensor]:
        return [getattr(self, k) for k in self._keys]

    @torch.no_grad()
    def update(self) -> None:
        """``ema = decay * ema + (1 - decay) * weights`` for every parameter (one fused op per dtype)."""
        d = self.decay(int(self.n_updates))
        torch._foreach_lerp_(self.shadows(), [p.detach() for p in self._params], 1.0 - d)
        self.n_updates += 1

    @contextlib.contextmanager
    def swapped_in(self) -> Iterator[None]:
        """The averaged weights in the policy's parameters for the block (tensor swaps, no copies)."""
        shadows = self.shadows()
        for p, s in zip(self._params, shadows, strict=True):
            p.data, s.data = s.data, p.data
        try:
            yield
        finally:
            for p, s in zip(self._params, shadows, strict=True):
                p.data, s.data = s.data, p.data


def uses_ema_weights[F: Callable[..., Any]](fn: F) -> F:
    """Decorate a policy's ``predict_action_chunk``: in eval mode it runs with the EMA weights (if any)."""

    @functools.wraps(fn)
    def wrapper(self: nn.Module, *args: Any, **kwargs: Any) -> Any:
        ema = getattr(self, "ema", None)
        if ema is None or self.training:
            return fn(self, *args, **kwargs)
        with ema.swapped_in():
            return fn(self, *args, **kwargs)

    return wrapper  # type: ignore[return-value]
