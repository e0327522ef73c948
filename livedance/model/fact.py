"""FACT, the Full-Attention Cross-modal Transformer (Li et al., ICCV 2021), in PyTorch.

Motion (B, motion_frames, 219) and music (B, audio_frames, 35) each get a linear embedding
plus a learned positional embedding and their own transformer; the two token sequences
are concatenated (no positional encoding there) into a deep cross-modal transformer; the
first n_pred output tokens are mapped to the next n_pred motion vectors. Full attention
everywhere, pre-LayerNorm blocks, QKV without bias, GELU (tanh), no final LayerNorm, as
in the reference code. Torch is only needed for training and export.

Options beyond the paper (FactConfig): frames stacked per token (a 30 Hz transformer on
60 Hz data), a style embedding, a vigour input, several hypotheses per step, the dancer's
own frame (`relative`), and `FactIO`, the raw-in/raw-out wrapper that training and the
exported graph share: normalisation, the dancer's frame, and the choice among hypotheses.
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

    def forward(self, x: torch.Tensor, n_out: int | None = None) -> torch.Tensor:
        """(B, T, C) -> (B, T, C); with `n_out`, only the first n_out tokens' outputs
        (their queries against the keys and values of all T tokens) -> (B, n_out, C)."""
        b, t, c = x.shape
        q, k, v = self.qkv(x).view(b, t, 3, self.heads, c // self.heads).permute(2, 0, 3, 1, 4)
        if n_out is not None:
            # The projection stays one whole MatMul (the file's weight layout, which
            # import_onnx reads back); only the unused queries' rows go.
            q, t = q[:, :, :n_out], n_out
        att = torch.softmax((q @ k.transpose(-2, -1)) * self.scale, dim=-1)
        y = (self.drop(att) @ v).transpose(1, 2).reshape(b, t, c)
        return self.drop(self.proj(y))


class Block(nn.Module):
    def __init__(self, cfg: FactConfig) -> None:
        super().__init__()
        self.ln1 = nn.LayerNorm(cfg.hidden)
        self.attn = Attention(cfg)
        self.ln2 = nn.LayerNorm(cfg.hidden)
        self.mlp = nn.Sequential(
            nn.Linear(cfg.hidden, cfg.ff),
            nn.GELU(approximate="tanh"),
            nn.Linear(cfg.ff, cfg.hidden),
            nn.Dropout(cfg.dropout),
        )

    def forward(self, x: torch.Tensor, n_out: int | None = None) -> torch.Tensor:
        """(B, T, C) -> (B, T, C), or only the first `n_out` tokens' outputs (every token
        still a key and a value): the same numbers for those tokens, a fraction of the
        work when n_out << T."""
        if n_out is None:
            x = x + self.attn(self.ln1(x))
        else:
            x = x[:, :n_out] + self.attn(self.ln1(x), n_out)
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
        k = cfg.frames_per_token
        self.motion = Encoder(cfg, cfg.motion_dim * k, cfg.motion_frames // k, cfg.motion_layers)
        self.audio = Encoder(cfg, cfg.audio_dim * k, cfg.audio_frames // k, cfg.audio_layers)
        self.style = nn.Embedding(len(cfg.styles), cfg.hidden) if cfg.styles else None
        self.vigour = nn.Linear(1, cfg.hidden) if cfg.vigour else None
        self.cross = nn.ModuleList(Block(cfg) for _ in range(cfg.cross_layers))
        self.head = nn.Linear(cfg.hidden, cfg.motion_dim * k * cfg.hypotheses)
        self.apply(self._init)
        if cfg.relative:  # predicts changes: an untrained head (nearly) holds the last
            # frame; not exactly zero, so winner-takes-all can tell the hypotheses apart
            nn.init.normal_(self.head.weight, std=1e-3)
        if self.vigour is not None:  # starts without effect: a fine-tune begins as the old dance
            nn.init.zeros_(self.vigour.weight)

    @staticmethod
    def _init(m: nn.Module) -> None:
        if isinstance(m, nn.Linear):
            nn.init.normal_(m.weight, std=0.02)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, Encoder):
            nn.init.normal_(m.pos, std=0.02)
        elif isinstance(m, nn.Embedding):
            nn.init.normal_(m.weight, std=0.02)

    def forward(
        self,
        motion: torch.Tensor,
        audio: torch.Tensor,
        style: torch.Tensor | None = None,
        vigour: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(B, motion_frames, motion_dim), (B or 1, audio_frames, audio_dim) [, (B,) style
        index] [, (B,) vigour] -> (B, n_pred, motion_dim): the next n_pred frames
        (normalised); with several hypotheses (B, hypotheses, n_pred, motion_dim). Audio
        of batch 1 is music every row hears (a crew): its encoder runs once."""
        cfg = self.cfg
        k = cfg.frames_per_token
        b = motion.shape[0]
        music = self.audio(audio.reshape(audio.shape[0], cfg.audio_frames // k, -1))
        x = torch.cat(
            [
                self.motion(motion.reshape(b, cfg.motion_frames // k, -1)),
                # Broadcast after the encoder (a view when the batches are equal); the
                # style and vigour below are added per motion row.
                music.expand(b, -1, -1),
            ],
            dim=1,
        )
        if self.style is not None:
            if style is None:
                style = torch.zeros(b, dtype=torch.long, device=motion.device)
            x = x + self.style(style)[:, None]
        if self.vigour is not None:
            if vigour is None:
                vigour = torch.zeros(b, device=motion.device)
            x = x + self.vigour(vigour[:, None].to(x.dtype))[:, None]
        h, t = cfg.hypotheses, cfg.n_pred // k
        last = len(self.cross) - 1
        for i, blk in enumerate(self.cross):
            # The head reads only the first t tokens, so the last block computes only
            # theirs (exact; a quarter of its work remains at 20 of 360 tokens). Training
            # keeps the full block: the same numbers, and the same dropout draws.
            x = blk(x, t if i == last and not self.training else None)
        # The paper's head: the first output positions (those of the oldest motion tokens).
        out = self.head(x[:, :t])  # per token: hypotheses x frames_per_token x dim
        if h == 1:
            out = out.reshape(b, cfg.n_pred, cfg.motion_dim)
        else:
            out = out.reshape(b, t, h, k, cfg.motion_dim).permute(0, 2, 1, 3, 4)
            out = out.reshape(b, h, cfg.n_pred, cfg.motion_dim)
        return out

    def num_params(self) -> int:
        return sum(p.numel() for p in self.parameters())


# An `absolute_root` model's root height and rotation (motion vector dims 1 and 3..11):
# predicted as values, their offset from the last input frame fading over ROOT_FADE frames.
ROOT_DIMS = [1, *range(3, 12)]
ROOT_FADE = 10


def dancer_frame(ref: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """Where a motion vector (..., 219) stands and faces: (cos, sin) of the pelvis's yaw
    about +y (its facing, root rotation column 2, as `engine.shaping.heading`) and its x, z
    on the floor, each (..., 1), to broadcast over a window's frames."""
    fx, fz = ref[..., 5:6], ref[..., 11:12]
    norm = torch.sqrt(fx * fx + fz * fz + 1e-8)  # (a pelvis facing straight up: yaw 0)
    return fz / norm, fx / norm, ref[..., 0:1], ref[..., 2:3]


def to_dancer(x: torch.Tensor, frame: tuple[torch.Tensor, ...]) -> torch.Tensor:
    """World motion vectors (B, T, 219) -> the dancer's frame `frame` (`dancer_frame` of
    a (B, 1, 219) reference): the floor position taken out and the facing turned to +z.
    Only the root translation and rotation change (the joints' rotations are local)."""
    c, s, ox, oz = frame
    tx, ty, tz = x[..., 0:1] - ox, x[..., 1:2], x[..., 2:3] - oz
    r0, r1, r2 = x[..., 3:6], x[..., 6:9], x[..., 9:12]  # the root rotation's rows
    return torch.cat(
        [c * tx - s * tz, ty, s * tx + c * tz, c * r0 - s * r2, r1, s * r0 + c * r2, x[..., 12:]],
        dim=-1,
    )


def from_dancer(x: torch.Tensor, frame: tuple[torch.Tensor, ...]) -> torch.Tensor:
    """The inverse of `to_dancer`: the dancer's frame back to the world."""
    c, s, ox, oz = frame
    tx, ty, tz = x[..., 0:1], x[..., 1:2], x[..., 2:3]
    r0, r1, r2 = x[..., 3:6], x[..., 6:9], x[..., 9:12]
    return torch.cat(
        [
            c * tx + s * tz + ox,
            ty,
            -s * tx + c * tz + oz,
            c * r0 + s * r2,
            r1,
            -s * r0 + c * r2,
            x[..., 12:],
        ],
        dim=-1,
    )


def velocity_scale(velocity_std: torch.Tensor) -> torch.Tensor:
    """Each dimension's unit of frame-to-frame change: its own spread, but no smaller than
    the median one's (dims that barely move would otherwise weigh most)."""
    return torch.maximum(velocity_std, velocity_std.median())


def log_motion(x: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """How much raw motion windows (B, T, 219) move: the log of their mean absolute
    frame-to-frame change, each dimension in units of `velocity_scale`, (B,)."""
    step = x[:, 1:] - x[:, :-1]  # not torch.diff: ONNX has no such operator
    return torch.log((step.abs() / scale).mean(dim=(1, 2)) + 1e-3)


class FactIO(nn.Module):
    """Raw motion vectors and raw features in, raw motion vectors out: normalisation,
    FACT, and back. Training computes its loss in the normalised space (`inputs`,
    `targets`); the exported graph is this module."""

    # buffers (register_buffer below), declared for the type checker
    motion_mean: torch.Tensor
    motion_std: torch.Tensor
    audio_mean: torch.Tensor
    audio_std: torch.Tensor
    velocity_std: torch.Tensor
    velocity_scale: torch.Tensor  # (derived from velocity_std, not saved)
    root_mask: torch.Tensor  # (an absolute_root model: its root dims, and their fade)
    root_fade: torch.Tensor
    pull_ramp: torch.Tensor  # (a model with a pull: its share at each forecast frame)
    vigour_mean: torch.Tensor  # (a model with a vigour input)
    vigour_std: torch.Tensor

    def __init__(self, model: FACT, norm: dict) -> None:
        super().__init__()
        self.model = model
        for k, v in norm.items():
            self.register_buffer(k, torch.as_tensor(v, dtype=torch.float32).clone())
        if model.cfg.pull:  # the pull's ramp over the forecast (`continued`)
            n = model.cfg.n_pred
            ramp = torch.arange(1, n + 1, dtype=torch.float32)[:, None] / n
            self.register_buffer("pull_ramp", model.cfg.pull * ramp, persistent=False)
        if model.cfg.absolute_root or model.cfg.absolute_pose:  # constants of `continued`
            root = torch.zeros(model.cfg.motion_dim)
            root[slice(None) if model.cfg.absolute_pose else ROOT_DIMS] = 1.0
            t = torch.arange(1, model.cfg.n_pred + 1, dtype=torch.float32) / (ROOT_FADE + 1)
            fade = torch.clamp(1.0 - t, 0.0)
            fade = fade * fade * (3.0 - 2.0 * fade)  # smoothstep, 1 -> 0
            self.register_buffer("root_mask", root, persistent=False)
            self.register_buffer("root_fade", fade[:, None], persistent=False)
        if "velocity_std" in norm:  # a constant of the graph (ONNX has no median)
            self.register_buffer(
                "velocity_scale", velocity_scale(self.velocity_std), persistent=False
            )

    def inputs(self, motion: torch.Tensor, audio: torch.Tensor) -> tuple:
        """Normalised (motion, music) windows; a `relative` model's motion already in the
        dancer's frame (`to_dancer`)."""
        return (
            (motion - self.motion_mean) / self.motion_std,
            (audio - self.audio_mean) / self.audio_std,
        )

    def targets(self, y: torch.Tensor) -> torch.Tensor:
        return (y - self.motion_mean) / self.motion_std

    def outputs(self, pred: torch.Tensor) -> torch.Tensor:
        return pred * self.motion_std + self.motion_mean

    def vigour_of(self, x: torch.Tensor) -> torch.Tensor:
        """The vigour (standard score) of raw motion windows (B, T, 219) against the
        training windows' (`vigour_mean` / `vigour_std` of the normalisation)."""
        return (log_motion(x, self.velocity_scale) - self.vigour_mean) / self.vigour_std

    def forward(
        self,
        motion: torch.Tensor,
        audio: torch.Tensor,
        style: torch.Tensor | None = None,
        vigour: torch.Tensor | None = None,
    ) -> torch.Tensor:
        if not self.model.cfg.relative:
            m, a = self.inputs(motion, audio)
            out = self.model(m, a, style, vigour)
            if self.model.cfg.hypotheses == 1:
                return self.outputs(out)
            return self.choose(motion, self.outputs(out), vigour)
        # In the dancer's frame at the last input frame, as changes from that frame: the
        # network neither copies where the dancer stands and faces nor its pose, and a
        # head that outputs nothing holds the last frame (no jump).
        frame = dancer_frame(motion[:, -1:])
        mc = to_dancer(motion, frame)
        m, a = self.inputs(mc, audio)
        out = self.continued(self.model(m, a, style, vigour), m)
        if self.model.cfg.hypotheses == 1:
            return from_dancer(self.outputs(out), frame)
        picked = self.choose(mc, self.outputs(out), vigour)
        return from_dancer(picked, frame)

    def continued(self, out: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
        """A `relative` model's network output (B, [H,] n, D): changes from the last frame
        of the normalised input window `m`, made poses (normalised), drawn toward the mean
        pose by `pull` (a ramp over the forecast) where the config has one. With `absolute_root`
        the root's height and rotation are values instead, their first frame's offset from
        the last input frame fading out over ROOT_FADE frames: nothing the root gets
        wrong adds up from step to step (a dancer who rose or tilted a little each step
        flew and tumbled within a minute)."""
        base = m[:, -1:]
        if out.dim() == 4:
            base = base[:, None]
        cfg = self.model.cfg
        if not (cfg.absolute_root or cfg.absolute_pose):
            res = out + base
            if cfg.pull:  # toward the mean pose: 0 in normalised units
                res = res - self.pull_ramp * base
            return res
        root, fade = self.root_mask, self.root_fade
        res = out + base * (1.0 - root) + (base - out[..., :1, :]) * fade * root
        if cfg.pull:  # the joints toward the mean pose (the root is a value already)
            res = res - self.pull_ramp * base * (1.0 - root)
        return res

    def choose(
        self, motion: torch.Tensor, hyps: torch.Tensor, vigour: torch.Tensor | None
    ) -> torch.Tensor:
        """The hypothesis (B, H, n, D) -> (B, n, D) whose vigour (joined to the last input
        frame) is nearest the one asked for (0, a typical window, if none)."""
        b, h, n, d = hyps.shape
        last = motion[:, None, -1:].expand(b, h, 1, d)
        joined = torch.cat([last, hyps], dim=2).reshape(b * h, n + 1, d)
        z = self.vigour_of(joined).reshape(b, h)
        want = torch.zeros(b, device=hyps.device) if vigour is None else vigour
        pick = torch.argmin((z - want[:, None].to(z.dtype)).abs(), dim=1)
        return hyps[torch.arange(b, device=hyps.device), pick]
