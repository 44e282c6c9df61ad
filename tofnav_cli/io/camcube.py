"""The raw CamCube capture directory (docs/formats.md) and the four-bucket demodulation of section 3.1.1.

Layout::

    CAPTURE/
      capture.toml          camera, resolution, modulation, integration time, frame kind, clock, intrinsics
      stamps.csv            index,stamp_ns  (one row per frame)
      frames/000000.npz     distance (radial m), amplitude, intensity   -- frame_kind = "distance"
                            m0, m1, m2, m3 (the four phase samples)     -- frame_kind = "phase"
"""

from __future__ import annotations

import csv
import io
import tomllib
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.core.tof import unambiguous_range_m
from tofnav_cli.errors import InputError
from tofnav_cli.io.damage import Damage, check_frame_size, refuse_or_warn, strict
from tofnav_cli.io.writer import commit_path, discard_path, temporary_path

FRAME_KINDS = ("distance", "phase")
ZIP_MEMBER_TIME = (1980, 1, 1, 0, 0, 0)  # the zip epoch, for every member: same arrays, same bytes
# deflate's fastest level: noisy float32 frames shrink by 0.5 % more at level 6, which takes 1.3 to 1.6
# times as long (benchmarks/frame_archives.py, docs/benchmarks.md)
ZIP_LEVEL = 1
Image = npt.NDArray[np.float32]


@dataclass
class Demodulated:
    amplitude: Image  # M
    offset: Image  # B
    phase: Image  # radians in [0, 2 pi)
    distance: Image  # radial metres


def demodulate(m0: Image, m1: Image, m2: Image, m3: Image, modulation_frequency_hz: float) -> Demodulated:
    """Four-bucket sampling: M = sqrt((m0-m2)^2 + (m1-m3)^2) / 2, B = mean, phi = atan2(m0-m2, m1-m3).

    D = L * phi / (2 pi) with L = c / (2 f) the unambiguous range (7.5 m at 20 MHz).
    """
    a = np.asarray(m0, np.float64) - np.asarray(m2, np.float64)
    b = np.asarray(m1, np.float64) - np.asarray(m3, np.float64)
    amplitude = np.sqrt(a * a + b * b) / 2.0
    offset = (np.asarray(m0, np.float64) + m1 + m2 + m3) / 4.0
    phase = np.mod(np.arctan2(a, b), 2.0 * np.pi)
    distance = unambiguous_range_m(modulation_frequency_hz) * phase / (2.0 * np.pi)
    return Demodulated(
        amplitude.astype(np.float32), offset.astype(np.float32), phase.astype(np.float32), distance.astype(np.float32)
    )


@dataclass
class CaptureInfo:
    width: int
    height: int
    modulation_frequency_hz: float
    integration_time_us: float
    frame_kind: str
    camera: CameraModel
    camera_name: str = "PMD CamCube 3.0"
    frame_id: str = "camera"
    clock: str = "stamp_ns: nanoseconds since the Unix epoch"
    extra: dict[str, Any] = field(default_factory=dict)


def _toml_scalar(value: Any) -> str:
    if isinstance(value, str):
        return '"' + value.replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_scalar(v) for v in value) + "]"
    return repr(float(value)) if isinstance(value, float) else str(value)


