"""The `livedance` command line: parses arguments and calls into the package.

Exit codes: 0 ok, 1 failure while running, 2 bad command line, 3 bad input file or data,
4 bad config.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from livedance import __version__
from livedance.errors import (
    EXIT_BAD_INPUT,
    EXIT_FAILURE,
    EXIT_OK,
    InputError,
    LivedanceError,
    UsageError,
)


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE",
                   help="TOML config file (the built-in defaults are configs/default.toml)")
    p.add_argument("--set", metavar="SECTION.KEY=VALUE", action="append", default=[],
                   dest="overrides", help="override one config value (repeatable)")


def _add_look_args(p: argparse.ArgumentParser) -> None:
    """Offscreen renders (snapshot, render --video): camera, theme, image size."""
    p.add_argument("--camera", choices=("front", "three_quarter", "orbit", "top"))
    p.add_argument("--theme", help="colour theme (neon, white, fire, ice, mono)")
    p.add_argument("--size", default="1280x720", metavar="WxH", help="image size")


def load_cli_config(args: argparse.Namespace, flag_overrides: Sequence[str] = ()):
    """Config from --config, then --set, then the subcommand's own flags (last wins)."""
    from livedance.config import apply_overrides, load_config
    from livedance.errors import ConfigError
    from livedance.render.keystone import check_corners

    cfg = load_config(args.config)
    cfg = apply_overrides(cfg, list(args.overrides) + list(flag_overrides))
    try:  # the geometry too, not only the types: a bad keystone must fail here, not later
        check_corners(cfg.render.keystone)
    except ValueError as exc:
        raise ConfigError(f"{args.config or 'command line'}: [render] keystone: {exc}") \
            from None
    return cfg


def cmd_convert(args: argparse.Namespace) -> int:
    from livedance.motion.files import MOTION_OUTPUTS, load_motion, save_motion
    from livedance.motion.retarget import BUILTIN_MAPS, load_joint_map

    joint_map = None
    if args.map:
        joint_map = BUILTIN_MAPS.get(args.map) or load_joint_map(args.map)
    inputs = [Path(p) for p in args.inputs]
    out = Path(args.out)
    many = len(inputs) > 1 or out.is_dir() or not out.suffix
    if many:
        if out.suffix:
            raise LivedanceError(f"--out {out}: with several inputs, give a folder")
        out.mkdir(parents=True, exist_ok=True)
        ext = "." + args.format
    elif out.suffix.lower() not in MOTION_OUTPUTS:
        raise LivedanceError(f"--out {out}: expected one of {', '.join(MOTION_OUTPUTS)}")
    for src in inputs:
        motion = load_motion(src, fps=args.fps, joint_map=joint_map, ik=not args.no_ik)
        dst = out / (src.stem + ext) if many else out
        save_motion(motion, dst, unit=args.unit)
        if not args.quiet:
            print(f"{src} -> {dst}: {len(motion)} frames at {motion.fps:g} fps")
            if motion.inferred:
                print(f"  inferred from their parents (no source joint): "
                      f"{', '.join(motion.inferred)}")
    return EXIT_OK


def cmd_info(args: argparse.Namespace) -> int:
    from livedance.info import describe_file, format_info

    if args.seeds:
        from livedance.model.defaults import DEFAULT_SEED, seed_names

        for name in seed_names():
            print(name + (" (default)" if name == DEFAULT_SEED else ""))
        return EXIT_OK
    if not args.files:
        raise LivedanceError("give FILE... (or --seeds)")
    for n, path in enumerate(args.files):
        info = describe_file(path)
        if args.json:
            print(json.dumps(info))
        else:
            print(("\n" if n else "") + format_info(info))
    return EXIT_OK


def cmd_config(args: argparse.Namespace) -> int:
    from livedance.config import to_toml

    print(to_toml(load_cli_config(args)), end="")
    return EXIT_OK


def cmd_devices(args: argparse.Namespace) -> int:
    from livedance.audio.device import list_input_devices
    from livedance.control.midi import list_ports

    devices = list_input_devices()
    cfg = load_cli_config(args)
    try:
        midi = list_ports(cfg.midi.api)
    except InputError as exc:
        midi, midi_note = [], str(exc)
    else:
        midi_note = ""
    if args.json:
        print(json.dumps({"audio_inputs": [vars(d) for d in devices], "midi_inputs": midi}))
        return EXIT_OK
    print("audio inputs:" if devices else "audio inputs: none found")
    for d in devices:
        mark = " (default)" if d.default else ""
        print(f"  [{d.index}] {d.name}{mark}: {d.hostapi}, {d.channels} ch, "
              f"{d.default_rate:g} Hz")
    note = f" ({midi_note})" if midi_note else ""
    print("MIDI inputs:" if midi else f"MIDI inputs: none found{note}")
    for i, name in enumerate(midi):
        print(f"  [{i}] {name}")
    return EXIT_OK


