"""The training loop: AdamW with warmup and cosine decay, L2 on the predicted frames,
periodic validation, checkpoints, resume, seeds, CPU/CUDA, and DistributedDataParallel
under torchrun (each rank draws its own windows; rank 0 validates and writes).

Against exposure bias (trained on real windows, run on its own output, an autoregressive
regressor calms down): the input window is noised, and a batch may first roll the model
out for up to `rollout` steps of `rollout_stride` frames on its own (projected) output,
without gradients, before the trained step predicts the real continuation from a window
that ends in the model's own frames (scheduled sampling). A velocity term keeps the
predicted speed, which plain L2 on poses lets drift toward the mean; a speed term
matches how much each dimension moves over the predicted window (the mean absolute
frame difference), which does not care when in the window it moves: where the timing of
a move is uncertain, L2 (on poses or differences) is least when the model averages the
possible moves into a still one, and this term is not.

A run folder holds: config.toml (the model preset), norm.npz (normalisation),
checkpoint.pt (latest), best.pt (lowest validation loss), log.jsonl (one line per
report), cache/ (music features).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from livedance.errors import InputError
from livedance.model.config import FactConfig
from livedance.model.fact import (
    FACT,
    FactIO,
    dancer_frame,
    log_motion,
    to_dancer,
    velocity_scale,
)
from livedance.train.data import WindowSampler, load_pairs
from livedance.train.options import TrainOptions

VIGOUR_KEYS = ("velocity_std", "vigour_mean", "vigour_std")  # the norm's vigour scale
VIGOUR_LR = 20.0  # the vigour layer's learning rate over the base rate
# Winner-takes-all, relaxed: the hypothesis nearest the real future takes 1 - WTA_EPS of
# the loss, the others share WTA_EPS (so none is left untrained far from the data).
WTA_EPS = 0.05
HEAD_SPLIT_NOISE = 1e-3  # hypotheses copied from a one-future head start this far apart
# Fine-tuning onto new data: a dimension that spreads more than this many times wider in
# the new data than in the init model's was near constant there (a joint the old dancer
# held still): its input weights start at zero, not scaled up to match.
RENORM_MAX = 4.0


def _dist() -> tuple[int, int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not torch.distributed.is_initialized():
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        torch.distributed.init_process_group(backend)
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    return rank, world, local


def _device(name: str, local_rank: int) -> torch.device:
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        if not torch.cuda.is_available():
            raise InputError("--device cuda: no CUDA device is available")
        return torch.device("cuda", local_rank)
    return torch.device(name)


def save_checkpoint(
    path: Path,
    model: torch.nn.Module,
    opt: torch.optim.Optimizer,
    step: int,
    cfg: FactConfig,
    norm: dict,
    best: float,
    weights_only: bool = False,
) -> None:
    tmp = path.with_name(path.name + ".partial")
    torch.save(
        {
            "model": model.state_dict(),
            "optimizer": {} if weights_only else opt.state_dict(),
            "step": step,
            "config": cfg.to_dict(),
            "norm": {k: np.asarray(v) for k, v in norm.items()},
            "best_val": best,
            "format": 1,
        },
        tmp,
    )
    tmp.replace(path)  # a crash mid-write never leaves a broken checkpoint


def load_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    if not path.exists():
        raise InputError(f"{path}: no such checkpoint")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds for a damaged file
        raise InputError(f"{path}: not a readable livedance checkpoint ({exc})") from None
    if not isinstance(ck, dict) or "model" not in ck or "config" not in ck:
        raise InputError(f"{path}: not a livedance checkpoint (no model/config)")
    return ck


def model_from_checkpoint(ck: dict) -> FACT:
    model = FACT(FactConfig.from_dict(ck["config"], "checkpoint"))
    model.load_state_dict(ck["model"])
    return model.eval()


def in_frame(cfg: FactConfig, m: torch.Tensor, ref: int) -> torch.Tensor:
    """Raw motion clips (B, L, 219) as the model sees them: a `relative` model's in the
    dancer's frame at clip frame `ref` (the last input frame), a world model's as they are."""
    if not cfg.relative:
        return m
    return to_dancer(m, dancer_frame(m[:, ref : ref + 1]))


def normalization(sampler: WindowSampler, cfg: FactConfig, n: int = 4000) -> dict:
    """Per-dimension mean and std of motion and music over `n` random training windows
    (std floored: constant dims), a `relative` model's in the dancer's frame."""
    m, a, _ = sampler.batch(n)
    mt = in_frame(
        cfg, torch.from_numpy(m[:, : cfg.motion_frames + cfg.n_pred]), cfg.motion_frames - 1
    )
    vel = torch.diff(mt, dim=1).reshape(-1, cfg.motion_dim).numpy()
    flat = mt.reshape(-1, cfg.motion_dim).numpy()
    at = a[:, 0].reshape(-1, cfg.audio_dim)
    return {
        "motion_mean": flat.mean(0).astype(np.float32),
        "motion_std": np.maximum(flat.std(0), 1e-3).astype(np.float32),
        "audio_mean": at.mean(0).astype(np.float32),
        "audio_std": np.maximum(at.std(0), 1e-3).astype(np.float32),
        "velocity_std": np.maximum(vel.std(0), 1e-4).astype(np.float32),
    }


def vigour_stats(sampler: WindowSampler, cfg: FactConfig, norm: dict, n: int = 2000) -> dict:
    """`vigour_mean` / `vigour_std`: the spread of `log_motion` over `n` random training
    continuations (the last input frame and the n_pred predicted ones)."""
    m, _, _ = sampler.batch(n)
    mf = cfg.motion_frames
    z = log_motion(
        in_frame(cfg, torch.from_numpy(m[:, mf - 1 : mf + cfg.n_pred]), 0),
        velocity_scale(torch.as_tensor(norm["velocity_std"])),
    ).numpy()
    return {
        "vigour_mean": np.float32(z.mean()),
        "vigour_std": np.float32(max(float(z.std()), 1e-3)),
    }


def project_rotations(x: torch.Tensor) -> torch.Tensor:
    """Motion vectors with each 3x3 block projected onto the nearest rotation (SVD,
    determinant fixed), as the runtime does before feeding frames back."""
    r = x[..., 3:].reshape(-1, 3, 3)
    u, _, vh = torch.linalg.svd(r)
    d = torch.sign(torch.linalg.det(u @ vh))
    fix = torch.ones_like(u[..., 0])
    fix[:, 2] = d
    rot = (u * fix[:, None, :]) @ vh
    return torch.cat([x[..., :3], rot.reshape(*x.shape[:-1], 216)], dim=-1)


def continuation_weights(n: int, blend: int, device: torch.device) -> torch.Tensor:
    """(n, 1): how much of the window's own last frame's offset from the real one a
    target frame keeps (1 -> 0 along a smoothstep over `blend` frames; 0 from then on)."""
    t = torch.arange(1, n + 1, device=device, dtype=torch.float32) / (blend + 1)
    u = torch.clamp(t, 0.0, 1.0)
    return (1.0 - u * u * (3.0 - 2.0 * u))[:, None]


def clip_loss(
    io: FactIO,
    m: torch.Tensor,
    a: torch.Tensor,
    st: torch.Tensor | None,
    rollout: int,
    stride: int,
    noise: float,
    velocity_weight: float,
    gen: torch.Generator | None = None,
    speed_weight: float = 0.0,
    blend: int = 0,
    report: dict | None = None,
    drift: float = 0.0,
) -> torch.Tensor:
    """The loss on one batch of clips (see the module docstring). A `relative` model's
    target continues the window it was given: the real continuation, in the dancer's
    frame, plus the window's last frame's offset from the real last frame (a self-fed or
    noised window) fading out over `blend` frames. `report`, if given, gets the batch's
    first-frame jump and forecast speed against the target's (normalised units). `drift`
    adds to each clip's window an offset that grows from nothing at its oldest frame to
    a random one (std drawn from U(0, drift), normalised) at its last: a dancer that has
    drifted off the real poses, which the target then brings back over `blend` frames."""
    cfg = io.model.cfg
    mf, n = cfg.motion_frames, cfg.n_pred

    def vigour(r: int) -> torch.Tensor | None:  # the real continuation's, at step r
        s = mf + r * stride
        if not cfg.takes_vigour:
            return None
        return io.vigour_of(in_frame(cfg, m[:, s - 1 : s + n], 0))

    win = m[:, :mf]
    if rollout:
        with torch.no_grad():
            io.eval()
            for r in range(rollout):
                pred = project_rotations(io(win, a[:, r], st, vigour(r))[:, :stride])
                win = torch.cat([win[:, stride:], pred], dim=1)
            io.train()
    start = mf + rollout * stride
    if cfg.relative:
        real = in_frame(cfg, m[:, start - 1 : start + n], 0)  # the real last frame, then n
        mi, ai = io.inputs(in_frame(cfg, win, mf - 1), a[:, rollout])
    else:
        real = m[:, start - 1 : start + n]
        mi, ai = io.inputs(win, a[:, rollout])
    clean_last = mi[:, -1:]
    if noise:
        sd = torch.rand(mi.shape[0], 1, 1, generator=gen, device=mi.device) * noise
        mi = mi + sd * torch.randn(mi.shape, generator=gen, device=mi.device)
    if drift:
        b, t, d = mi.shape
        sd = torch.rand(b, 1, 1, generator=gen, device=mi.device) * drift
        off = sd * torch.randn((b, 1, d), generator=gen, device=mi.device)
        ramp = torch.linspace(0.0, 1.0, t, device=mi.device)[None, :, None]
        mi = mi + off * ramp
    out = io.model(mi, ai, st, vigour(rollout))
    if cfg.hypotheses == 1:
        out = out[:, None]
    y = io.targets(real[:, 1:])  # (B, n, D)
    if cfg.relative:
        out = io.continued(out, mi)
        last = mi[:, -1:]  # the (noised) last frame the forecast continues
        # the window's offset from the real last frame: a self-fed window's, and the noise
        y = y + (last - io.targets(real[:, :1])) * continuation_weights(n, blend, y.device)
    else:
        last = clean_last  # the clean last input frame
    y = y[:, None]  # (B, 1, n, D) against (B, H, n, D)
    per = torch.mean((out - y) ** 2, dim=(2, 3))  # per clip and hypothesis
    if velocity_weight or speed_weight or report is not None:
        last4 = last[:, None]
        v_out = torch.diff(torch.cat([last4.expand(-1, out.shape[1], -1, -1), out], 2), dim=2)
        v_y = torch.diff(torch.cat([last4, y], 2), dim=2)
        # In units of the data's own frame-to-frame spread: per-frame differences are
        # ~100x smaller than poses, so a term in pose units would weigh nothing.
        if hasattr(io, "velocity_std"):  # dims that barely move weigh like the median one
            vs = io.velocity_scale  # a buffer, where the norm has it
            v_out, v_y = v_out * (io.motion_std / vs), v_y * (io.motion_std / vs)
        if velocity_weight:
            per = per + velocity_weight * torch.mean((v_out - v_y) ** 2, dim=(2, 3))
        if speed_weight:
            sp = v_out.abs().mean(2) - v_y.abs().mean(2)  # per clip, hypothesis and dimension
            per = per + speed_weight * torch.mean(sp**2, dim=2)
        if report is not None:
            best = per.argmin(dim=1)
            vb = v_out[torch.arange(out.shape[0], device=out.device), best]
            report["jump"] = float(vb[:, 0].abs().mean() / v_y[:, 0, 0].abs().mean())
            report["speed"] = float(vb.abs().mean() / v_y.abs().mean())
            report["spread"] = float(out.std(dim=1).mean()) if out.shape[1] > 1 else 0.0
    # (one hypothesis: its min and mean are the same, so this is the plain mean)
    return ((1 - WTA_EPS) * per.min(dim=1).values + WTA_EPS * per.mean(dim=1)).mean()


def _lr(step: int, opts: TrainOptions) -> float:
    if step < opts.warmup:
        return opts.lr * (step + 1) / opts.warmup
    p = (step - opts.warmup) / max(1, opts.steps - opts.warmup)
    return opts.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(p, 1.0))))


def _fmt_time(s: float) -> str:
    s = int(s)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def initial_weights(path: str | Path) -> tuple[FactConfig, dict, dict]:
    """Config, state dict and normalisation to fine-tune from: an exported fp32 .onnx
    model or a run's checkpoint (.pt or the run folder)."""
    p = Path(path)
    if p.suffix == ".onnx":
        from livedance.model.export import import_onnx

        return import_onnx(p)
    ck = load_checkpoint(p)
    return FactConfig.from_dict(ck["config"], str(p)), ck["model"], dict(ck["norm"])


