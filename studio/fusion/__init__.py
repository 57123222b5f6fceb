"""Orientation estimators (the NXP algorithm set) and their presentation in NED, Android and Win8 frames.

`make_estimator(name, frame)` returns an object with `update(sample) -> Orientation | None`
(None until it has what it needs) and `reset()`. Names are the studio's (tilt, compass2d, gyro,
ecompass, kalman6, kalman9, altitude); NXP codes (Q3, Q3M, Q3G, Q6MA, Q6AG, Q9, 1DOF_P_BASIC) are
aliases.
"""

from __future__ import annotations

from studio.fusion.ecompass import ECompass

ALGORITHMS: dict[str, type] = {"ecompass": ECompass}
ALIASES: dict[str, str] = {"Q6MA": "ecompass"}
FRAMES = ("NED",)


def canonical_algorithm(name: str) -> str:
    """The studio name for `name` (studio name or NXP alias, case-insensitive); ValueError if unknown."""
    lowered = {k.lower(): k for k in ALGORITHMS}
    if name.lower() in lowered:
        return lowered[name.lower()]
    for alias, target in ALIASES.items():
        if alias.lower() == name.lower():
            return target
    raise ValueError(f"unknown algorithm {name!r}; choose one of {', '.join(ALGORITHMS)}")


def make_estimator(name: str, frame: str = "NED"):
    """A fresh estimator `name` presenting its output in `frame`."""
    if frame not in FRAMES:
        raise ValueError(f"unknown frame {frame!r}; choose one of {', '.join(FRAMES)}")
    return ALGORITHMS[canonical_algorithm(name)](frame=frame)
