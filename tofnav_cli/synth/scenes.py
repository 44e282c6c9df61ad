"""Scene files (TOML) of the synthetic recordings: objects, robot trajectory, mounting, sensor settings.

The scene files live in ``datasets/`` at the repository root; :func:`datasets_dir` finds them beside
the package (``Path(__file__).parents[2] / "datasets"``) unless ``TOFNAV_DATASETS`` names another
directory. The format is documented in docs/synthetic.md.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tofnav_cli.config import Config, TransformConfig
from tofnav_cli.errors import InputError
from tofnav_cli.synth import raycast
from tofnav_cli.synth.artifacts import ArtifactParams, artifact_params
from tofnav_cli.synth.raycast import LABEL_GROUND, LABEL_HOLE, LABEL_OBSTACLE, SceneGeometry, Surface
from tofnav_cli.synth.sensor import SensorParams

ENV_DATASETS = "TOFNAV_DATASETS"
OBJECT_KINDS = ("box", "wall", "tree", "stairs", "ramp", "hole")


def datasets_dir() -> Path:
    """The directory of the scene files: ``$TOFNAV_DATASETS`` or ``datasets/`` beside the package."""
    env = os.environ.get(ENV_DATASETS)
    return Path(env) if env else Path(__file__).resolve().parents[2] / "datasets"


@dataclass
class OdometryDrift:
    """Wheel odometry errors: a scale error on distance, a yaw-rate bias and white noise on both."""

    scale_error: float = 0.01  # travelled distance is over-reported by this fraction
    yaw_bias_deg_per_m: float = 0.3  # heading drift per metre travelled
    linear_noise: float = 0.005  # std of the per-step distance error, fraction of the step
    angular_noise_deg: float = 0.05  # std of the per-step heading error


@dataclass
class Scene:
    name: str
    path: Path
    description: str
    objects: list[dict[str, Any]]
    ground_albedo: float
    ground_extent: tuple[float, float, float, float]
    start: tuple[float, float, float]  # x, y, yaw (rad) of base_footprint in the world (= odom at t = 0)
    waypoints: list[tuple[float, float]]
    speed_mps: float
    frames: int | None  # None: static 100, driven the whole path
    rate_hz: float
    tf_chain: list[TransformConfig]
    sensor: SensorParams
    odometry: OdometryDrift = field(default_factory=OdometryDrift)
    artifacts: ArtifactParams = field(default_factory=ArtifactParams)
    text: str | None = None  # the scene file's content when it exists only in memory (random layouts)

    @property
    def source(self) -> bytes:
        """The scene file's bytes (digested into the recording's metadata)."""
        return self.text.encode() if self.text is not None else self.path.read_bytes()

    @property
    def driven(self) -> bool:
        return len(self.waypoints) >= 2

    def default_frames(self, rate_hz: float) -> int:
        """The file's ``frames``, else 100 for a static scene and the whole path for a driven one."""
        if self.frames is not None:
            return self.frames
        if not self.driven:
            return 100
        return math.floor(path_length(self.waypoints) / self.speed_mps * rate_hz) + 1

    def summary(self) -> dict[str, Any]:
        kinds: dict[str, int] = {}
        for obj in self.objects:
            kinds[obj["kind"]] = kinds.get(obj["kind"], 0) + 1
        length = path_length(self.waypoints) if self.driven else 0.0
        return {
            "name": self.name,
            "path": str(self.path),
            "description": self.description,
            "objects": kinds,
            "driven": self.driven,
            "path_length_m": round(length, 3),
            "frames": self.frames,
            "rate_hz": self.rate_hz,
        }


def path_length(points: list[tuple[float, float]]) -> float:
    if len(points) < 2:
        return 0.0
    p = np.asarray(points, np.float64)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def list_scenes() -> list[Path]:
    folder = datasets_dir()
    return sorted(folder.glob("*.toml")) if folder.is_dir() else []