def _with_styles(sd: dict, cfg: FactConfig, styles: list[str], hidden: int) -> dict:
    """The initial state dict for a model with `styles`: the init model's style rows
    where it knew the label, zeros for a new one (a new style starts as the old dance)."""
    if not styles:
        return {k: v for k, v in sd.items() if not k.startswith("style.")}
    old = sd.get("style.weight")
    rows = [
        old[cfg.styles.index(s)] if old is not None and s in cfg.styles else torch.zeros(hidden)
        for s in styles
    ]
    return dict(sd, **{"style.weight": torch.stack(rows)})


def _renormalised(sd: dict, cfg: FactConfig, old: dict, new: dict) -> dict:
    """The init model's input embeddings and head re-expressed in the new data's
    normalisation `new` (the old one: `old`), so the model computes what it did: an
    input x_old = (s_new x_new + m_new - m_old) / s_old folds into the embedding's
    weights and bias, an output into the head's. Dimensions that were near constant in
    the old data (RENORM_MAX) lose their input weights instead: scaled up, their new
    spread would swamp the rest of the token."""
    out = {}
    for key in ("motion", "audio"):
        so, sn = old[f"{key}_std"], new[f"{key}_std"]
        mo, mn = old[f"{key}_mean"], new[f"{key}_mean"]
        w, b = sd[f"{key}.embed.weight"], sd[f"{key}.embed.bias"]
        reps = w.shape[1] // so.shape[0]  # frames per token
        scale = torch.as_tensor(np.tile(sn / so, reps), dtype=w.dtype)
        shift = torch.as_tensor(np.tile((mn - mo) / so, reps), dtype=w.dtype)
        keep = (scale <= RENORM_MAX).to(w.dtype)
        out[f"{key}.embed.weight"] = w * (scale * keep)[None]
        out[f"{key}.embed.bias"] = b + w @ (shift * keep)
    so, sn = old["motion_std"], new["motion_std"]
    mo, mn = old["motion_mean"], new["motion_mean"]
    w, b = sd["head.weight"], sd["head.bias"]
    reps = w.shape[0] // so.shape[0]  # hypotheses x frames per token
    ratio = torch.as_tensor(np.tile(so / sn, reps), dtype=w.dtype)
    shift = torch.as_tensor(np.tile((mo - mn) / sn, reps), dtype=w.dtype)
    out["head.weight"] = w * ratio[:, None]
    out["head.bias"] = b * ratio + shift
    return dict(sd, **out)


