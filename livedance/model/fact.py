"""FACT, the Full-Attention Cross-modal Transformer (Li et al., ICCV 2021), in PyTorch.

Motion (B, motion_frames, 219) and music (B, audio_frames, 35) each get a linear embedding
plus a learned positional embedding and their own transformer; the two token sequences
are concatenated (no positional encoding there) into a deep cross-modal transformer; the
first n_pred output tokens are mapped to the next n_pred motion vectors. Full attention
everywhere, pre-LayerNorm blocks, QKV without bias, GELU (tanh), no final LayerNorm, as
in the reference code. Torch is only needed for training and export.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from livedance.model.config import FactConfig


class Attention(nn.Module):
    def __init__(self, cfg: FactConfig) -> None:
        super().__init__()
        self.heads = cfg.heads
        self.qkv = nn.Linear(cfg.hidden, 3 * cfg.hidden, bias=False)
        self.proj = nn.Linear(cfg.hidden, cfg.hidden)
        self.drop = nn.Dropout(cfg.dropout)
        dim = cfg.hidden if cfg.attention_scale == "hidden" else cfg.head_dim
        self.scale = 1.0 / math.sqrt(dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, t, c = x.shape
        q, k, v = self.qkv(x).view(b, t, 3, self.heads, c // self.heads).permute(2, 0, 3, 1, 4)
        att = torch.softmax((q @ k.transpose(-2, -1)) * self.scale, dim=-1)
        y = (self.drop(att) @ v).transpose(1, 2).reshape(b, t, c)
        return self.drop(self.proj(y))


class Block(nn.Module):
    def __init__(self, cfg: FactConfig) -> None:
        super().__init__()
        self.ln1 = nn.LayerNorm(cfg.hidden)
        self.attn = Attention(cfg)
        self.ln2 = nn.LayerNorm(cfg.hidden)
        self.mlp = nn.Sequential(nn.Linear(cfg.hidden, cfg.ff), nn.GELU(approximate="tanh"),
                                 nn.Linear(cfg.ff, cfg.hidden), nn.Dropout(cfg.dropout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.ln1(x))
        return x + self.mlp(self.ln2(x))


class Encoder(nn.Module):
    """Linear embedding + learned positional embedding + transformer blocks."""

    def __init__(self, cfg: FactConfig, in_dim: int, frames: int, layers: int) -> None:
        super().__init__()
        self.embed = nn.Linear(in_dim, cfg.hidden)
        self.pos = nn.Parameter(torch.zeros(1, frames, cfg.hidden))
        self.blocks = nn.ModuleList(Block(cfg) for _ in range(layers))
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.drop(self.embed(x) + self.pos)
        for blk in self.blocks:
            x = blk(x)
        return x


class FACT(nn.Module):
    def __init__(self, cfg: FactConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.motion = Encoder(cfg, cfg.motion_dim, cfg.motion_frames, cfg.motion_layers)
        self.audio = Encoder(cfg, cfg.audio_dim, cfg.audio_frames, cfg.audio_layers)
        self.cross = nn.ModuleList(Block(cfg) for _ in range(cfg.cross_layers))
        self.head = nn.Linear(cfg.hidden, cfg.motion_dim)
        self.apply(self._init)

    @staticmethod
    def _init(m: nn.Module) -> None:
        if isinstance(m, nn.Linear):
            nn.init.normal_(m.weight, std=0.02)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, Encoder):
            nn.init.normal_(m.pos, std=0.02)

    def forward(self, motion: torch.Tensor, audio: torch.Tensor) -> torch.Tensor:
        """(B, motion_frames, motion_dim), (B, audio_frames, audio_dim) ->
        (B, n_pred, motion_dim): the next n_pred frames (normalised units)."""
        x = torch.cat([self.motion(motion), self.audio(audio)], dim=1)
        for blk in self.cross:
            x = blk(x)
        return self.head(x[:, : self.cfg.n_pred])

    def num_params(self) -> int:
        return sum(p.numel() for p in self.parameters())