def resolve_scene(name_or_path: str) -> Path:
    """A scene name from ``datasets/`` or a path to a scene file."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        if not candidate.is_file():
            raise InputError(f"{candidate}: scene file not found")
        return candidate
    named = datasets_dir() / f"{name_or_path}.toml"
    if named.is_file():
        return named
    known = ", ".join(p.stem for p in list_scenes()) or "none"
    raise InputError(f"scene '{name_or_path}': not a file and not in {datasets_dir()} (known scenes: {known})")


class _Reader:
    """Typed access to a TOML table; errors name the file and the key."""

    def __init__(self, path: Path, table: dict[str, Any], where: str) -> None:
        self.path, self.table, self.where = path, table, where
        self.used: set[str] = set()

    def _fail(self, key: str, expected: str) -> InputError:
        value = self.table.get(key)
        return InputError(f"{self.path}: {self.where}{key}: expected {expected}, got {value!r}")

    def _required(self, key: str, expected: str) -> Any:
        """The key's value (marked used); a missing key is an InputError."""
        self.used.add(key)
        if key not in self.table:
            raise InputError(f"{self.path}: {self.where}{key}: missing (expected {expected})")
        return self.table[key]

    def number(
        self, key: str, default: float | None = None, positive: bool = False, minimum: float | None = None
    ) -> float:
        if default is not None and key not in self.table:
            self.used.add(key)
            return default
        value = self._required(key, "a number")
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self._fail(key, "a number")
        if positive and value <= 0:
            raise self._fail(key, "a number > 0")
        if minimum is not None and value < minimum:
            raise self._fail(key, f"a number >= {minimum}")
        return float(value)

    def vector(self, key: str, length: int, default: list[float] | None = None) -> list[float]:
        if default is not None and key not in self.table:
            self.used.add(key)
            return default
        value = self._required(key, f"{length} numbers")
        if (
            not isinstance(value, list)
            or len(value) != length
            or any(isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) for v in value)
        ):
            raise self._fail(key, f"a list of {length} numbers")
        return [float(v) for v in value]

    def text(self, key: str, default: str) -> str:
        self.used.add(key)
        value = self.table.get(key, default)
        if not isinstance(value, str):
            raise self._fail(key, "a string")
        return value

    def done(self) -> None:
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            raise InputError(
                f"{self.path}: {self.where}{unknown[0]}: unknown key (expected one of: {', '.join(sorted(self.used))})"
            )


def _albedo(reader: _Reader, default: float) -> float:
    value = reader.number("albedo", default)
    if not 0.0 < value <= 1.0:
        raise reader._fail("albedo", "a number in (0, 1]")
    return value


def _object(path: Path, kind: str, index: int, table: Any) -> dict[str, Any]:
    where = f"[[{kind}]] #{index + 1} "
    if not isinstance(table, dict):
        raise InputError(f"{path}: {where}: expected a table")
    r = _Reader(path, table, where)
    obj: dict[str, Any] = {"kind": kind, "name": r.text("name", f"{kind}{index + 1}")}
    if kind == "box":
        obj.update(centre=r.vector("centre", 2), size=r.vector("size", 3), yaw=math.radians(r.number("yaw_deg", 0.0)))
        if min(obj["size"]) <= 0:
            raise r._fail("size", "three sizes > 0")
        obj["albedo"] = _albedo(r, 0.5)
    elif kind == "wall":
        obj.update(start=r.vector("start", 2), end=r.vector("end", 2), height=r.number("height", 1.5, positive=True))
        obj.update(thickness=r.number("thickness", 0.1, positive=True), albedo=_albedo(r, 0.6))
        if obj["start"] == obj["end"]:
            raise r._fail("end", "a point different from start")
    elif kind == "tree":
        obj.update(centre=r.vector("centre", 2), radius=r.number("radius", 0.15, positive=True))
        obj.update(height=r.number("height", 3.0, positive=True), albedo=_albedo(r, 0.3))
    elif kind == "stairs":
        obj.update(start=r.vector("start", 2), yaw=math.radians(r.number("yaw_deg", 0.0)))
        obj.update(width=r.number("width", 1.2, positive=True), steps=int(r.number("steps", 4, positive=True)))
        obj.update(
            rise=r.number("rise", 0.15, positive=True),
            run=r.number("run", 0.3, positive=True),
            albedo=_albedo(r, 0.5),
        )
    elif kind == "ramp":
        obj.update(start=r.vector("start", 2), yaw=math.radians(r.number("yaw_deg", 0.0)))
        obj.update(length=r.number("length", 2.0, positive=True), width=r.number("width", 1.0, positive=True))
        obj.update(height=r.number("height", 0.2, positive=True), albedo=_albedo(r, 0.5))
    elif kind == "hole":
        obj.update(
            centre=r.vector("centre", 2),
            size=r.vector("size", 2),
            depth=r.number("depth", 0.5, positive=True),
        )
        if min(obj["size"]) <= 0:
            raise r._fail("size", "two sizes > 0")
        obj["albedo"] = _albedo(r, 0.3)
    r.done()
    return obj


def load_scene(name_or_path: str | Path, config: Config) -> Scene:
    """Read and validate a scene file (InputError naming the file and the key on bad content)."""
    path = resolve_scene(str(name_or_path))
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a valid TOML file ({exc})") from exc
    return parse_scene(path, text, config)