def _only_names(cfg: FactConfig, names: tuple[str, ...]) -> tuple[set[str], list[int]]:
    """The parameters `--train-only names` picks (a name, or a prefix ending at a dot) and
    the style rows it picks alone ("style.NAME"; [] where the whole embedding learns),
    checked before any data work: the model's names come from a weightless copy."""
    with torch.device("meta"):  # (draws no random numbers: the run's seeds are as before)
        params = {n for n, _ in FACT(cfg).named_parameters()}
    picked: set[str] = set()
    rows: list[int] = []
    for name in names:
        label = name.split(".", 1)[1] if name.startswith("style.") else ""
        if label and label != "weight":
            if label not in cfg.styles:
                raise InputError(
                    f"--train-only {name}: the run's styles are {', '.join(cfg.styles) or 'none'}"
                )
            rows.append(cfg.styles.index(label))
            continue
        hit = {n for n in params if n == name or n.startswith(name.rstrip(".") + ".")}
        if not hit:
            raise InputError(f"--train-only {name}: the model has no such parameter")
        picked |= hit
    if "style.weight" in picked:
        rows = []
    elif rows:
        picked.add("style.weight")
    return picked, rows


def _only(model: FACT, picked: set[str], rows: list[int], groups: list[dict]) -> list:
    """The optimiser's groups with only the `picked` parameters (`_only_names`), the style
    rows outside `rows` kept by zeroing their gradient; the rest frozen. Without weight
    decay: a kept row would decay."""
    params = dict(model.named_parameters())
    for n, p in params.items():
        p.requires_grad_(n in picked)
    if rows:
        w = params["style.weight"]
        keep = torch.zeros(w.shape[0], 1)
        keep[rows] = 1.0
        w.register_hook(lambda g: g * keep.to(g.device, g.dtype))
    out = []
    for g in groups:
        ps = [p for p in g["params"] if p.requires_grad]
        if ps:
            out.append(dict(g, params=ps, weight_decay=0.0))
    return out