def save_frame_archive(path: Path, arrays: dict[str, Image]) -> None:
    """The arrays as a compressed .npz (``NAME.npy`` members, read by ``np.load``) whose members carry
    a fixed time instead of the clock's (``np.savez_compressed`` stamps the current time), so that the
    same arrays always give the same bytes."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            member = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_MEMBER_TIME)
            member.external_attr = 0o644 << 16
            buffer = io.BytesIO()
            np.lib.format.write_array(buffer, np.asarray(array, np.float32), allow_pickle=False)
            archive.writestr(member, buffer.getbuffer(), zipfile.ZIP_DEFLATED, ZIP_LEVEL)


class CamCubeWriter:
    """Writes a capture directory under a temporary name; renamed into place on close.

    Reproducible: the same frames and metadata always give byte-identical files.
    """

    def __init__(self, path: Path | str, info: CaptureInfo) -> None:
        if info.frame_kind not in FRAME_KINDS:
            raise InputError(f"frame kind {info.frame_kind!r}: expected one of {', '.join(FRAME_KINDS)}")
        self.final = Path(str(path).rstrip("/"))
        self.final.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = temporary_path(self.final)
        discard_path(self.tmp)
        (self.tmp / "frames").mkdir(parents=True)
        self.info = info
        self._stamps: list[int] = []

    def write_distance(self, stamp_ns: int, distance: Image, amplitude: Image, intensity: Image) -> None:
        self._write(stamp_ns, {"distance": distance, "amplitude": amplitude, "intensity": intensity}, "distance")

    def write_phase(self, stamp_ns: int, m0: Image, m1: Image, m2: Image, m3: Image) -> None:
        self._write(stamp_ns, {"m0": m0, "m1": m1, "m2": m2, "m3": m3}, "phase")

    def _write(self, stamp_ns: int, arrays: dict[str, Image], kind: str) -> None:
        if kind != self.info.frame_kind:
            raise ValueError(f"capture holds {self.info.frame_kind} frames, not {kind}")
        index = len(self._stamps)
        save_frame_archive(self.tmp / "frames" / f"{index:06d}.npz", arrays)
        self._stamps.append(int(stamp_ns))

    def close(self) -> None:
        info = self.info
        cam = info.camera
        lines = [
            "# tofnav raw CamCube capture (docs/formats.md)",
            "format_version = 1",
            f"frames = {len(self._stamps)}",
            f"frame_kind = {_toml_scalar(info.frame_kind)}",
            f"clock = {_toml_scalar(info.clock)}",
            "",
            "[camera]",
            f"model = {_toml_scalar(info.camera_name)}",
            f"frame_id = {_toml_scalar(info.frame_id)}",
            f"width = {info.width}",
            f"height = {info.height}",
            f"modulation_frequency_hz = {_toml_scalar(float(info.modulation_frequency_hz))}",
            f"integration_time_us = {_toml_scalar(float(info.integration_time_us))}",
            "",
            "[intrinsics]",
            f"fx = {cam.fx!r}",
            f"fy = {cam.fy!r}",
            f"cx = {cam.cx!r}",
            f"cy = {cam.cy!r}",
            f"distortion_model = {_toml_scalar(cam.distortion_model)}",
            f"distortion = {_toml_scalar([float(d) for d in cam.distortion])}",
        ]
        if info.extra:
            lines += ["", "[extra]"] + [f"{k} = {_toml_scalar(v)}" for k, v in info.extra.items()]
        (self.tmp / "capture.toml").write_text("\n".join(lines) + "\n", encoding="utf-8")
        with (self.tmp / "stamps.csv").open("w", newline="", encoding="utf-8") as handle:
            out = csv.writer(handle)
            out.writerow(["index", "stamp_ns"])
            out.writerows(enumerate(self._stamps))
        commit_path(self.tmp, self.final)

    def abort(self) -> None:
        discard_path(self.tmp)

    def __enter__(self) -> CamCubeWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _member_shape(archive: zipfile.ZipFile, key: str) -> tuple[int, ...] | None:
    """The array shape in a .npy member's header, read before its data is."""
    with archive.open(f"{key}.npy") as handle:
        version = np.lib.format.read_magic(handle)
        if version == (1, 0):
            shape, _, _ = np.lib.format.read_array_header_1_0(handle)
        elif version == (2, 0):
            shape, _, _ = np.lib.format.read_array_header_2_0(handle)
        else:
            return None
    return tuple(int(v) for v in shape)


def is_capture(path: Path) -> bool:
    return path.is_dir() and (path / "capture.toml").is_file()


