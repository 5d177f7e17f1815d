"""Chi et al. (Diffusion Policy, RSS 2023) conditional 1-D temporal U-Net with FiLM conditioning.

Re-implemented from the paper's reference code (``ConditionalUnet1D``): conv residual blocks whose features are
scaled and shifted (FiLM) by a global conditioning vector = [time embedding, flattened observation window].
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from pianoverse.policies.common import SinusoidalPosEmb


class Conv1dBlock(nn.Sequential):
    """Conv1d -> GroupNorm -> Mish."""

    def __init__(self, c_in: int, c_out: int, kernel: int, n_groups: int):
        super().__init__(
            nn.Conv1d(c_in, c_out, kernel, padding=kernel // 2), nn.GroupNorm(n_groups, c_out), nn.Mish()
        )


class FiLMResBlock(nn.Module):
    """Two conv blocks; the conditioning predicts a per-channel scale and bias applied after the first."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel: int, n_groups: int):
        super().__init__()
        self.blocks = nn.ModuleList(
            [Conv1dBlock(c_in, c_out, kernel, n_groups), Conv1dBlock(c_out, c_out, kernel, n_groups)]
        )
        self.cond = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.residual = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: Tensor, cond: Tensor) -> Tensor:
        out = self.blocks[0](x)
        scale, bias = self.cond(cond).unsqueeze(-1).chunk(2, dim=1)
        out = self.blocks[1](scale * out + bias)
        return out + self.residual(x)


class ConditionalUnet1D(nn.Module):
    """(B, H, A) noisy action chunk, (B,) time, (B, C) global condition -> (B, H, A).

    ``time_scale`` maps the time input onto the sinusoidal embedding's range: 1000 for flow time in [0, 1],
    1 for integer diffusion steps. H must be divisible by 2 ** (len(down_dims) - 1).
    """

    def __init__(
        self,
        action_dim: int,
        global_cond_dim: int,
        down_dims: Sequence[int] = (256, 512, 1024),
        time_embed_dim: int = 256,
        kernel_size: int = 5,
        n_groups: int = 8,
        time_scale: float = 1.0,
    ):
        super().__init__()
        self.time_mlp = nn.Sequential(
            SinusoidalPosEmb(time_embed_dim, time_scale),
            nn.Linear(time_embed_dim, 4 * time_embed_dim),
            nn.Mish(),
            nn.Linear(4 * time_embed_dim, time_embed_dim),
        )
        cond_dim = time_embed_dim + global_cond_dim
        dims = [action_dim, *down_dims]
        self.down = nn.ModuleList()
        for i, (c_in, c_out) in enumerate(zip(dims[:-1], dims[1:], strict=True)):
            last = i == len(down_dims) - 1
            self.down.append(
                nn.ModuleList(
                    [
                        FiLMResBlock(c_in, c_out, cond_dim, kernel_size, n_groups),
                        FiLMResBlock(c_out, c_out, cond_dim, kernel_size, n_groups),
                        nn.Conv1d(c_out, c_out, 3, 2, 1) if not last else nn.Identity(),
                    ]
                )
            )
        mid = down_dims[-1]
        self.mid = nn.ModuleList(
            [
                FiLMResBlock(mid, mid, cond_dim, kernel_size, n_groups),
                FiLMResBlock(mid, mid, cond_dim, kernel_size, n_groups),
            ]
        )
        self.up = nn.ModuleList()
        rev = list(reversed(down_dims))
        for c_out, c_in in zip(rev[1:], rev[:-1], strict=True):
            self.up.append(
                nn.ModuleList(
                    [
                        FiLMResBlock(2 * c_in, c_out, cond_dim, kernel_size, n_groups),
                        FiLMResBlock(c_out, c_out, cond_dim, kernel_size, n_groups),
                        nn.ConvTranspose1d(c_out, c_out, 4, 2, 1),
                    ]
                )
            )
        self.final = nn.Sequential(
            Conv1dBlock(down_dims[0], down_dims[0], kernel_size, n_groups),
            nn.Conv1d(down_dims[0], action_dim, 1),
        )

    def forward(self, x: Tensor, t: Tensor, global_cond: Tensor) -> Tensor:
        x = x.transpose(1, 2)  # (B, A, H)
        cond = torch.cat([self.time_mlp(t), global_cond], dim=-1)
        skips = []
        for res1, res2, downsample in self.down:
            x = res2(res1(x, cond), cond)
            skips.append(x)
            x = downsample(x)
        for block in self.mid:
            x = block(x, cond)
        for res1, res2, upsample in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = upsample(res2(res1(x, cond), cond))
        return self.final(x).transpose(1, 2)