def cmd_midi(args: argparse.Namespace) -> int:
    from livedance.control.mapping import (
        DEFAULT_MAPPING,
        load_mapping,
        mapping_path,
        save_mapping,
        user_mapping_path,
    )
    from livedance.control.midi import learn

    cfg = load_cli_config(args)
    port = args.port or cfg.midi.input
    if not port:
        raise InputError("midi learn: give --port NAME (or set [midi] input)")
    src = Path(args.mapping) if args.mapping else mapping_path(cfg.midi.mapping)
    mapping = load_mapping(src) if src.is_file() else load_mapping(DEFAULT_MAPPING)
    # The built-in mapping is package data: learned bindings go to the user's file.
    dest = Path(args.mapping) if args.mapping else (
        src if src != DEFAULT_MAPPING else user_mapping_path())
    mapping, what = learn(port, args.target, mapping, api=cfg.midi.api, timeout=args.timeout)
    save_mapping(mapping, dest)
    print(f"bound {what}; saved to {dest}")
    return EXIT_OK


def cmd_features(args: argparse.Namespace) -> int:
    import numpy as np

    from livedance.features.extractor import extract_features

    cfg = load_cli_config(args, _rate_override(args))
    feats = extract_features(args.file, cfg.audio.sample_rate, cfg.features.fps,
                             tempo_min=cfg.features.tempo_min_bpm,
                             tempo_max=cfg.features.tempo_max_bpm)
    np.save(args.out, feats)
    print(f"{args.file} -> {args.out}: {feats.shape[0]} frames x {feats.shape[1]} features "
          f"at {cfg.features.fps} fps")
    return EXIT_OK


def cmd_beats(args: argparse.Namespace) -> int:
    from livedance.features.extractor import track_file

    cfg = load_cli_config(args, _rate_override(args))
    rep = track_file(args.file, cfg.audio.sample_rate, cfg.features.fps,
                     cfg.features.tempo_min_bpm, cfg.features.tempo_max_bpm)
    out = {"tempo_bpm": round(rep.tempo_bpm, 2), "beats": [round(b, 4) for b in rep.beats],
           "onsets": [round(o, 4) for o in rep.onsets]}
    if args.out:
        Path(args.out).write_text(json.dumps(out))
    if args.json:
        print(json.dumps(out))
    else:
        print(f"tempo {out['tempo_bpm']} BPM, {len(out['beats'])} beats, "
              f"{len(out['onsets'])} onsets")
        print("beats:", " ".join(f"{b:.3f}" for b in out["beats"]))
    return EXIT_OK


def _rate_override(args: argparse.Namespace) -> list[str]:
    rate = getattr(args, "sample_rate", None)
    return [f"audio.sample_rate={rate}"] if rate else []


def cmd_bench(args: argparse.Namespace) -> int:
    if args.target == "features":
        from livedance.features.bench import format_bench, run_bench

        music = Path(args.music) if args.music else _default_music_dir()
        refs = Path(args.references) if args.references else (
            Path(__file__).resolve().parents[1] / "tests" / "data" / "beats")
        if args.references and not refs.is_dir():
            raise InputError(f"--references {refs}: no such folder")
        res = run_bench(music, quick=args.quick, refs_dir=refs if refs.is_dir() else None)
        print(json.dumps(res) if args.json else format_bench(res))
        return EXIT_OK
    if args.target == "model":
        from livedance.model.bench import format_bench, run_bench

        res = run_bench(args.preset or None, quick=args.quick)
        print(json.dumps(res) if args.json else format_bench(res))
        return EXIT_OK
    if args.target == "engine":
        from livedance.model.defaults import default_model_path
        from livedance.show.bench import format_bench, run_bench

        cfg = load_cli_config(args)
        stride = cfg.model.stride if args.stride is None else args.stride
        res = run_bench(Path(args.model) if args.model else default_model_path(),
                        args.seconds, stride, cfg.model.threads, cfg.model.spin,
                        cfg.model.stride_min)
        print(json.dumps(res) if args.json else format_bench(res))
        return EXIT_OK
    if args.target == "render":
        from livedance.render.bench import format_bench, run_bench

        res = run_bench(frames=60 if args.quick else 240)
        print(json.dumps(res) if args.json else format_bench(res))
        return EXIT_OK
    if args.target == "dancer":
        from livedance.eval.report import dancer_report, format_report
        from livedance.model.defaults import default_model_path

        shared = _default_music_dir()
        motion = Path(args.motion) if args.motion else (
            shared.parents[1] / "data" / "motion" / "cmu_subject05" if shared else None)
        if motion is None or not motion.is_dir():
            raise InputError("give --motion DIR (the CMU subject 05 BVH folder)")
        music = Path(args.music) if args.music else shared
        salsa = Path(args.salsa) if args.salsa else (
            motion.parent / "cmu_salsa" if (motion.parent / "cmu_salsa").is_dir() else None)
        res = dancer_report(args.model or default_model_path(), motion, music,
                            live_stride=args.stride or 0, quick=args.quick, salsa_dir=salsa,
                            sheet=Path(args.sheet) if args.sheet else None)
        print(json.dumps(res) if args.json else format_report(res))
        return EXIT_OK
    raise LivedanceError(f"unknown benchmark {args.target!r}")