def _ends_with_newline(path: Path) -> bool:
    with path.open("rb") as handle:
        handle.seek(0, 2)
        if handle.tell() == 0:
            return False
        handle.seek(-1, 2)
        return handle.read(1) == b"\n"


def _cut_short(stamps: list[int], declared: Any) -> bool:
    """Whether an unterminated last row is cut: the file holds fewer rows than declared, or its stamp
    runs back (a stamp that lost digits is far smaller than the one before)."""
    short = isinstance(declared, int) and declared > len(stamps)
    return short or (len(stamps) > 1 and stamps[-1] < stamps[-2])


class CamCubeCapture:
    """Reads a capture directory into ToF frames (points through the camera model)."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        meta_path = self.path / "capture.toml"
        if not meta_path.is_file():
            raise InputError(f"{self.path}: not a CamCube capture (no capture.toml)")
        try:
            meta = tomllib.loads(meta_path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"{meta_path}: not valid TOML ({exc})") from exc
        try:
            camera, intr = meta["camera"], meta["intrinsics"]
            self.info = CaptureInfo(
                width=int(camera["width"]),
                height=int(camera["height"]),
                modulation_frequency_hz=float(camera["modulation_frequency_hz"]),
                integration_time_us=float(camera["integration_time_us"]),
                frame_kind=str(meta["frame_kind"]),
                camera=CameraModel(
                    int(camera["width"]),
                    int(camera["height"]),
                    float(intr["fx"]),
                    float(intr["fy"]),
                    float(intr["cx"]),
                    float(intr["cy"]),
                    tuple(float(d) for d in intr.get("distortion", [0, 0, 0, 0, 0])),
                    str(intr.get("distortion_model", "plumb_bob")),
                ),
                camera_name=str(camera.get("model", "PMD CamCube 3.0")),
                frame_id=str(camera.get("frame_id", "camera")),
                clock=str(meta.get("clock", "")),
                extra=dict(meta.get("extra", {})),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"{meta_path}: missing or malformed entry {exc}") from exc
        if self.info.frame_kind not in FRAME_KINDS:
            raise InputError(f"{meta_path}: frame_kind {self.info.frame_kind!r}, expected distance or phase")
        check_frame_size(self.info.width, self.info.height, str(meta_path))
        self.damage: Damage | None = None
        self._warned = False
        self.stamps = self._read_stamps(meta.get("frames"))
        declared = int(meta.get("frames", len(self.stamps)))
        if declared > len(self.stamps) and self.stamps:
            self._damaged(f"stamps.csv ends after {len(self.stamps)} of the {declared} frames capture.toml declares")
        elif declared != len(self.stamps):
            raise InputError(
                f"{self.path / 'stamps.csv'}: {len(self.stamps)} rows, capture.toml declares {declared} frames"
            )
        missing = [i for i in range(len(self.stamps)) if not self.frame_path(i).is_file()]
        for index in missing:
            self._damaged(f"frame {index} (missing)")
        if self.damage is not None:
            self.damage.messages = len(self.stamps) - len(missing)

    def frame_path(self, index: int) -> Path:
        return self.path / "frames" / f"{index:06d}.npz"

    def _damaged(self, what: str) -> None:
        """Note a damaged or missing part; refused at once when reading is strict."""
        if self.damage is None:
            self.damage = Damage(self.path, "damaged frames", "frames left out")
        self.damage.skipped.append(what)
        if strict():
            raise InputError(f"{self.path}: {what} (refused: --strict)")

    def skip_frame(self, index: int, error: InputError) -> None:
        """Leave out a frame that cannot be read, named; the error itself under --strict."""
        if strict():
            raise error
        if self.damage is None or f"frame {index} (missing)" not in self.damage.skipped:
            self._damaged(f"frame {index} ({str(error).split(': ', 1)[-1]})")

    def warn_damage(self, frames: int) -> None:
        """The one warning line for the damage met so far (once per capture)."""
        if self.damage is not None and not self._warned:
            self._warned = True
            self.damage.messages = frames
            refuse_or_warn(self.damage, frames)

    def _read_stamps(self, declared: Any) -> list[int]:
        path = self.path / "stamps.csv"
        if not path.is_file():
            raise InputError(f"{path}: missing (expected index,stamp_ns rows)")
        stamps: list[int] = []
        try:
            with path.open(newline="", encoding="utf-8") as handle:
                rows = list(csv.DictReader(handle))
        except (UnicodeDecodeError, csv.Error) as exc:
            raise InputError(f"{path}: not a CSV of UTF-8 text ({exc}); expected index,stamp_ns rows") from None
        for number, row in enumerate(rows, 1):
            try:
                stamps.append(int(row["stamp_ns"]))
            except (KeyError, TypeError, ValueError) as exc:
                if number == len(rows) and stamps:
                    break  # a last row cut short: the frames before it are complete
                raise InputError(f"{path}: row {number} has no integer stamp_ns") from exc
        else:
            if stamps and not _ends_with_newline(path) and _cut_short(stamps, declared):
                stamps.pop()  # an unterminated last row that lost digits
        return stamps

    def __len__(self) -> int:
        return len(self.stamps)

    def read_arrays(self, index: int) -> dict[str, Image]:
        path = self.frame_path(index)
        try:
            with np.load(path, allow_pickle=False) as data:
                for key in data.files:
                    shape = _member_shape(data.zip, key)
                    if shape is not None and len(shape) == 2:
                        check_frame_size(shape[1], shape[0], f"{path} '{key}'")
                arrays = {k: np.asarray(data[k], np.float32) for k in data.files}
        except FileNotFoundError as exc:
            raise InputError(f"{path}: frame {index} is missing") from exc
        except InputError:
            raise
        except Exception as exc:  # zlib, zipfile, numpy's header parser: a damaged archive raises any of them
            raise InputError(f"{path}: frame {index} is corrupt ({type(exc).__name__}: {exc})") from exc
        needed = (
            ("distance", "amplitude", "intensity") if self.info.frame_kind == "distance" else ("m0", "m1", "m2", "m3")
        )
        shape = (self.info.height, self.info.width)
        for key in needed:
            if key not in arrays:
                raise InputError(f"{path}: frame {index} has no '{key}' array (frame_kind {self.info.frame_kind})")
            if arrays[key].shape != shape:
                raise InputError(f"{path}: '{key}' is {arrays[key].shape}, capture.toml says {shape}")
        return arrays

    def frames(
        self, start_ns: int | None = None, end_ns: int | None = None, max_frames: int | None = None
    ) -> Iterator[ToFFrame]:
        camera = self.info.camera
        rays = camera.pixel_rays()
        count = 0
        for index, stamp in enumerate(self.stamps):
            if (start_ns is not None and stamp < start_ns) or (end_ns is not None and stamp > end_ns):
                continue
            if max_frames is not None and count >= max_frames:
                break
            try:
                arrays = self.read_arrays(index)
            except InputError as error:
                self.skip_frame(index, error)
                continue
            if self.info.frame_kind == "phase":
                demod = demodulate(
                    arrays["m0"], arrays["m1"], arrays["m2"], arrays["m3"], self.info.modulation_frequency_hz
                )
                distance, amplitude, intensity = demod.distance, demod.amplitude, demod.offset
            else:
                distance, amplitude, intensity = arrays["distance"], arrays["amplitude"], arrays["intensity"]
            ok = np.isfinite(distance) & (distance > 0)
            points = (rays * np.where(ok, distance, np.nan)[..., np.newaxis]).astype(np.float32)
            yield ToFFrame(stamp, self.info.frame_id, points, amplitude, intensity, ok, camera, True, index)
            count += 1
        self.warn_damage(count)
