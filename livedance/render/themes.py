"""Colour themes for the stage: body, rim light/accents, floor grid (linear RGB 0..1).
The background is always black: on a projector black is no light."""

from __future__ import annotations

THEMES: dict[str, dict[str, tuple[float, float, float]]] = {
    "neon": {"body": (0.10, 0.75, 0.95), "rim": (1.00, 0.25, 0.85), "grid": (0.16, 0.30, 0.42)},
    "white": {"body": (0.85, 0.85, 0.85), "rim": (1.00, 1.00, 1.00), "grid": (0.30, 0.30, 0.30)},
    "fire": {"body": (0.95, 0.40, 0.08), "rim": (1.00, 0.85, 0.30), "grid": (0.40, 0.14, 0.05)},
    "ice": {"body": (0.65, 0.85, 1.00), "rim": (0.30, 0.55, 1.00), "grid": (0.15, 0.25, 0.40)},
    "mono": {"body": (0.55, 0.55, 0.55), "rim": (0.90, 0.90, 0.90), "grid": (0.20, 0.20, 0.20)},
}


def theme(name: str) -> dict[str, tuple[float, float, float]]:
    try:
        return THEMES[name]
    except KeyError:
        raise ValueError(f"theme {name!r}: not one of {', '.join(THEMES)}") from None
