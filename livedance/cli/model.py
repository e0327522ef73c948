"""`livedance` commands for the dancer model: pairs (training data), train, export (to
ONNX), eval (the paper's metrics)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from livedance.cli.common import number
from livedance.errors import (
    EXIT_OK,
    InputError,
    UsageError,
)
from livedance.eval.run import run_eval
from livedance.model.config import load_model_config
from livedance.motion.files import load_motion
from livedance.train.options import TrainOptions as T
from livedance.train.pairing import build_pairs, demo_tracks, file_track


def cmd_train(args: argparse.Namespace) -> int:
    from livedance.train.loop import train

    if not args.config and not args.init and not args.resume:
        raise UsageError("train: give --config (a new model) or --init (fine-tune one)")
    if args.train_only and not (args.init or args.resume):
        raise UsageError("train: --train-only adapts a model: give --init")
    cfg = load_model_config(args.config) if args.config else None
    opts = T(
        steps=args.steps,
        batch_size=args.batch_size,
        lr=args.lr,
        seed=args.seed,
        device=args.device,
        val_every=args.val_every,
        ckpt_every=args.val_every,
        resume=args.resume,
        max_minutes=args.max_minutes,
        noise=args.noise,
        rollout=args.rollout,
        rollout_stride=args.rollout_stride,
        velocity_weight=args.velocity_weight,
        speed_weight=args.speed_weight,
        snapshot_every=args.snapshot_every,
        init=args.init or "",
        vigour=args.vigour,
        warmup=args.warmup,
        hypotheses=args.hypotheses,
        frames_per_token=args.frames_per_token,
        train_only=tuple(args.train_only or ()),
        blend=args.blend,
        drift=args.drift,
        pull=args.pull,
    )
    res = train(args.data, cfg, args.out, opts, quiet=args.quiet)
    print(
        f"trained {res['steps']} steps on {res['train_pairs']} pairs "
        f"({res['val_pairs']} validation); best validation loss {res['best_val']:.4f}; "
        f"run in {args.out}"
    )
    return EXIT_OK


def cmd_pairs(args: argparse.Namespace) -> int:
    motion_files = sorted(
        p for p in Path(args.motion).iterdir() if p.suffix.lower() in (".bvh", ".npz", ".pkl")
    )
    skip = set(args.exclude or [])
    motions = {p.stem: load_motion(p, fps=60) for p in motion_files if p.stem not in skip}
    if not motions:
        raise InputError(f"{args.motion}: no motion files")
    val_motions = set(args.val_motion or [])
    train_music = demo_tracks(list(range(args.demo)), args.demo_seconds)
    val_music = demo_tracks(list(range(1000, 1000 + args.demo_val)), args.demo_seconds)
    train_music += [file_track(Path(f)) for f in args.music or []]
    val_music += [file_track(Path(f)) for f in args.val_music or []]
    res = build_pairs(
        motions,
        train_music,
        val_music,
        val_motions,
        Path(args.out),
        per_motion=args.per_motion,
        mirror=not args.no_mirror,
        calm=args.calm,
    )
    print(
        f"{res['pairs']} pairs ({res['val_pairs']} validation) in {args.out}; BeatAlign "
        f"warped {res['warped_beat_align']:.3f} vs random pairing "
        f"{res['random_beat_align']:.3f}"
    )
    return EXIT_OK


def cmd_export(args: argparse.Namespace) -> int:
    from livedance.model.export import export_onnx
    from livedance.train.loop import load_checkpoint, model_from_checkpoint

    run = Path(args.run)
    src = run / "best.pt" if run.is_dir() and (run / "best.pt").exists() and not args.last else run
    ck = load_checkpoint(src)
    if args.pull is not None:  # a stabiliser of the played graph, not of the training
        ck = dict(ck, config=dict(ck["config"], pull=args.pull))
    model = model_from_checkpoint(ck)
    paths = export_onnx(
        model,
        ck["norm"],
        args.out,
        int8=args.int8,
        extra={
            "steps": int(ck.get("step", 0)),
            "val_loss": float(ck.get("best_val", float("nan"))),
        },
    )
    for p in paths:
        print(f"wrote {p} ({p.stat().st_size / 2**20:.1f} MB)")
    return EXIT_OK


def cmd_eval(args: argparse.Namespace) -> int:
    res = run_eval(args.generated, args.real, args.music)
    if args.json:
        print(json.dumps(res))
        return EXIT_OK
    print(f"{res['n_generated']} generated vs {res['n_real']} real sequences")
    for k in ("FID_k", "FID_g", "Dist_k", "Dist_g"):
        print(f"  {k:8s} {res[k]:.3f}")
    if "BeatAlign" in res:
        b = res["BeatAlign"]
        print(
            f"  BeatAlign motion->music {b['motion_to_music']:.3f}, "
            f"music->motion {b['music_to_motion']:.3f}"
        )
    sm = res["smoothness"]
    print(
        f"  pops/s   {sm['pops_per_s']:.3f} (real {sm['pops_per_s_real']:.3f}); over real: "
        f"speed {sm['speed_over_real']:.2f}x, acceleration {sm['accel_over_real']:.2f}x, "
        f"jerk {sm['jerk_over_real']:.2f}x"
    )
    return EXIT_OK


def register(sub) -> None:  # argparse's subparsers action
    p = sub.add_parser(
        "train",
        help="train a FACT model on paired dance and music",
        description="Trains FACT on an AIST++ folder (motions/*.pkl, wav/, "
        "splits/) or a folder of NAME.npz motion with NAME.wav "
        "(.flac/.ogg/.mp3) music. Multi-GPU: torchrun "
        "--nproc_per_node N -m livedance train ...",
    )
    p.add_argument("--data", required=True, metavar="DIR")
    p.add_argument(
        "--config",
        metavar="PRESET|FILE",
        help="model preset name (live, paper, tiny) or configs/model/X.toml",
    )
    p.add_argument(
        "--init",
        metavar="MODEL",
        help="fine-tune: start from this fp32 .onnx model (its architecture and "
        "normalisation) or a run's .pt checkpoint, instead of --config",
    )
    p.add_argument("--out", required=True, metavar="RUN", help="run folder")
    p.add_argument("--steps", type=number(int, 1), default=T.steps)
    p.add_argument("--batch-size", type=number(int, 1, 65536), default=T.batch_size)
    p.add_argument("--lr", type=number(above=0, hi=1), default=T.lr)
    p.add_argument("--seed", type=number(int, 0), default=T.seed)
    p.add_argument("--device", default=T.device, choices=("auto", "cpu", "cuda"))
    p.add_argument(
        "--val-every",
        type=number(int, 1),
        default=T.val_every,
        help="validate and checkpoint every N steps",
    )
    p.add_argument(
        "--max-minutes",
        type=number(lo=0),
        default=T.max_minutes,
        help="stop with a checkpoint after this long (0 = no limit)",
    )
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument(
        "--noise",
        type=number(lo=0, hi=10),
        default=T.noise,
        help="input-window noise (normalised std, drawn per clip from U(0, N))",
    )
    p.add_argument(
        "--rollout",
        type=number(int, 0, 64),
        default=T.rollout,
        help="up to N self-fed model steps before each trained one (0: off)",
    )
    p.add_argument(
        "--rollout-stride",
        type=number(int, 0),
        default=T.rollout_stride,
        help="frames kept per self-fed step (0: all n_pred)",
    )
    p.add_argument(
        "--velocity-weight",
        type=number(lo=0),
        default=T.velocity_weight,
        help="weight of the frame-difference (speed) term of the loss",
    )
    p.add_argument(
        "--speed-weight",
        type=number(lo=0),
        default=T.speed_weight,
        help="weight of the phase-free speed term: how much each dimension "
        "moves over the predicted window, whenever it moves (0: off)",
    )
    p.add_argument(
        "--blend",
        type=number(int, 0),
        default=T.blend,
        metavar="FRAMES",
        help="a relative model's targets start from the window's own last frame and fade "
        "into the real continuation over this many frames",
    )
    p.add_argument(
        "--drift",
        type=number(lo=0, hi=10),
        default=T.drift,
        metavar="SD",
        help="a relative model learns to come back: each window drifts off the real poses "
        "by an offset growing to U(0, SD) (normalised) at its last frame",
    )
    p.add_argument(
        "--pull",
        type=number(lo=0, hi=1),
        default=T.pull,
        metavar="P",
        help="a relative model trains with its graph's pull toward the mean pose (0-1, "
        "FactConfig.pull) in place, and learns to move against it; default: the preset's "
        "or --init model's",
    )
    p.add_argument(
        "--snapshot-every",
        type=number(int, 0),
        default=T.snapshot_every,
        help="also keep the weights of every Nth step in RUN/snapshots/",
    )
    p.add_argument(
        "--warmup",
        type=number(int, 0),
        default=T.warmup,
        help="steps of linear learning-rate warmup",
    )
    p.add_argument(
        "--vigour",
        action="store_true",
        help="give the model a vigour input (how much the predicted window moves; trained "
        "with the real continuation's, played with what the show asks for)",
    )
    p.add_argument(
        "--hypotheses",
        type=number(int, 0, 64),
        default=0,
        metavar="H",
        help="predict H futures per step, trained winner-takes-all (the show plays the one "
        "whose vigour is nearest what it asks for); 0: the preset's or --init model's",
    )
    p.add_argument(
        "--frames-per-token",
        type=number(int, 0, 64),
        default=0,
        metavar="K",
        help="stack K frames per token (K times fewer tokens, a faster step); with --init "
        "of a one-frame-per-token model its weights are refolded; 0: as the config says",
    )
    p.add_argument(
        "--train-only",
        nargs="+",
        metavar="PARAM",
        help="an adapter fine-tune from --init: only these parameters learn (names or "
        "prefixes, e.g. style; style.NAME for one style's row), the rest and the init "
        "model's vigour scale stay as they were",
    )
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser(
        "pairs",
        help="make paired training data by warping dance to music",
        description="Time-warps each motion clip so its kinematic beats land "
        "on music beats (rate 0.8-1.25x), pairs it with demo and "
        "given music, mirrors it, and writes a folder for "
        "`livedance train`. Validation motions get validation "
        "music only (whole clips and tracks held out).",
    )
    p.add_argument("--motion", required=True, metavar="DIR", help="BVH/npz/pkl motion clips")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--music", nargs="*", metavar="FILE", help="training music files")
    p.add_argument("--val-music", nargs="*", metavar="FILE", help="validation music files")
    p.add_argument("--val-motion", nargs="*", metavar="NAME", help="validation clip names")
    p.add_argument("--exclude", nargs="*", metavar="NAME", help="clips to leave out")
    p.add_argument("--demo", type=number(int, 0), default=40, help="demo tracks for training")
    p.add_argument("--demo-val", type=number(int, 0), default=10, help="demo tracks for validation")
    p.add_argument("--demo-seconds", type=number(above=0, hi=3600), default=40.0)
    p.add_argument("--per-motion", type=number(int, 1), default=8, help="music pairings per clip")
    p.add_argument("--no-mirror", action="store_true")
    p.add_argument(
        "--calm",
        type=number(lo=0, hi=1),
        default=0.35,
        metavar="A",
        help="follow the music's energy: upper-body movement left where the music "
        "is quietest (0-1; 1 = off)",
    )
    p.set_defaults(func=cmd_pairs)

    p = sub.add_parser("export", help="export a trained run to ONNX for the live engine")
    p.add_argument("run", metavar="RUN", help="run folder (uses best.pt) or a .pt checkpoint")
    p.add_argument("--out", required=True, metavar="MODEL.onnx")
    p.add_argument(
        "--int8", action="store_true", help="also write MODEL.int8.onnx (dynamic int8 quantisation)"
    )
    p.add_argument(
        "--last",
        action="store_true",
        help="export checkpoint.pt (the last step) instead of best.pt",
    )
    p.add_argument(
        "--pull",
        type=number(lo=0, hi=1),
        default=None,
        metavar="P",
        help="a relative model's joints drawn toward the training mean pose by up to P "
        "(0-1) over each forecast, baked into the graph (FactConfig.pull; the shipped "
        "dancer: 0.3); default: the run's",
    )
    p.set_defaults(func=cmd_export)

    p = sub.add_parser(
        "eval",
        help="the paper's dance metrics over folders of motion",
        description="FID_k, FID_g, Dist_k, Dist_g and BeatAlign (both "
        "directions), with the reference code's defects fixed "
        "(see livedance/eval/metrics.py).",
    )
    p.add_argument("--generated", required=True, metavar="DIR")
    p.add_argument("--real", required=True, metavar="DIR")
    p.add_argument(
        "--music",
        metavar="DIR",
        help="music (or NAME.beats.json) named like the generated files, for BeatAlign",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_eval)