def cmd_train(args: argparse.Namespace) -> int:
    from livedance.model.config import load_model_config
    from livedance.train.loop import TrainOptions, train

    if not args.config and not args.init and not args.resume:
        raise UsageError("train: give --config (a new model) or --init (fine-tune one)")
    cfg = load_model_config(args.config) if args.config else None
    opts = TrainOptions(steps=args.steps, batch_size=args.batch_size, lr=args.lr,
                        seed=args.seed, device=args.device, val_every=args.val_every,
                        ckpt_every=args.val_every, resume=args.resume,
                        max_minutes=args.max_minutes, noise=args.noise,
                        rollout=args.rollout, rollout_stride=args.rollout_stride,
                        velocity_weight=args.velocity_weight, speed_weight=args.speed_weight,
                        snapshot_every=args.snapshot_every, init=args.init or "")
    res = train(args.data, cfg, args.out, opts, quiet=args.quiet)
    print(f"trained {res['steps']} steps on {res['train_pairs']} pairs "
          f"({res['val_pairs']} validation); best validation loss {res['best_val']:.4f}; "
          f"run in {args.out}")
    return EXIT_OK


def cmd_export(args: argparse.Namespace) -> int:
    from livedance.model.export import export_onnx
    from livedance.train.loop import load_checkpoint, model_from_checkpoint

    run = Path(args.run)
    src = run / "best.pt" if run.is_dir() and (run / "best.pt").exists() and not args.last \
        else run
    ck = load_checkpoint(src)
    model = model_from_checkpoint(ck)
    paths = export_onnx(model, ck["norm"], args.out, int8=args.int8,
                        extra={"steps": int(ck.get("step", 0)),
                               "val_loss": float(ck.get("best_val", float("nan")))})
    for p in paths:
        print(f"wrote {p} ({p.stat().st_size / 2**20:.1f} MB)")
    return EXIT_OK


def cmd_render(args: argparse.Namespace) -> int:
    from livedance.model.defaults import default_model_path, load_seed
    from livedance.model.generate import neutral_seed
    from livedance.model.runtime import FactRuntime
    from livedance.motion.files import load_motion, save_motion

    if not args.out and not args.video:
        raise LivedanceError("give --out MOTION and/or --video OUT")
    if args.duration is not None and not args.duration > 0:
        raise UsageError(f"--duration {args.duration}: expected a positive number of seconds")
    conf = load_cli_config(args)
    model = args.model or conf.model.path or default_model_path()
    cfg = FactRuntime(model).config
    if args.seed_motion:
        seed = load_motion(args.seed_motion, fps=cfg.fps).vector().astype("float32")
    elif args.seed == "standing":
        seed = neutral_seed(cfg.motion_frames)
    else:
        seed = load_seed(args.seed)
    if args.paper_loop:
        motion, how = _render_paper_loop(args, model, seed)
    else:  # the live engine's own path, offline: what the show plays
        from livedance.engine.offline import play
        from livedance.show import build_engine

        if args.stride:
            conf.model.stride = args.stride
        eng, osc = build_engine(conf, f"file:{args.music}", model, [], realtime=False,
                                seed=seed)
        osc.close()
        take = play(eng, None if args.duration is None else int(args.duration * cfg.fps))
        if not len(take.positions):
            raise InputError(f"{args.music}: holds no audio to dance to")
        motion = take.motion()
        how = (f"as played live: stride {take.stride}, beat sync "
               f"{'on' if conf.engine.beat_sync else 'off'}, stage leash "
               f"{conf.engine.stage_radius_m:g} m, {take.revivals} re-seeds")
    if args.out:
        save_motion(motion, args.out)
        print(f"{args.music} -> {args.out}: {len(motion)} frames ({motion.duration:.1f} s) "
              f"at {cfg.fps} fps, {how}")
    if args.video:
        from livedance.audio.filesource import read_audio
        from livedance.features.extractor import track_audio
        from livedance.render.offscreen import parse_size, write_video

        beats = track_audio(read_audio(args.music, 48000), 48000, cfg.fps).beats
        print(write_video(motion.joints().astype("float32"), cfg.fps, args.video,
                          parse_size(args.size), _render_settings(args),
                          music=args.music, beats=beats))
    return EXIT_OK


