"""Training options: one set of defaults, which `livedance train`'s flags take too (this
module imports no torch, so the command line builds without it)."""

from __future__ import annotations

from dataclasses import dataclass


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
    noise: float = 0.1  # input-window noise: std drawn per clip from U(0, noise), normalised
    rollout: int = 2  # most self-fed steps before the trained one (0 = plain teacher forcing)
    rollout_stride: int = 0  # frames kept per self-fed step (0 = n_pred)
    velocity_weight: float = 1.0  # weight of the frame-difference term
    speed_weight: float = 0.0  # weight of the phase-free speed term (module docstring)
    # A relative model's target keeps a self-fed or noised window's offset from the real
    # last frame and fades it out over this many frames (0: the real continuation)
    blend: int = 10
    # ... and a window drifted off the real poses by an offset growing to U(0, drift) std
    # (normalised) at its last frame, brought back over `blend` frames (a relative model)
    drift: float = 0.0
    balance_styles: bool = True  # each style drawn as often as the others, whatever its length
    snapshot_every: int = 0  # also keep the weights of every Nth step (snapshots/)
    init: str = ""  # fine-tune from this .onnx model or .pt checkpoint (weights, norm)
    vigour: bool = False  # give the model a vigour input (FactConfig.vigour)
    hypotheses: int = 0  # futures per step (FactConfig.hypotheses); 0: the config's
    frames_per_token: int = 0  # frames stacked per token (FactConfig); 0: the config's
    relative: bool = False  # the dancer's own frame and changes out (FactConfig.relative)
    # A relative model trained with its graph's pull toward the mean pose (FactConfig.pull)
    # in place, so it learns to move against it; < 0: the config's or --init model's
    pull: float = -1.0
    # An adapter fine-tune: only these parameters learn (names or prefixes, "style.NAME"
    # for one style's row); the rest, and the init model's vigour scale, stay as they were.
    train_only: tuple[str, ...] = ()