def _split_head(sd: dict, old: int, new: int, gen: torch.Generator) -> dict:
    """The head of a model with `new` hypotheses from one with `old`: the first of the old
    hypotheses copied `new` times, a little apart (HEAD_SPLIT_NOISE), so each starts as
    the old dance and winner-takes-all can pull them to different futures."""
    w, b = sd["head.weight"], sd["head.bias"]
    w0, b0 = w[: w.shape[0] // old], b[: b.shape[0] // old]
    noise = torch.randn((new,) + tuple(w0.shape), generator=gen, device=w0.device)
    return {
        "head.weight": (w0[None] + HEAD_SPLIT_NOISE * noise).reshape(-1, w0.shape[1]),
        "head.bias": b0.repeat(new),
    }


def _refold(sd: dict, old: FactConfig, new: FactConfig) -> dict:
    """The weights of a one-frame-per-token model re-expressed for `new.frames_per_token`
    = k frames a token: a token embeds the mean of its k frames' embeddings at the mean of
    their positions, and the head predicts each of a token's k frames as the old head
    predicted its one. The cross-modal stack is unchanged (it sees k times fewer tokens),
    so a fine-tune starts close to the old dance at 60/k Hz."""
    k = new.frames_per_token
    if old.frames_per_token != 1 or k < 1:
        raise InputError(
            f"--frames-per-token {k}: only a model with one frame per token can be refolded "
            f"(the init model stacks {old.frames_per_token})"
        )
    out = {}
    for key in ("motion", "audio"):
        w = sd[f"{key}.embed.weight"]
        out[f"{key}.embed.weight"] = torch.cat([w / k] * k, dim=1)
        pos = sd[f"{key}.pos"]
        out[f"{key}.pos"] = pos.reshape(1, pos.shape[1] // k, k, -1).mean(2)
    w, b = sd["head.weight"], sd["head.bias"]  # rows: (hypotheses, frames, dim)
    h, d = old.hypotheses, old.motion_dim
    out["head.weight"] = w.reshape(h, 1, d, -1).repeat(1, k, 1, 1).reshape(h * k * d, -1)
    out["head.bias"] = b.reshape(h, 1, d).repeat(1, k, 1).reshape(-1)
    return dict(sd, **out)


def train(
    data: str | Path,
    cfg: FactConfig | None,
    out: str | Path,
    opts: TrainOptions,
    quiet: bool = False,
) -> dict:
    rank, world, local = _dist()
    out = Path(out)
    main = rank == 0
    torch.manual_seed(opts.seed + rank)
    device = _device(opts.device, local)
    ck = None
    init = None
    if opts.resume:
        ck = load_checkpoint(out)
        cfg = FactConfig.from_dict(ck["config"], str(out / "checkpoint.pt"))
    elif (out / "checkpoint.pt").exists():
        raise InputError(f"{out}: already holds a run; use --resume or another --out")
    elif opts.init:
        init = initial_weights(opts.init)
        cfg = init[0]
    if cfg is not None and opts.vigour and not cfg.vigour:
        cfg = FactConfig.from_dict(dict(cfg.to_dict(), vigour=True))
    init_hypotheses = cfg.hypotheses if cfg is not None else 1
    # A fresh run or fine-tune takes the options' architecture changes (a resumed run keeps
    # its checkpoint's); an option left at its default changes nothing.
    changes: dict[str, float] = {
        k: v
        for k, v in (
            ("hypotheses", opts.hypotheses),
            ("frames_per_token", opts.frames_per_token),
            ("relative", opts.relative),
        )
        if v
    }
    if opts.pull >= 0:  # FactConfig says where a pull does not fit
        changes["pull"] = opts.pull
    if cfg is not None and changes and not ck:
        cfg = FactConfig.from_dict(dict(cfg.to_dict(), **changes))
    if cfg is None:
        raise InputError(f"{out}: no model config (give a preset, or --init a model)")
    train_pairs, val_pairs = load_pairs(data, cfg, cache=out / "cache")
    if not ck:  # the styles the data labels (none, or one alone: no style input)
        labels = sorted({p.style for p in train_pairs})
        cfg = FactConfig.from_dict(dict(cfg.to_dict(), styles=labels if len(labels) > 1 else []))
    unknown = sorted({p.style for p in train_pairs + val_pairs} - set(cfg.styles))
    if cfg.styles and unknown:
        raise InputError(
            f"{data}: style {unknown[0]!r} is not one the run knows ({', '.join(cfg.styles)})"
        )
    only = _only_names(cfg, opts.train_only) if opts.train_only else None
    stride = opts.rollout_stride or cfg.n_pred
    sampler = WindowSampler(
        train_pairs,
        cfg,
        seed=opts.seed * 1000 + rank + (ck["step"] if ck else 0),
        max_rollout=opts.rollout,
        stride=stride,
        balance_styles=opts.balance_styles,
    )
    # A fine-tune normalises by its own data (the init model re-expressed in it, below):
    # new data may move what the old held still.
    norm = ck["norm"] if ck else normalization(sampler, cfg)
    if "velocity_std" not in norm:  # a run begun before the velocity term was scaled
        norm = dict(norm, velocity_std=normalization(sampler, cfg)["velocity_std"])
    if init and opts.train_only:
        # The frozen model chooses among its futures as it did: the same vigour scale.
        norm = dict(norm, **{k: v for k, v in init[2].items() if k in VIGOUR_KEYS})
    if cfg.takes_vigour and "vigour_mean" not in norm:
        norm = dict(norm, **vigour_stats(sampler, cfg, norm))
    if main:
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.toml").write_text(_config_toml(cfg))
        np.savez(out / "norm.npz", **norm)
    val_sampler = WindowSampler(val_pairs or train_pairs, cfg, seed=12345)
    val_batches = [val_sampler.batch(opts.batch_size) for _ in range(4)]
    gen = torch.Generator(device=device).manual_seed(opts.seed * 7919 + rank)
    rng = np.random.default_rng(opts.seed * 31 + rank + (ck["step"] if ck else 0))
    model = FACT(cfg).to(device)
    # The vigour input is one number mapped onto every token: at the base rate its layer
    # grows too slowly to matter within a fine-tune (measured: weights of norm 0.25 after
    # 450 steps, predictions unchanged from z = -2 to 3), so it learns VIGOUR_LR times
    # faster, without weight decay.
    vig = [p for n, p in model.named_parameters() if n.startswith("vigour.")]
    rest = [p for n, p in model.named_parameters() if not n.startswith("vigour.")]
    groups = [{"params": rest, "lr_scale": 1.0}]
    if vig:
        groups.append({"params": vig, "lr_scale": VIGOUR_LR, "weight_decay": 0.0})
    if only is not None:
        groups = _only(model, *only, groups)
    opt = torch.optim.AdamW(groups, lr=opts.lr, weight_decay=opts.weight_decay)
    step, best = 0, float("inf")
    if ck:
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        step, best = int(ck["step"]), float(ck.get("best_val", float("inf")))
    elif init:
        sd = _with_styles(init[1], init[0], cfg.styles, cfg.hidden)
        if cfg.frames_per_token != init[0].frames_per_token:
            sd = _refold(sd, init[0], cfg)
        sd = _renormalised(sd, cfg, init[2], norm)
        if cfg.vigour and "vigour.weight" not in sd:  # a new input starts without effect
            sd = dict(
                sd, **{k: v for k, v in model.state_dict().items() if k.startswith("vigour.")}
            )
        if cfg.hypotheses != init_hypotheses:
            sd = dict(sd, **_split_head(sd, init_hypotheses, cfg.hypotheses, gen))
        model.load_state_dict(sd)
    io = FactIO(model, norm).to(device)
    net: torch.nn.Module = io
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(
            io, device_ids=[local] if device.type == "cuda" else None
        )
    t0 = time.monotonic()
    start_step = step
    history = []
    tty = sys.stderr.isatty()
    last_val = float("nan")
    val_report: dict = {}
    while step < opts.steps:
        for g in opt.param_groups:
            g["lr"] = _lr(step, opts) * g.get("lr_scale", 1.0)
        r = int(rng.integers(0, opts.rollout + 1))
        m, a, st = (torch.from_numpy(x).to(device) for x in sampler.batch(opts.batch_size, r))
        net.train()
        loss = clip_loss(
            io,
            m,
            a,
            st if cfg.styles else None,
            r,
            stride,
            opts.noise,
            opts.velocity_weight,
            gen,
            opts.speed_weight,
            opts.blend,
            drift=opts.drift if cfg.relative else 0.0,
        )
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        step += 1
        timed_out = opts.max_minutes and (time.monotonic() - t0) > opts.max_minutes * 60
        if main and (step % opts.val_every == 0 or step == opts.steps or timed_out):
            last_val, val_report = _validate(io, val_batches, device)
            if last_val < best:
                best = last_val
                save_checkpoint(out / "best.pt", model, opt, step, cfg, norm, best)
        if main and opts.snapshot_every and step % opts.snapshot_every == 0:
            (out / "snapshots").mkdir(exist_ok=True)
            save_checkpoint(
                out / "snapshots" / f"step{step:06d}.pt",
                model,
                opt,
                step,
                cfg,
                norm,
                best,
                weights_only=True,
            )
        if main and (step % opts.ckpt_every == 0 or step == opts.steps or timed_out):
            save_checkpoint(out / "checkpoint.pt", model, opt, step, cfg, norm, best)
        if main and (step % opts.log_every == 0 or step == opts.steps or timed_out):
            el = time.monotonic() - t0
            rate = (step - start_step) / max(el, 1e-9)
            eta = (opts.steps - step) / max(rate, 1e-9)
            rec = {
                "step": step,
                "loss": round(loss.item(), 5),
                "val": None if math.isnan(last_val) else round(last_val, 5),
                # from real validation windows: the first frame's step and the forecast's
                # speed over the real continuation's (1 continues; 0 holds still), and how
                # far apart the hypotheses are (normalised units)
                **{f"val_{k}": round(v, 4) for k, v in val_report.items()},
                "lr": _lr(step, opts),
                "steps_per_s": round(rate, 2),
                "elapsed_s": round(el, 1),
            }
            history.append(rec)
            with (out / "log.jsonl").open("a") as fh:
                fh.write(json.dumps(rec) + "\n")
            if not quiet:
                bar = "#" * int(30 * step / opts.steps)
                line = (
                    f"[{bar:<30s}] {step}/{opts.steps} loss {loss.item():.4f} val "
                    f"{last_val:.4f} {rate:.1f} steps/s ETA {_fmt_time(eta)}"
                )
                print(
                    ("\r" + line) if tty else line,
                    end="" if tty else "\n",
                    file=sys.stderr,
                    flush=True,
                )
        if timed_out:
            break
    if main and not quiet and tty:
        print(file=sys.stderr)
    if world > 1:
        torch.distributed.barrier()
    return {
        "steps": step,
        "best_val": best,
        "history": history,
        "train_pairs": len(train_pairs),
        "val_pairs": len(val_pairs),
    }


@torch.no_grad()
def _validate(io: FactIO, batches: list, device: torch.device) -> tuple[float, dict]:
    """L2 on the next n_pred frames from real windows (normalised units), and the means
    of `clip_loss`'s report: first-frame jump, forecast speed, hypothesis spread."""
    io.eval()
    losses = []
    reports: list[dict] = []
    styled = bool(io.model.cfg.styles)
    for m, a, st in batches:
        m, a, st = (torch.from_numpy(x).to(device) for x in (m, a, st))
        rep: dict = {}
        losses.append(
            float(clip_loss(io, m, a, st if styled else None, 0, 0, 0.0, 0.0, report=rep))
        )
        reports.append(rep)
    mean = {k: float(np.mean([r[k] for r in reports])) for k in reports[0]}
    return float(np.mean(losses)), mean


def _config_toml(cfg: FactConfig) -> str:
    lines = ["[model]"]
    for k, v in cfg.to_dict().items():
        lines.append(f"{k} = {json.dumps(v)}")
    return "\n".join(lines) + "\n"
