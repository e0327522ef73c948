"""`livedance bench crew`: a crew measured as the show plays it (`engine.offline`, with the
show's timing: the stride the warm-up picks for the crew's batched step, and forecasts
landing that step's time after they are asked for), on held-out demo music.

Figures: the batched step beside one dancer's (side by side, in this run); per dancer the
smooth-live figures (pops per second; speed, acceleration and jerk over real modern
dance's); how different the free dancers are (Dist_k, the paper's kinetic diversity,
between every two dancers' takes against the same between real clips of the same
length; and their body poses' distance frame by frame, `eval.variety.unlikeness`,
against two different real clips'); the closest two pelvises come through a formation
change every few seconds; and whether unison dancers match to the frame and canon
dancers at their lag.
"""

from __future__ import annotations

import itertools
from dataclasses import replace
from pathlib import Path

import numpy as np

from livedance.audio.demo import DemoTrack
from livedance.audio.source import ArraySource
from livedance.config import FORMATIONS, Config
from livedance.engine.build import build_engine
from livedance.engine.offline import latency_frames
from livedance.engine.runner import PROCESS_MARGIN, time_steps
from livedance.engine.stride import StrideTuner
from livedance.eval.metrics import kinetic_features, smoothness_vs_real
from livedance.eval.variety import crew_unlikeness, reference
from livedance.model.defaults import DEFAULT_SEED, load_seed, seed_names
from livedance.model.runtime import FactRuntime
from livedance.motion.files import load_motion
from livedance.progress import say

FPS = 60
SR = 48000
MUSIC = (("house", 1050, 124.0), ("funk", 1052, 104.0))  # held out (seeds >= 1000)
HELD_OUT = ("05_15", "05_16")
PIECE_S = 4.0  # Dist_k compares pieces this long (the CMU clips are 4-10 s: one each)


def _take(rt, cfg: Config, audio: np.ndarray, latency: int, during=None):
    """Every dancer's joints (T, N, 24, 3), roots (T, N, 3) and canon lags (T, N)."""
    seeds = {n: load_seed(n) for n in seed_names()}
    eng = build_engine(cfg, ArraySource(audio, SR), rt, seeds[DEFAULT_SEED], seeds=seeds)
    eng.step_latency_frames = latency
    pos: list = []
    trans: list = []
    lags: list = []

    def keep(pose, e) -> None:
        if during is not None:
            during(e, len(pos))
        pos.append([p.positions for p in pose.dancers])
        trans.append([p.trans for p in pose.dancers])
        lags.append(e.crew._lag.copy())

    eng.outputs.append(keep)
    eng.run_offline()
    return np.array(pos), np.array(trans), np.array(lags), eng


def _local(pos: np.ndarray, trans: np.ndarray) -> np.ndarray:
    off = trans.copy()
    off[..., 1] = 0
    return pos - off[..., None, :]


