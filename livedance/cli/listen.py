"""`livedance` commands for inputs and what the engine hears: devices, midi learn,
features, beats."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from livedance.audio.device import list_input_devices
from livedance.cli.common import (
    add_config_args,
    load_cli_config,
    number,
    rate_override,
)
from livedance.control.mapping import (
    DEFAULT_MAPPING,
    load_mapping,
    mapping_path,
    save_mapping,
    user_mapping_path,
)
from livedance.control.midi import learn, list_ports
from livedance.errors import (
    EXIT_OK,
    InputError,
)
from livedance.features.extractor import extract_features, track_file


def cmd_devices(args: argparse.Namespace) -> int:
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
        print(f"  [{d.index}] {d.name}{mark}: {d.hostapi}, {d.channels} ch, {d.default_rate:g} Hz")
    note = f" ({midi_note})" if midi_note else ""
    print("MIDI inputs:" if midi else f"MIDI inputs: none found{note}")
    for i, name in enumerate(midi):
        print(f"  [{i}] {name}")
    return EXIT_OK


def cmd_midi(args: argparse.Namespace) -> int:
    cfg = load_cli_config(args)
    port = args.port or cfg.midi.input
    if not port:
        raise InputError("midi learn: give --port NAME (or set [midi] input)")
    src = Path(args.mapping) if args.mapping else mapping_path(cfg.midi.mapping)
    mapping = load_mapping(src) if src.is_file() else load_mapping(DEFAULT_MAPPING)
    # The built-in mapping is package data: learned bindings go to the user's file.
    dest = (
        Path(args.mapping)
        if args.mapping
        else (src if src != DEFAULT_MAPPING else user_mapping_path())
    )
    mapping, what = learn(port, args.target, mapping, api=cfg.midi.api, timeout=args.timeout)
    save_mapping(mapping, dest)
    print(f"bound {what}; saved to {dest}")
    return EXIT_OK


def cmd_features(args: argparse.Namespace) -> int:
    import numpy as np

    cfg = load_cli_config(args, rate_override(args))
    feats = extract_features(
        args.file,
        cfg.audio.sample_rate,
        cfg.features.fps,
        tempo_min=cfg.features.tempo_min_bpm,
        tempo_max=cfg.features.tempo_max_bpm,
    )
    np.save(args.out, feats)
    print(
        f"{args.file} -> {args.out}: {feats.shape[0]} frames x {feats.shape[1]} features "
        f"at {cfg.features.fps} fps"
    )
    return EXIT_OK


def cmd_beats(args: argparse.Namespace) -> int:
    cfg = load_cli_config(args, rate_override(args))
    rep = track_file(
        args.file,
        cfg.audio.sample_rate,
        cfg.features.fps,
        cfg.features.tempo_min_bpm,
        cfg.features.tempo_max_bpm,
    )
    beats, onsets = [round(b, 4) for b in rep.beats], [round(o, 4) for o in rep.onsets]
    out = {"tempo_bpm": round(rep.tempo_bpm, 2), "beats": beats, "onsets": onsets}
    if args.out:
        Path(args.out).write_text(json.dumps(out))
    if args.json:
        print(json.dumps(out))
    else:
        print(f"tempo {out['tempo_bpm']} BPM, {len(beats)} beats, {len(onsets)} onsets")
        print("beats:", " ".join(f"{b:.3f}" for b in beats))
    return EXIT_OK


def register(sub) -> None:  # argparse's subparsers action
    p = sub.add_parser("devices", help="list audio input devices and MIDI ports")
    p.add_argument("--json", action="store_true")
    add_config_args(p)
    p.set_defaults(func=cmd_devices)

    p = sub.add_parser(
        "midi",
        help="MIDI: learn a binding",
        description="midi learn TARGET: pick a parameter (energy, "
        "latency_offset_ms, stride, orbit, dimmer, trail_length, "
        "keystone_x, keystone_y) or an action (reseed, "
        "freeze_toggle, next_seed, ...), move a control: it is "
        "bound and saved.",
    )
    p.add_argument("mode", choices=("learn",))
    p.add_argument("target", metavar="PARAM|ACTION")
    p.add_argument(
        "--port", metavar="NAME", help="MIDI input (name substring); default [midi] input"
    )
    p.add_argument(
        "--mapping",
        metavar="FILE",
        help="mapping file to update (default: the "
        "one in use; the built-in one is copied to ~/.config/livedance/midi.toml)",
    )
    p.add_argument("--timeout", type=number(above=0, hi=86400), default=30.0, metavar="S")
    add_config_args(p)
    p.set_defaults(func=cmd_midi)

    p = sub.add_parser(
        "features",
        help="compute the 35-dim music features of a file",
        description="Runs the streaming feature extractor over a file "
        "(exactly the live computation) and saves (T, 35) "
        "float32 frames at the feature rate as .npy.",
    )
    p.add_argument("file", metavar="FILE", help="audio file (wav, flac, ogg, mp3)")
    p.add_argument("--out", required=True, metavar="F.npy")
    p.add_argument(
        "--sample-rate",
        type=number(int, 8000, 384000),
        help="engine sample rate (default from config)",
    )
    add_config_args(p)
    p.set_defaults(func=cmd_features)

    p = sub.add_parser(
        "beats",
        help="track beats and tempo in a file as if live",
        description="Runs the causal beat tracker over a file frame by frame "
        "and reports tempo, beat and onset times (seconds).",
    )
    p.add_argument("file", metavar="FILE")
    p.add_argument(
        "--json", action="store_true", help='print {"tempo_bpm": .., "beats": [..], "onsets": [..]}'
    )
    p.add_argument("--out", metavar="FILE.json", help="also write the JSON to a file")
    p.add_argument(
        "--sample-rate",
        type=number(int, 8000, 384000),
        help="engine sample rate (default from config)",
    )
    add_config_args(p)
    p.set_defaults(func=cmd_beats)