def _render_paper_loop(args: argparse.Namespace, model: str, seed):  # noqa: ANN001, ANN202
    """The paper's autoregressive loop (research): stride 1 unless --stride, no beat sync,
    no leash, the chosen alignment."""
    from livedance.features.extractor import extract_features
    from livedance.model.generate import generate
    from livedance.model.runtime import FactRuntime
    from livedance.motion.motion import SmplMotion

    rt = FactRuntime(model)
    cfg = rt.config
    feats = extract_features(args.music, 48000, cfg.fps)
    if len(feats) < cfg.audio_frames:
        raise InputError(f"{args.music}: {len(feats) / cfg.fps:.1f} s of music is shorter "
                         f"than one model window ({cfg.audio_frames / cfg.fps:.1f} s)")
    frames = len(feats) if args.duration is None else min(len(feats),
                                                           int(args.duration * cfg.fps))
    stride = args.stride or 1
    vec = generate(rt, feats, seed, frames, stride=stride, alignment=args.alignment)
    return SmplMotion.from_vector(vec, fps=cfg.fps), (
        f"paper loop: stride {stride}, alignment {args.alignment or cfg.alignment}")


def _render_settings(args: argparse.Namespace):
    from livedance.render.stage import StageSettings
    from livedance.render.themes import theme

    r = load_cli_config(args).render
    try:
        settings = StageSettings.from_config(r, theme=args.theme or r.theme,
                                             camera=args.camera or r.camera, hud=False)
        theme(settings.theme)
    except ValueError as exc:
        raise UsageError(f"--theme: {exc}") from None
    return settings


def cmd_snapshot(args: argparse.Namespace) -> int:
    from livedance.motion.files import load_motion
    from livedance.render.offscreen import parse_size, render_motion_frames, save_png

    size = parse_size(args.size)
    settings = _render_settings(args)
    joints = load_motion(args.motion).joints().astype("float32")
    n = len(joints)
    if not -n <= args.frame < n:
        raise InputError(f"{args.motion}: --frame {args.frame} is out of range (the motion "
                         f"has {n} frames, 0..{n - 1})")
    f = args.frame % n
    # Settle the camera on this pose, as the live camera would after a moment.
    for _, img in render_motion_frames(joints[f:f + 1], 60.0, size, settings):
        save_png(img, args.out)
    print(f"{args.motion} frame {f} -> {args.out} ({size[0]}x{size[1]}, camera "
          f"{settings.camera})")
    return EXIT_OK


def cmd_eval(args: argparse.Namespace) -> int:
    from livedance.eval.run import run_eval

    res = run_eval(args.generated, args.real, args.music)
    if args.json:
        print(json.dumps(res))
        return EXIT_OK
    print(f"{res['n_generated']} generated vs {res['n_real']} real sequences")
    for k in ("FID_k", "FID_g", "Dist_k", "Dist_g"):
        print(f"  {k:8s} {res[k]:.3f}")
    if "BeatAlign" in res:
        b = res["BeatAlign"]
        print(f"  BeatAlign motion->music {b['motion_to_music']:.3f}, "
              f"music->motion {b['music_to_motion']:.3f}")
    return EXIT_OK


def cmd_pairs(args: argparse.Namespace) -> int:
    from livedance.motion.files import load_motion
    from livedance.train.pairing import build_pairs, demo_tracks, file_track

    motion_files = sorted(p for p in Path(args.motion).iterdir()
                          if p.suffix.lower() in (".bvh", ".npz", ".pkl"))
    skip = set(args.exclude or [])
    motions = {p.stem: load_motion(p, fps=60) for p in motion_files if p.stem not in skip}
    if not motions:
        raise InputError(f"{args.motion}: no motion files")
    val_motions = set(args.val_motion or [])
    train_music = demo_tracks(list(range(args.demo)), args.demo_seconds)
    val_music = demo_tracks(list(range(1000, 1000 + args.demo_val)), args.demo_seconds)
    train_music += [file_track(Path(f)) for f in args.music or []]
    val_music += [file_track(Path(f)) for f in args.val_music or []]
    res = build_pairs(motions, train_music, val_music, val_motions, Path(args.out),
                      per_motion=args.per_motion, mirror=not args.no_mirror,
                      calm=args.calm)
    print(f"{res['pairs']} pairs ({res['val_pairs']} validation) in {args.out}; BeatAlign "
          f"warped {res['warped_beat_align']:.3f} vs random pairing "
          f"{res['random_beat_align']:.3f}")
    return EXIT_OK


