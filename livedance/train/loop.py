"""The training loop: AdamW with warmup and cosine decay, L2 on the predicted frames,
periodic validation, checkpoints, resume, seeds, CPU/CUDA, and DistributedDataParallel
under torchrun (each rank draws its own windows; rank 0 validates and writes).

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
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from livedance.errors import InputError
from livedance.model.config import FactConfig
from livedance.model.fact import FACT
from livedance.train.data import WindowSampler, load_pairs, normalization


@dataclass
class TrainOptions:
    steps: int = 20000
    batch_size: int = 32
    lr: float = 3e-4
    weight_decay: float = 0.01
    warmup: int = 500
    seed: int = 0
    device: str = "auto"
    val_every: int = 500
    ckpt_every: int = 500
    log_every: int = 50
    resume: bool = False
    max_minutes: float = 0.0  # stop (with a checkpoint) after this long; 0 = no limit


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


def save_checkpoint(path: Path, model: torch.nn.Module, opt: torch.optim.Optimizer,
                    step: int, cfg: FactConfig, norm: dict, best: float) -> None:
    tmp = path.with_name(path.name + ".partial")
    torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "step": step,
                "config": cfg.to_dict(), "norm": {k: np.asarray(v) for k, v in norm.items()},
                "best_val": best, "format": 1}, tmp)
    tmp.replace(path)  # a crash mid-write never leaves a broken checkpoint


def load_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    if not path.exists():
        raise InputError(f"{path}: no such checkpoint")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises many kinds for a damaged file
        raise InputError(f"{path}: not a readable livedance checkpoint ({exc})") from None
    if not isinstance(ck, dict) or "model" not in ck or "config" not in ck:
        raise InputError(f"{path}: not a livedance checkpoint (no model/config)")
    return ck


def model_from_checkpoint(ck: dict) -> FACT:
    model = FACT(FactConfig.from_dict(ck["config"], "checkpoint"))
    model.load_state_dict(ck["model"])
    return model.eval()


def _lr(step: int, opts: TrainOptions) -> float:
    if step < opts.warmup:
        return opts.lr * (step + 1) / opts.warmup
    p = (step - opts.warmup) / max(1, opts.steps - opts.warmup)
    return opts.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(p, 1.0))))


def _fmt_time(s: float) -> str:
    s = int(s)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def train(data: str | Path, cfg: FactConfig, out: str | Path, opts: TrainOptions,
          quiet: bool = False) -> dict:
    rank, world, local = _dist()
    out = Path(out)
    main = rank == 0
    torch.manual_seed(opts.seed + rank)
    device = _device(opts.device, local)
    ck = None
    if opts.resume:
        ck = load_checkpoint(out)
        cfg = FactConfig.from_dict(ck["config"], str(out / "checkpoint.pt"))
    elif (out / "checkpoint.pt").exists():
        raise InputError(f"{out}: already holds a run; use --resume or another --out")
    train_pairs, val_pairs = load_pairs(data, cfg, cache=out / "cache")
    norm = ck["norm"] if ck else normalization(train_pairs)
    if main:
        out.mkdir(parents=True, exist_ok=True)
        (out / "config.toml").write_text(_config_toml(cfg))
        np.savez(out / "norm.npz", **norm)
    sampler = WindowSampler(train_pairs, cfg, norm, seed=opts.seed * 1000 + rank
                            + (ck["step"] if ck else 0))
    val_sampler = WindowSampler(val_pairs or train_pairs, cfg, norm, seed=12345)
    val_batches = [val_sampler.batch(opts.batch_size) for _ in range(4)]
    model = FACT(cfg).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=opts.lr, weight_decay=opts.weight_decay)
    step, best = 0, float("inf")
    if ck:
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        step, best = int(ck["step"]), float(ck.get("best_val", float("inf")))
    net = model
    if world > 1:
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[local] if device.type == "cuda" else None)
    t0 = time.monotonic()
    start_step = step
    history = []
    tty = sys.stderr.isatty()
    last_val = float("nan")
    while step < opts.steps:
        for g in opt.param_groups:
            g["lr"] = _lr(step, opts)
        m, a, y = (torch.from_numpy(x).to(device) for x in sampler.batch(opts.batch_size))
        net.train()
        loss = torch.mean((net(m, a) - y) ** 2)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        step += 1
        timed_out = opts.max_minutes and (time.monotonic() - t0) > opts.max_minutes * 60
        if main and (step % opts.val_every == 0 or step == opts.steps or timed_out):
            last_val = _validate(model, val_batches, device)
            if last_val < best:
                best = last_val
                save_checkpoint(out / "best.pt", model, opt, step, cfg, norm, best)
        if main and (step % opts.ckpt_every == 0 or step == opts.steps or timed_out):
            save_checkpoint(out / "checkpoint.pt", model, opt, step, cfg, norm, best)
        if main and (step % opts.log_every == 0 or step == opts.steps or timed_out):
            el = time.monotonic() - t0
            rate = (step - start_step) / max(el, 1e-9)
            eta = (opts.steps - step) / max(rate, 1e-9)
            rec = {"step": step, "loss": round(loss.item(), 5),
                   "val": None if math.isnan(last_val) else round(last_val, 5),
                   "lr": _lr(step, opts), "steps_per_s": round(rate, 2),
                   "elapsed_s": round(el, 1)}
            history.append(rec)
            with (out / "log.jsonl").open("a") as fh:
                fh.write(json.dumps(rec) + "\n")
            if not quiet:
                bar = "#" * int(30 * step / opts.steps)
                line = (f"[{bar:<30s}] {step}/{opts.steps} loss {loss.item():.4f} val "
                        f"{last_val:.4f} {rate:.1f} steps/s ETA {_fmt_time(eta)}")
                print(("\r" + line) if tty else line, end="" if tty else "\n",
                      file=sys.stderr, flush=True)
        if timed_out:
            break
    if main and not quiet and tty:
        print(file=sys.stderr)
    if world > 1:
        torch.distributed.barrier()
    return {"steps": step, "best_val": best, "history": history,
            "train_pairs": len(train_pairs), "val_pairs": len(val_pairs)}


@torch.no_grad()
def _validate(model: FACT, batches: list, device: torch.device) -> float:
    model.eval()
    losses = []
    for m, a, y in batches:
        pred = model(torch.from_numpy(m).to(device), torch.from_numpy(a).to(device))
        losses.append(float(torch.mean((pred - torch.from_numpy(y).to(device)) ** 2)))
    return float(np.mean(losses))


def _config_toml(cfg: FactConfig) -> str:
    lines = ["[model]"]
    for k, v in cfg.to_dict().items():
        lines.append(f"{k} = {json.dumps(v)}")
    return "\n".join(lines) + "\n"