def parse_scene(path: Path, text: str, config: Config, in_memory: bool = False) -> Scene:
    """A scene from the text of a scene file; ``path`` names it in errors (``in_memory``: no file)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not a valid TOML file ({exc})") from exc
    top = _Reader(path, data, "")
    name = top.text("name", path.stem)
    description = top.text("description", "")
    frames = int(top.number("frames", positive=True)) if "frames" in data else None
    top.used.add("frames")
    rate = top.number("rate_hz", 20.0, positive=True)
    objects: list[dict[str, Any]] = []
    for kind in OBJECT_KINDS:
        top.used.add(kind)
        items = data.get(kind, [])
        if not isinstance(items, list):
            raise InputError(f"{path}: {kind}: expected an array of tables ([[{kind}]])")
        objects += [_object(path, kind, i, item) for i, item in enumerate(items)]
    top.used.update({"ground", "robot", "mounting", "sensor", "odometry", "artifacts"})
    top.done()

    ground = _Reader(path, _table(path, data, "ground"), "[ground] ")
    ground_albedo = _albedo(ground, 0.35)
    extent = ground.vector("extent", 4, [-30.0, 30.0, -30.0, 30.0])
    if extent[0] >= extent[1] or extent[2] >= extent[3]:
        raise ground._fail("extent", "[x0, x1, y0, y1] with x0 < x1 and y0 < y1")
    ground.done()

    robot = _Reader(path, _table(path, data, "robot"), "[robot] ")
    start = robot.vector("start", 3, [0.0, 0.0, 0.0])
    speed = robot.number("speed", 0.5, positive=True)
    robot.used.add("waypoints")
    raw_wp = robot.table.get("waypoints", [])
    if not isinstance(raw_wp, list) or any(
        not isinstance(p, list) or len(p) != 2 or any(isinstance(v, bool) or not isinstance(v, int | float) for v in p)
        for p in raw_wp
    ):
        raise robot._fail("waypoints", "a list of [x, y] pairs")
    waypoints = [(float(p[0]), float(p[1])) for p in raw_wp]
    robot.done()
    if waypoints:
        start = [
            waypoints[0][0],
            waypoints[0][1],
            math.degrees(math.atan2(waypoints[1][1] - waypoints[0][1], waypoints[1][0] - waypoints[0][0]))
            if len(waypoints) > 1
            else start[2],
        ]

    tf_chain = [
        dataclasses.replace(tf, translation=list(tf.translation), rpy=list(tf.rpy)) for tf in config.frames.tf_chain
    ]
    mounting = data.get("mounting", [])
    if not isinstance(mounting, list):
        raise InputError(f"{path}: mounting: expected an array of tables ([[mounting]])")
    for i, item in enumerate(mounting):
        where = f"[[mounting]] #{i + 1} "
        if not isinstance(item, dict):
            raise InputError(f"{path}: {where}: expected a table")
        m = _Reader(path, item, where)
        parent, child = m.text("parent", ""), m.text("child", "")
        match = next((tf for tf in tf_chain if tf.parent == parent and tf.child == child), None)
        if match is None:
            known = ", ".join(f"{tf.parent}->{tf.child}" for tf in tf_chain)
            raise InputError(f"{path}: {where}parent/child: {parent}->{child} is not in the TF chain ({known})")
        match.translation = m.vector("translation", 3, match.translation)
        match.rpy = m.vector("rpy", 3, match.rpy)
        m.done()

    sensor_table = _table(path, data, "sensor")
    known_params = {f.name: f for f in dataclasses.fields(SensorParams)}
    defaults = SensorParams.of(config.camera)
    values: dict[str, float] = {}
    sensor_reader = _Reader(path, sensor_table, "[sensor] ")
    for key in sensor_table:
        if key in known_params:
            values[key] = sensor_reader.number(key, minimum=0.0)
    sensor_reader.done()
    sensor = dataclasses.replace(defaults, **values)

    odo = _Reader(path, _table(path, data, "odometry"), "[odometry] ")
    base = OdometryDrift()
    drift = OdometryDrift(
        scale_error=odo.number("scale_error", base.scale_error),
        yaw_bias_deg_per_m=odo.number("yaw_bias_deg_per_m", base.yaw_bias_deg_per_m),
        linear_noise=odo.number("linear_noise", base.linear_noise, minimum=0.0),
        angular_noise_deg=odo.number("angular_noise_deg", base.angular_noise_deg, minimum=0.0),
    )
    odo.done()
    artifacts = artifact_params(_table(path, data, "artifacts"), f"{path}: [artifacts] ")
    return Scene(
        name=name,
        path=path,
        description=description,
        objects=objects,
        ground_albedo=ground_albedo,
        ground_extent=(extent[0], extent[1], extent[2], extent[3]),
        start=(start[0], start[1], math.radians(start[2])),
        waypoints=waypoints,
        speed_mps=speed,
        frames=frames,
        rate_hz=rate,
        tf_chain=tf_chain,
        sensor=sensor,
        odometry=drift,
        artifacts=artifacts,
        text=text if in_memory else None,
    )


def _table(path: Path, data: dict[str, Any], key: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise InputError(f"{path}: [{key}]: expected a table")
    return value


def max_slope_rad(config: Config) -> float:
    """Steepest traversable surface: ``traversability.max_slope_deg`` or derived from the camera limits.

    The thesis keeps a normal whose camera-frame y component is at most -normal_limit_camera[1]
    (pointing up in the image). For a camera pitched down by p, a surface tilted by s away from any
    azimuth keeps that when cos(s + p) >= |limit|, so the limit is acos(|limit|) - p, p the pitch of
    the camera orientation the limit was stated for (``traversability.limit_camera_rpy``): the robot's
    limit, the same for every mounting.
    """
    if config.traversability.max_slope_deg >= 0:
        return math.radians(config.traversability.max_slope_deg)
    from tofnav_cli.core.transforms import matrix_from_rpy

    m = matrix_from_rpy([0.0, 0.0, 0.0], config.traversability.limit_camera_rpy)
    up_in_image = -m[:3, 1]  # camera -y in base_footprint
    pitch = math.acos(float(np.clip(up_in_image[2], -1.0, 1.0)))
    limit = abs(config.traversability.normal_limit_camera[1])
    return max(0.0, math.acos(limit) - pitch)


def scene_geometry(scene: Scene, config: Config) -> SceneGeometry:
    """The scene's surfaces with their truth labels (see docs/synthetic.md for the rules)."""
    max_step = config.traversability.max_step_m
    slope = max_slope_rad(config)

    def tall(height: float) -> int:
        return LABEL_OBSTACLE if height > max_step else LABEL_GROUND

    surfaces: list[Surface] = []
    holes: list[list[float]] = []
    for obj in scene.objects:
        kind, name = obj["kind"], obj["name"]
        if kind == "box":
            surfaces.append(
                raycast.box(name, obj["centre"], obj["size"], obj["yaw"], tall(obj["size"][2]), albedo=obj["albedo"])
            )
        elif kind == "wall":
            a, b = np.asarray(obj["start"]), np.asarray(obj["end"])
            length = float(np.linalg.norm(b - a))
            yaw = math.atan2(b[1] - a[1], b[0] - a[0])
            size = [length, obj["thickness"], obj["height"]]
            surfaces.append(raycast.box(name, (a + b) / 2, size, yaw, tall(obj["height"]), albedo=obj["albedo"]))
        elif kind == "tree":
            surfaces.append(
                raycast.cylinder(
                    name,
                    obj["centre"],
                    obj["radius"],
                    obj["height"],
                    tall(obj["height"]),
                    albedo=obj["albedo"],
                )
            )
        elif kind == "stairs":
            direction = np.array([math.cos(obj["yaw"]), math.sin(obj["yaw"])])
            for k in range(obj["steps"]):
                height = obj["rise"] * (k + 1)
                depth = obj["run"] * (obj["steps"] - k)
                centre = np.asarray(obj["start"]) + direction * (obj["run"] * k + depth / 2)
                # every step is a block from the ground up to its tread: the flights are solid
                surfaces.append(
                    raycast.box(
                        f"{name} step {k + 1}",
                        centre,
                        [depth, obj["width"], height],
                        obj["yaw"],
                        tall(obj["rise"]),
                        albedo=obj["albedo"],
                    )
                )
        elif kind == "ramp":
            angle = math.atan2(obj["height"], obj["length"])
            top = LABEL_GROUND if angle <= slope else LABEL_OBSTACLE
            surfaces += raycast.ramp(
                name,
                obj["start"],
                obj["yaw"],
                obj["length"],
                obj["width"],
                height=obj["height"],
                top_label=top,
                side_label=tall(obj["height"]),
                albedo=obj["albedo"],
            )
        elif kind == "hole":
            cx, cy = obj["centre"]
            sx, sy = obj["size"]
            rect = [cx - sx / 2, cx + sx / 2, cy - sy / 2, cy + sy / 2]
            holes.append(rect)
            surfaces.append(raycast.hole_pit(name, rect, obj["depth"], LABEL_HOLE, obj["albedo"]))
    surfaces.insert(0, raycast.ground_with_holes(scene.ground_extent, holes, LABEL_GROUND, scene.ground_albedo))
    return SceneGeometry(surfaces)