def cmd_run(args: argparse.Namespace) -> int:
    from livedance.show import run_show

    flags = []
    if args.stride:
        flags.append(f"model.stride={args.stride}")
    if args.fullscreen:
        flags.append("render.fullscreen=true")
    if args.monitor is not None:
        flags.append(f"render.monitor={json.dumps(args.monitor)}")
    if args.dev_shaders:
        flags.append(f"render.shader_dir={json.dumps(args.dev_shaders)}")
    if args.record:
        flags.append(f"record.dir={json.dumps(args.record)}")
    cfg = load_cli_config(args, flags)
    spec = args.input or ("demo" if cfg.audio.source == "demo" else
                          f"file:{cfg.audio.file}" if cfg.audio.source == "file"
                          else cfg.audio.device)
    targets = args.osc or cfg.osc.targets
    window = False if (args.no_window or args.headless) else None
    res = run_show(cfg, spec, args.model, targets, args.duration, quiet=args.quiet,
                   window=window)
    if res.get("input_ended"):
        print(f"livedance {args.command}: the input ended: {res['input_ended']}",
              file=sys.stderr)
    print(f"stopped after {res['ticks']} ticks; dropped {res['dropped_ticks']}, held "
          f"{res['held']}, {res['model_steps']} model steps"
          + (f", {res['window_frames']} window frames" if res["window_frames"] else "")
          + (" (render scale {scale:g}, cap {cap_fps:g} FPS at the end)".format(
              **res["window_budget"]) if res.get("window_budget") else ""))
    for take in res["takes"]:
        print(f"recorded {take}")
    if res["record_error"]:
        print(f"livedance {args.command}: {res['record_error']}", file=sys.stderr)
    return EXIT_OK


def cmd_replay(args: argparse.Namespace) -> int:
    from livedance.show import run_replay

    cfg = load_cli_config(args)
    window = False if args.no_window else None
    res = run_replay(cfg, args.session, args.osc or cfg.osc.targets, loop=args.loop,
                     t_from=args.t_from, t_to=args.t_to, window=window, quiet=args.quiet)
    print(f"replayed {res['frames']} of {res['poses']} frames from {res['take']} "
          f"({res['duration_s']:.1f} s recorded)")
    return EXIT_OK


def cmd_export_motion(args: argparse.Namespace) -> int:
    from livedance.record.export import export_motion

    print(export_motion(args.source, args.out, args.skeleton))
    return EXIT_OK


