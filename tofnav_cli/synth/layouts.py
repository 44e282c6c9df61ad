"""Randomized scene layouts: ``tofnav datasets synth random --seed N``.

The robot drives a straight path along +x; around it the generator places, deterministically from
the seed (ranges in :data:`RANGES`): obstacles (boxes and trunks 0.1 .. 1 m wide and high); pits
0.3 .. 1.5 m wide at any lateral offset (the first 1.5 to 3.5 m along the path, in view early; a pit
on the path lies ahead of where the robot stops, so it is seen from afar and never driven into); a
kerb just above and one just below the climbable step (``traversability.max_step_m``); a slope that
can be driven and one that cannot (below, and 5 to 15 deg above, the slope limit of the truth,
:func:`tofnav_cli.synth.scenes.max_slope_rad`); and a patch of tall grass-like clutter (thin stalks
that give scattered thin returns). Nothing but pits ahead of the stop enters the corridor that the
robot's footprint sweeps. The layout is written as a scene file (docs/synthetic.md) and read back
with the scene reader, so it has the same meaning as a file in ``datasets/``; the recording's truth
directory keeps it as ``scene.toml``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tofnav_cli.config import Config
from tofnav_cli.synth.scenes import Scene, max_slope_rad, parse_scene

RANDOM_SCENE = "random"
LAYOUT_SEED = 101  # stream of the seed used by the layout
CORRIDOR_M = 0.5  # half width kept clear beside the path (footprint half width 0.38 m plus margin)
RANGES = {
    "path_length_m": (5.0, 8.0),
    "obstacle_size_m": (0.1, 1.0),  # width and height of boxes and trunks
    "obstacles": (3, 5),
    "pit_width_m": (0.3, 1.5),
    "pit_depth_m": (0.3, 0.8),
    "pits": (1, 2),
    "near_pit_x_m": (1.5, 3.5),  # where the first pit lies along the path: in view early in the drive
    "pit_offset_m": (-1.5, 1.5),  # lateral offset of the pit centre from the path
    "kerb_margin_m": (0.005, 0.02),  # height above / below max_step_m
    "drivable_slope": (0.3, 0.8),  # fraction of the slope limit
    "steep_slope_deg": (5.0, 15.0),  # above the slope limit
    "stalks": (25, 50),
    "stalk_radius_m": (0.003, 0.008),
    "stalk_height_m": (0.2, 0.6),
    "grass_patch_m": (0.4, 1.0),
}
MAX_TRIES = 200
LATERAL_M = (-1.4, 1.4)  # where objects go across the path: the camera sees about +-1 to +-1.5 m


class _Placer:
    """Rejection sampling of footprints (circles) that overlap neither each other nor the corridor."""

    def __init__(self, rng: np.random.Generator, length: float) -> None:
        self.rng, self.length = rng, length
        self.taken: list[tuple[float, float, float]] = []

    def free(self, x: float, y: float, r: float) -> bool:
        return all(math.hypot(x - a, y - b) > r + c + 0.15 for a, b, c in self.taken)

    def clear_of_path(self, x: float, y: float, r: float, half_width: float) -> bool:
        """Outside the corridor, or ahead of the stop point with room to spare."""
        return abs(y) - half_width > CORRIDOR_M or x - r > self.length + 0.9

    def place(
        self,
        r: float,
        y_range: tuple[float, float] = LATERAL_M,
        need_clear: bool = True,
        half_width: float | None = None,
        x_range: tuple[float, float] | None = None,
    ) -> tuple[float, float] | None:
        """A free spot for a footprint of radius ``r`` (``half_width`` across the path, default r)."""
        across = r if half_width is None else half_width
        low, high = x_range or (1.2, self.length + 3.0)
        for _ in range(MAX_TRIES):
            x = float(self.rng.uniform(low, high))
            y = float(self.rng.uniform(*y_range))
            if self.free(x, y, r) and (not need_clear or self.clear_of_path(x, y, r, across)):
                self.taken.append((x, y, r))
                return x, y
        return None


def _u(rng: np.random.Generator, key: str) -> float:
    low, high = RANGES[key]
    return float(rng.uniform(low, high))


def _n(rng: np.random.Generator, key: str) -> int:
    low, high = RANGES[key]
    return int(rng.integers(int(low), int(high) + 1))


def _f(value: float) -> str:
    return f"{value:.4f}"


def random_layout(seed: int, config: Config) -> str:
    """The scene file (TOML text) of the random layout of ``seed``."""
    rng = np.random.default_rng([seed, LAYOUT_SEED])
    length = _u(rng, "path_length_m")
    step = config.traversability.max_step_m
    limit = max_slope_rad(config)
    placer = _Placer(rng, length)
    lines = [
        f'name = "random-{seed}"',
        f'description = "Random layout of seed {seed}: obstacles, pits, kerbs, slopes, grass"',
        "rate_hz = 10.0",
        "",
        "[ground]",
        f"albedo = {_f(float(rng.uniform(0.25, 0.45)))}",
        f"extent = [-5.0, {_f(length + 8.0)}, -6.0, 6.0]",
        "",
        "[robot]",
        "speed = 0.5",
        f"waypoints = [[0.0, 0.0], [{_f(length)}, 0.0]]",
    ]

    def table(kind: str, name: str, **values: object) -> None:
        lines.extend(["", f"[[{kind}]]", f'name = "{name}"'])
        for key, value in values.items():
            if isinstance(value, list):
                lines.append(f"{key} = [{', '.join(_f(float(v)) for v in value)}]")
            elif isinstance(value, int):
                lines.append(f"{key} = {value}")
            else:
                lines.append(f"{key} = {_f(float(value))}")  # type: ignore[arg-type]

    # the long, narrow items first: they find room before the round ones take it
    for name, sign in (("kerb above step", 1.0), ("kerb below step", -1.0)):
        height = step + sign * _u(rng, "kerb_margin_m")
        length_k = float(rng.uniform(0.8, 1.5))
        side = 1.0 if rng.random() < 0.5 else -1.0
        spot = placer.place(length_k / 2, (0.6, 1.2) if side > 0 else (-1.2, -0.6), half_width=0.1)
        if spot:
            table("box", name, centre=list(spot), size=[length_k, 0.2, height], albedo=float(rng.uniform(0.3, 0.7)))
    for name, steep in (("drivable slope", False), ("steep slope", True)):
        angle = limit + math.radians(_u(rng, "steep_slope_deg")) if steep else _u(rng, "drivable_slope") * limit
        run = float(rng.uniform(1.0, 1.8))
        width = float(rng.uniform(0.6, 1.0))
        spot = placer.place(math.hypot(run, width) / 2, half_width=width / 2)
        if spot:
            yaw = 0.0 if rng.random() < 0.5 else 180.0
            start = [spot[0] - math.cos(math.radians(yaw)) * run / 2, spot[1]]
            table("ramp", name, start=start, yaw_deg=yaw, length=run, width=width, height=run * math.tan(angle))
    for k in range(_n(rng, "pits")):
        sx, sy = _u(rng, "pit_width_m"), _u(rng, "pit_width_m")
        depth = _u(rng, "pit_depth_m")
        r, across = math.hypot(sx, sy) / 2, sy / 2
        spot = None
        if k == 0:
            spot = placer.place(r, RANGES["pit_offset_m"], half_width=across, x_range=RANGES["near_pit_x_m"])
        spot = spot or placer.place(r, RANGES["pit_offset_m"], half_width=across)
        if spot:
            table(
                "hole",
                f"pit {k + 1}",
                centre=list(spot),
                size=[sx, sy],
                depth=depth,
                albedo=float(rng.uniform(0.2, 0.5)),
            )
    for k in range(_n(rng, "obstacles")):
        size = _u(rng, "obstacle_size_m")
        height = _u(rng, "obstacle_size_m")
        albedo = float(rng.uniform(0.2, 0.8))
        if rng.random() < 0.5:
            depth = _u(rng, "obstacle_size_m")
            yaw = float(rng.uniform(0.0, 90.0))
            spot = placer.place(math.hypot(size, depth) / 2)
            if spot:
                table("box", f"box {k + 1}", centre=list(spot), size=[depth, size, height], yaw_deg=yaw, albedo=albedo)
        else:
            spot = placer.place(size / 2)
            if spot:
                table("tree", f"trunk {k + 1}", centre=list(spot), radius=size / 2, height=height, albedo=albedo)
    patch = _u(rng, "grass_patch_m")
    spot = placer.place(patch * math.sqrt(0.5))
    if spot:
        for k in range(_n(rng, "stalks")):
            x = spot[0] + float(rng.uniform(-patch / 2, patch / 2))
            y = spot[1] + float(rng.uniform(-patch / 2, patch / 2))
            table(
                "tree",
                f"grass {k + 1}",
                centre=[x, y],
                radius=_u(rng, "stalk_radius_m"),
                height=_u(rng, "stalk_height_m"),
                albedo=float(rng.uniform(0.2, 0.5)),
            )
    return "\n".join(lines) + "\n"


def random_scene(seed: int, config: Config) -> Scene:
    """The random layout of ``seed`` as a scene."""
    return parse_scene(Path(f"random-{seed}.toml"), random_layout(seed, config), config, in_memory=True)