def _real_clips(motion_dir: Path, seconds: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(the first `seconds` of every modern clip that long: one piece per clip, so two
    pieces are two different dances; the smoothness reference: every modern clip but the
    held-out ones, whole, as `bench dancer` takes it)."""
    pieces, ref = [], []
    n = int(seconds * FPS)
    for p in sorted(motion_dir.glob("*.bvh")):
        if p.stem == "05_01":  # a walk, not dance
            continue
        j = load_motion(p, fps=FPS).joints()
        if p.stem not in HELD_OUT:
            ref.append(j)
        if len(j) >= n:
            pieces.append(j[:n])
    return pieces, ref


def _dist_k(takes: list[np.ndarray], real: list[np.ndarray]) -> tuple[float, float, float]:
    """(least and mean Dist_k between two of `takes`, mean Dist_k between two real
    pieces), kinetic features normalised by the real pieces' spread as the paper does."""
    kr = np.array([kinetic_features(j, FPS) for j in real])
    kg = np.array([kinetic_features(j, FPS) for j in takes])
    mu, sd = kr.mean(0), np.where(kr.std(0) < 1e-8, 1.0, kr.std(0))
    kr, kg = (kr - mu) / sd, (kg - mu) / sd
    pair = [
        float(np.linalg.norm(kg[a] - kg[b])) for a, b in itertools.combinations(range(len(kg)), 2)
    ]
    rpair = [
        float(np.linalg.norm(kr[a] - kr[b])) for a, b in itertools.combinations(range(len(kr)), 2)
    ]
    return min(pair), float(np.mean(pair)), float(np.mean(rpair))


def crew_report(
    model: str | Path,
    motion_dir: Path,
    cfg: Config,
    seconds: float = 20.0,
    step_latency_ms: float | None = None,
) -> dict:
    """The crew `cfg` configures ([crew] dancers > 1; role free unless it says otherwise)
    played on held-out music, as the show plays it on this machine."""
    rt = FactRuntime(model)
    n = cfg.crew.dancers
    if n < 2:
        raise ValueError("bench crew: set --set crew.dancers=N (2 to 8)")
    history = load_seed()[-rt.config.motion_frames :]
    # Side by side: one dancer's step and the crew's batched one, interleaved.
    one, many = [], []
    for _ in range(4):
        one += time_steps(rt, history, n=5)
        many += time_steps(rt, history, n=5, batch=n)
    step_one, step_many = float(np.median(one)), float(np.median(many))
    free = cfg.crew.role == "free"
    # As the show's tuner picks it (its margin: the model in its own process or not).
    margin = PROCESS_MARGIN if cfg.model.process else 2.0
    tuner = StrideTuner(FPS, rt.config.n_pred, lo=cfg.model.stride_min, margin=margin)
    stride = cfg.model.stride or tuner.warmup(many if free else one)
    ms = step_latency_ms if step_latency_ms is not None else (step_many if free else step_one)
    latency = latency_frames(ms, FPS)
    play = replace(cfg, model=replace(cfg.model, stride=stride))
    pieces, real = _real_clips(motion_dir, min(PIECE_S, seconds))
    piece = int(min(PIECE_S, seconds) * FPS)
    out: dict = {
        "model": str(model),
        "dancers": n,
        "role": cfg.crew.role,
        "seconds": seconds,
        "stride": stride,
        "step_latency_ms": round(ms, 1),
        "step_one_ms": round(step_one, 1),
        "step_crew_ms": round(step_many, 1),
        "crew_over_one": round(step_many / max(step_one, 1e-9), 2),
    }
    per_dancer: list[list[np.ndarray]] = [[] for _ in range(n)]
    unlike = []
    real_ref = reference(real)  # (the same for every piece)
    least, mean, rmean = [], [], []
    changes = {
        int(FPS * seconds * (i + 1) / (len(FORMATIONS) + 1)): f
        for i, f in enumerate(FORMATIONS[1:] + ("line",))
    }
    gaps = []

    def move(eng, tick: int) -> None:
        if tick in changes:
            eng.crew.set_formation(changes[tick])

    for genre, seed, bpm in MUSIC:
        say(f"bench crew: {n} dancers ({cfg.crew.role}), {genre} {bpm:g} BPM, stride {stride}")
        audio, _ = DemoTrack(genre, seed=seed, bpm=bpm).render(seconds + 1)
        pos, trans, _, eng = _take(rt, play, audio[: int(seconds * SR)], latency, during=move)
        for k in range(n):
            per_dancer[k].append(pos[:, k])
        unlike.append(crew_unlikeness([pos[:, k] for k in range(n)], real_ref))
        loc = _local(pos, trans)
        for end in range(len(loc), piece * 2 - 1, -piece):  # the take's pieces, the first left
            lo, me, rm = _dist_k([loc[end - piece : end, k] for k in range(n)], pieces)
            least.append(lo)
            mean.append(me)
            rmean.append(rm)
        xz = trans[:, :, [0, 2]]
        d = np.linalg.norm(xz[:, :, None] - xz[:, None], axis=-1)
        d[:, np.arange(n), np.arange(n)] = np.inf
        gaps.append(float(d.min()))
        out.setdefault("fallbacks", 0)
        out["fallbacks"] += eng.crew.fallbacks
    out["dancer"] = {
        str(k + 1): {
            key: sm[key]
            for key in ("pops_per_s", "speed_over_real", "accel_over_real", "jerk_over_real")
        }
        for k, sm in enumerate(smoothness_vs_real(per_dancer[k], real, FPS) for k in range(n))
    }
    out["dist_k"] = {
        "least_pair": round(float(np.mean(least)), 3),
        "mean_pair": round(float(np.mean(mean)), 3),
        "real_pair": round(float(np.mean(rmean)), 3),
        "least_over_real": round(float(np.mean(least)) / max(float(np.mean(rmean)), 1e-9), 3),
    }
    out["unlikeness"] = {
        "most_alike_over_real": round(
            float(np.mean([u["most_alike_over_real"] for u in unlike])), 3
        ),
        "mean_over_real": round(float(np.mean([u["mean_over_real"] for u in unlike])), 3),
        "real_clips_m": unlike[0]["real_clips_m"],
        "per_piece": unlike,
    }
    out["formations"] = list(FORMATIONS)
    out["closest_pelvises_m"] = round(min(gaps), 3)
    # Unison and canon, 10 s each (one forecast for the crew).
    audio, _ = DemoTrack(*MUSIC[0][:1], seed=MUSIC[0][1], bpm=MUSIC[0][2]).render(11)
    for role in ("unison", "canon"):
        c = replace(play, crew=replace(play.crew, role=role))
        pos, trans, lags, eng = _take(rt, c, audio[: 10 * SR], latency_frames(step_one, FPS))
        loc = _local(pos, trans)
        if role == "unison":
            out["unison_max_diff_cm"] = round(float(np.abs(loc - loc[:, :1]).max()) * 100, 4)
        else:
            last = lags[-1]
            t = np.arange(len(loc) - 60, len(loc))
            err = max(
                float(np.abs(loc[t, k] - loc[t - int(last[k]), 0]).max()) for k in range(1, n)
            )
            beat = 60.0 / eng.bpm() * FPS
            out["canon"] = {
                "lags_frames": [int(x) for x in last],
                "stated_frames": [round(k * cfg.crew.canon_beats * beat, 1) for k in range(n)],
                "max_diff_cm": round(err * 100, 4),
            }
    return out


def format_crew(r: dict) -> str:
    lines = [
        f"crew of {r['dancers']} ({r['role']}), stride {r['stride']}, step latency "
        f"{r['step_latency_ms']} ms: batched step {r['step_crew_ms']} ms = "
        f"{r['crew_over_one']}x one dancer's {r['step_one_ms']} ms; fell back {r['fallbacks']}x",
    ]
    for k, d in r["dancer"].items():
        lines.append(
            f"  dancer {k}: pops {d['pops_per_s']}/s, speed {d['speed_over_real']}x, "
            f"acceleration {d['accel_over_real']}x, jerk {d['jerk_over_real']}x real dance's"
        )
    dk = r["dist_k"]
    lines.append(
        f"Dist_k between two dancers: least {dk['least_pair']}, mean {dk['mean_pair']}; "
        f"between real clips {dk['real_pair']} (least/real {dk['least_over_real']})"
    )
    u = r["unlikeness"]
    lines.append(
        f"body poses apart, frame by frame: the most alike pair {u['most_alike_over_real']}x, "
        f"the mean pair {u['mean_over_real']}x two real clips' ({u['real_clips_m']} m)"
    )
    lines.append(
        f"closest pelvises through {', '.join(r['formations'])}: {r['closest_pelvises_m']} m"
    )
    lines.append(f"unison: largest difference {r['unison_max_diff_cm']} cm")
    c = r["canon"]
    lines.append(
        f"canon: lags {c['lags_frames']} frames (stated {c['stated_frames']}), largest "
        f"difference {c['max_diff_cm']} cm"
    )
    return "\n".join(lines)