def _default_music_dir() -> Path | None:
    here = Path(__file__).resolve().parents[2] / "shared" / "data" / "music"
    return here if here.is_dir() else None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="livedance",
        description="Real-time music-to-dance engine: listens to music, dances a 3D "
                    "skeleton to it, streams poses over OSC.",
        epilog="Exit codes: 0 ok, 1 failure, 2 bad command line, 3 bad input, 4 bad config.")
    parser.add_argument("--version", action="version", version=f"livedance {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("convert", help="convert motion between AIST++ pkl, npz and BVH",
                       description="Convert motion files. BVH input is retargeted onto the "
                                   "SMPL skeleton (CMU and SMPL skeletons are recognised; "
                                   "others need --map).")
    p.add_argument("inputs", nargs="+", metavar="IN", help="input .pkl, .npz or .bvh file(s)")
    p.add_argument("--out", required=True, metavar="OUT",
                   help="output .npz/.bvh/.pkl file, or a folder when converting several")
    p.add_argument("--format", choices=("npz", "bvh", "pkl"), default="npz",
                   help="output type when --out is a folder (default npz)")
    p.add_argument("--fps", type=float, default=60.0, help="output frame rate (default 60)")
    p.add_argument("--map", metavar="NAME|FILE",
                   help="BVH joint map: 'cmu', 'smpl' or a JSON/TOML file of "
                        "smpl_joint = source_joint")
    p.add_argument("--unit", choices=("cm", "m", "mm"), default="cm",
                   help="length unit of written BVH (default cm: Maya/MotionBuilder; "
                        "import in Blender with scale 0.01)")
    p.add_argument("--no-ik", action="store_true",
                   help="retarget by rotations only, without solving limbs to the source's "
                        "wrists and ankles")
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=cmd_convert)

    p = sub.add_parser("info", help="print what a motion, audio or model file holds")
    p.add_argument("files", nargs="*", metavar="FILE")
    p.add_argument("--seeds", action="store_true", help="list the named seed motions")
    p.add_argument("--json", action="store_true", help="one JSON object per file")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("midi", help="MIDI: learn a binding",
                       description="midi learn TARGET: pick a parameter (energy, "
                                   "latency_offset_ms, stride, orbit, dimmer, trail_length, "
                                   "keystone_x, keystone_y) or an action (reseed, "
                                   "freeze_toggle, next_seed, ...), move a control: it is "
                                   "bound and saved.")
    p.add_argument("mode", choices=("learn",))
    p.add_argument("target", metavar="PARAM|ACTION")
    p.add_argument("--port", metavar="NAME", help="MIDI input (name substring); default "
                   "[midi] input")
    p.add_argument("--mapping", metavar="FILE", help="mapping file to update (default: the "
                   "one in use; the built-in one is copied to ~/.config/livedance/midi.toml)")
    p.add_argument("--timeout", type=float, default=30.0, metavar="S")
    _add_config_args(p)
    p.set_defaults(func=cmd_midi)

    p = sub.add_parser("devices", help="list audio input devices and MIDI ports")
    p.add_argument("--json", action="store_true")
    _add_config_args(p)
    p.set_defaults(func=cmd_devices)

    p = sub.add_parser("features", help="compute the 35-dim music features of a file",
                       description="Runs the streaming feature extractor over a file "
                                   "(exactly the live computation) and saves (T, 35) "
                                   "float32 frames at the feature rate as .npy.")
    p.add_argument("file", metavar="FILE", help="audio file (wav, flac, ogg, mp3)")
    p.add_argument("--out", required=True, metavar="F.npy")
    p.add_argument("--sample-rate", type=int, help="engine sample rate (default from config)")
    _add_config_args(p)
    p.set_defaults(func=cmd_features)

    p = sub.add_parser("beats", help="track beats and tempo in a file as if live",
                       description="Runs the causal beat tracker over a file frame by frame "
                                   "and reports tempo, beat and onset times (seconds).")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--json", action="store_true",
                   help='print {"tempo_bpm": .., "beats": [..], "onsets": [..]}')
    p.add_argument("--out", metavar="FILE.json", help="also write the JSON to a file")
    p.add_argument("--sample-rate", type=int, help="engine sample rate (default from config)")
    _add_config_args(p)
    p.set_defaults(func=cmd_beats)

    p = sub.add_parser("bench", help="benchmarks that print figures",
                       description="features: per-frame extraction cost and beat-tracker "
                                   "accuracy against plain aubio and librosa. model: FACT "
                                   "step latency per preset (onnxruntime fp32/int8, torch "
                                   "eager), sustainable fps per stride, weight sizes. engine: "
                                   "offline fps and a real-time run through the JACK input "
                                   "(tick timing, drops, model steps, CPU, memory, audio-in "
                                   "to OSC-out latency of clicks). render: offscreen "
                                   "frames per second of the stage at 720p and 1080p. "
                                   "dancer: "
                                   "the quality report of a dancer model on held-out music "
                                   "and motion, with baselines, long-run behaviour and "
                                   "music-following.")
    p.add_argument("target", choices=("features", "model", "engine", "render", "dancer"))
    p.add_argument("--seconds", type=float, default=30.0,
                   help="engine: length of the real-time run (default 30)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="fewer, shorter clips")
    p.add_argument("--preset", action="append", metavar="NAME",
                   help="model presets to time (repeatable; default live and paper)")
    p.add_argument("--model", metavar="MODEL.onnx",
                   help="engine/dancer: model (default: the shipped one)")
    p.add_argument("--motion", metavar="DIR", help="dancer: CMU subject 05 BVH folder")
    p.add_argument("--salsa", metavar="DIR", help="dancer: CMU salsa BVH folder (default: "
                   "cmu_salsa beside --motion)")
    p.add_argument("--sheet", metavar="PNG", help="dancer: write a contact sheet of one take")
    p.add_argument("--stride", type=int, default=None,
                   help="engine: the live stride (default [model] stride: self-tuning); "
                        "dancer: the stride offline (default 4, as auto plays offline)")
    p.add_argument("--music", metavar="DIR", help="folder with the shared music "
                   "(default: ../shared/data/music next to the checkout)")
    p.add_argument("--references", metavar="DIR",
                   help="features: reference beats of the real songs (default: the "
                        "checkout's tests/data/beats)")
    _add_config_args(p)
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("train", help="train a FACT model on paired dance and music",
                       description="Trains FACT on an AIST++ folder (motions/*.pkl, wav/, "
                                   "splits/) or a folder of NAME.npz motion with NAME.wav "
                                   "(.flac/.ogg/.mp3) music. Multi-GPU: torchrun "
                                   "--nproc_per_node N -m livedance train ...")
    p.add_argument("--data", required=True, metavar="DIR")
    p.add_argument("--config", metavar="PRESET|FILE",
                   help="model preset name (live, paper, tiny) or configs/model/X.toml")
    p.add_argument("--init", metavar="MODEL",
                   help="fine-tune: start from this fp32 .onnx model (its architecture and "
                        "normalisation) or a run's .pt checkpoint, instead of --config")
    p.add_argument("--out", required=True, metavar="RUN", help="run folder")
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="auto", choices=("auto", "cpu", "cuda"))
    p.add_argument("--val-every", type=int, default=500,
                   help="validate and checkpoint every N steps")
    p.add_argument("--max-minutes", type=float, default=0.0,
                   help="stop with a checkpoint after this long (0 = no limit)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--noise", type=float, default=0.1,
                   help="input-window noise (normalised std, drawn per clip from U(0, N))")
    p.add_argument("--rollout", type=int, default=2,
                   help="up to N self-fed model steps before each trained one (0: off)")
    p.add_argument("--rollout-stride", type=int, default=0,
                   help="frames kept per self-fed step (0: all n_pred)")
    p.add_argument("--velocity-weight", type=float, default=1.0,
                   help="weight of the frame-difference (speed) term of the loss")
    p.add_argument("--speed-weight", type=float, default=0.0,
                   help="weight of the phase-free speed term: how much each dimension "
                        "moves over the predicted window, whenever it moves (0: off)")
    p.add_argument("--snapshot-every", type=int, default=0,
                   help="also keep the weights of every Nth step in RUN/snapshots/")
    p.add_argument("-q", "--quiet", action="store_true")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("pairs", help="make paired training data by warping dance to music",
                       description="Time-warps each motion clip so its kinematic beats land "
                                   "on music beats (rate 0.8-1.25x), pairs it with demo and "
                                   "given music, mirrors it, and writes a folder for "
                                   "`livedance train`. Validation motions get validation "
                                   "music only (whole clips and tracks held out).")
    p.add_argument("--motion", required=True, metavar="DIR", help="BVH/npz/pkl motion clips")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--music", nargs="*", metavar="FILE", help="training music files")
    p.add_argument("--val-music", nargs="*", metavar="FILE", help="validation music files")
    p.add_argument("--val-motion", nargs="*", metavar="NAME", help="validation clip names")
    p.add_argument("--exclude", nargs="*", metavar="NAME", help="clips to leave out")
    p.add_argument("--demo", type=int, default=40, help="demo tracks for training")
    p.add_argument("--demo-val", type=int, default=10, help="demo tracks for validation")
    p.add_argument("--demo-seconds", type=float, default=40.0)
    p.add_argument("--per-motion", type=int, default=8, help="music pairings per clip")
    p.add_argument("--no-mirror", action="store_true")
    p.add_argument("--calm", type=float, default=0.35, metavar="A",
                   help="follow the music's energy: upper-body movement left where the music "
                        "is quietest (0-1; 1 = off)")
    p.set_defaults(func=cmd_pairs)

    p = sub.add_parser("export", help="export a trained run to ONNX for the live engine")
    p.add_argument("run", metavar="RUN", help="run folder (uses best.pt) or a .pt checkpoint")
    p.add_argument("--out", required=True, metavar="MODEL.onnx")
    p.add_argument("--int8", action="store_true",
                   help="also write MODEL.int8.onnx (dynamic int8 quantisation)")
    p.add_argument("--last", action="store_true",
                   help="export checkpoint.pt (the last step) instead of best.pt")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("render", help="generate dance for a music file offline",
                       description="Runs the live engine over the music as fast as possible "
                                   "(stride, beat sync, crossfades, stage leash: what the "
                                   "show plays). --paper-loop runs the paper's autoregressive "
                                   "loop instead (keep the first predicted frame of each step; "
                                   "--stride K keeps K).")
    p.add_argument("music", metavar="MUSIC_FILE")
    p.add_argument("--out", metavar="OUT.npz|OUT.bvh", help="write the motion")
    p.add_argument("--video", metavar="OUT.mp4|DIR", help="render the dance: MP4 with the "
                   "music (needs ffmpeg) or a folder of PNG frames")
    _add_look_args(p)
    _add_config_args(p)
    p.add_argument("--model", metavar="MODEL.onnx", help="default: the shipped model")
    p.add_argument("--seed", metavar="NAME", help="named seed motion shipped with livedance "
                   "(see `livedance info --seeds`), or 'standing'; default cmu05_02")
    p.add_argument("--seed-motion", metavar="FILE", help="motion file whose last frames "
                   "seed the generation (overrides --seed)")
    p.add_argument("--duration", type=float, metavar="S", help="seconds (default: the music)")
    p.add_argument("--paper-loop", action="store_true",
                   help="the paper's stride-1 loop without beat sync or leash (research)")
    p.add_argument("--alignment", choices=("paper", "causal"),
                   help="music window alignment of --paper-loop (default: the model's)")
    p.add_argument("--stride", type=int, default=0,
                   help="predicted frames kept per step (default: as live; 1 with "
                        "--paper-loop)")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("snapshot", help="render one frame of a motion to a PNG (offscreen)",
                       description="Offscreen through EGL: no display needed.")
    p.add_argument("motion", metavar="MOTION", help="npz, BVH or AIST++ pkl")
    p.add_argument("--frame", type=int, default=0, help="frame index (negative: from the end)")
    p.add_argument("--out", required=True, metavar="OUT.png")
    _add_look_args(p)
    _add_config_args(p)
    p.set_defaults(func=cmd_snapshot)

    p = sub.add_parser("eval", help="the paper's dance metrics over folders of motion",
                       description="FID_k, FID_g, Dist_k, Dist_g and BeatAlign (both "
                                   "directions), with the reference code's defects fixed "
                                   "(see livedance/eval/metrics.py).")
    p.add_argument("--generated", required=True, metavar="DIR")
    p.add_argument("--real", required=True, metavar="DIR")
    p.add_argument("--music", metavar="DIR", help="music (or NAME.beats.json) named like "
                   "the generated files, for BeatAlign")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_eval)

    for name, helptext in (("run", "run the live engine: audio in, poses out over OSC"),
                           ("demo", "the main job on embedded defaults: demo music, the "
                                    "shipped model, OSC to 127.0.0.1:9000")):
        p = sub.add_parser(name, help=helptext,
                           description=helptext + ". Ctrl-C or SIGTERM stops cleanly.")
        p.add_argument("--input", metavar="NAME|file:PATH|demo[:GENRE]",
                       default="demo" if name == "demo" else None,
                       help="audio device name/index, a file, or the demo generator")
        p.add_argument("--model", metavar="MODEL.onnx", help="default: the shipped model")
        p.add_argument("--osc", action="append", metavar="HOST:PORT[/PROFILE]",
                       help="OSC target (repeatable; profiles core, td, packed, vmc)")
        p.add_argument("--stride", type=int, help="predicted frames kept per model step")
        p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
        p.add_argument("--no-window", action="store_true",
                       help="no projection window (it opens by default where a display "
                            "exists)")
        p.add_argument("--headless", action="store_true", help="the same as --no-window")
        p.add_argument("--fullscreen", action="store_true",
                       help="fullscreen on the chosen monitor ([render] monitor)")
        p.add_argument("--monitor", metavar="INDEX|NAME", help="monitor for the window")
        p.add_argument("--dev-shaders", metavar="DIR", help="load shaders from DIR and "
                       "hot-reload them when they change")
        p.add_argument("--record", metavar="DIR", help="rehearsal recording: takes go to "
                       "DIR/take-NNN (audio, features, poses, events, controls, config, "
                       "model); replay with `livedance replay`")
        p.add_argument("-q", "--quiet", action="store_true", help="no status line")
        _add_config_args(p)
        p.set_defaults(func=cmd_run)

    p = sub.add_parser("replay", help="replay a recorded take over OSC and to the window",
                       description="Sends the recorded pose stream and events at their "
                                   "recorded timing, byte for byte the OSC of the live run. "
                                   "A damaged take replays up to the damage.")
    p.add_argument("session", metavar="DIR", help="a take folder, or a --record folder (its "
                   "newest take)")
    p.add_argument("--osc", action="append", metavar="HOST:PORT[/PROFILE]",
                   help="OSC target (repeatable); default [osc] targets")
    p.add_argument("--loop", action="store_true", help="start again at the end")
    p.add_argument("--from", dest="t_from", type=float, metavar="S",
                   help="start S seconds into the take")
    p.add_argument("--to", dest="t_to", type=float, metavar="S", help="stop at S seconds")
    p.add_argument("--no-window", action="store_true", help="OSC only")
    p.add_argument("-q", "--quiet", action="store_true")
    _add_config_args(p)
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("export-motion", help="export a take or motion file to BVH, npz or "
                                             "CSV",
                       description="BVH (Blender, MotionBuilder), AIST++-style npz "
                                   "(smpl_poses, smpl_trans), CSV of joint positions "
                                   "(TouchDesigner tables).")
    p.add_argument("source", metavar="DIR|NPZ", help="a recorded take (or --record folder) "
                   "or a motion file (npz, bvh, pkl)")
    p.add_argument("--out", required=True, metavar="OUT.bvh|OUT.npz|OUT.csv")
    p.add_argument("--skeleton", default="smpl", choices=("smpl", "mixamo", "vrm"),
                   help="BVH joint names and hierarchy: SMPL's, Mixamo's (mixamorig:Hips "
                        "...) or VRM's humanoid bones (Hips, Spine, Chest ...); all three "
                        "rest in a T-pose, so Blender's BVH import drives such a rig by "
                        "name")
    p.set_defaults(func=cmd_export_motion)

    p = sub.add_parser("config", help="print the effective configuration as TOML")
    _add_config_args(p)
    p.set_defaults(func=cmd_config)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return EXIT_OK
    try:
        return func(args)
    except LivedanceError as exc:
        print(f"livedance {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except OSError as exc:  # a file that cannot be read or written: name it, no traceback
        if isinstance(exc, BrokenPipeError):
            return EXIT_FAILURE
        if exc.filename is None:
            raise
        print(f"livedance {args.command}: error: {exc.filename}: {exc.strerror or exc}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return EXIT_FAILURE
