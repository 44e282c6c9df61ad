"""Whether and with which threshold a run's amplitude filter runs (``[amplitude_filter]`` applies, mode).

The thesis's threshold (200, section 3.2.1) is in CamCube units. A lidar's intensity (0..2) or a frame
without any amplitude is on no such scale: the filter would remove every point, so by default it runs
only on an amplitude that is a ToF amplitude. In mode ``noise`` the threshold is derived from the range
noise of the recording's first frames (``chain/amplitude_noise.py``), and the fitted noise model replaces
the configured one (``average_filter.noise_scale``, ``noise_floor_m``) for the rest of the chain.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from tofnav_cli.chain.amplitude_noise import NoiseFit, fit_noise
from tofnav_cli.config import Config
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.io.calibration_files import Calibration
from tofnav_cli.io.damage import warn
from tofnav_cli.text import printable


@dataclass(frozen=True)
class AmplitudeSetting:
    """The amplitude filter as the run applies it, and why."""

    config: Config  # the run's configuration: the filter's enabled flag, threshold and noise model resolved
    applied: bool
    reason: str
    fit: NoiseFit | None = None
    fit_frames: int = 0

    def summary(self) -> dict[str, object]:
        a = self.config.amplitude_filter
        out: dict[str, object] = {
            "applied": self.applied,
            "mode": a.mode,
            "threshold": round(a.threshold, 3) if self.applied else None,
            "reason": self.reason,
        }
        if self.fit is not None:
            out["noise_model"] = {
                "scale": round(self.fit.scale, 6),
                "floor_m": round(self.fit.floor_m, 6),
                "limit_m": self.fit.limit_m,
                "frames": self.fit_frames,
                "samples": self.fit.samples,
            }
        return out


def tof_scale(frame: ToFFrame, calibration: Calibration | None) -> str | None:
    """Why the frame's amplitude is on a ToF scale, or None."""
    if frame.amplitude_channel == "amplitude":
        return "a channel named amplitude"
    if calibration is not None and calibration.depth is not None:
        return "a depth correction fitted to this camera's amplitude (--calib)"
    return None


def _with_filter(config: Config, **changes: Any) -> Config:
    return dataclasses.replace(config, amplitude_filter=dataclasses.replace(config.amplitude_filter, **changes))


def resolve_amplitude(
    config: Config,
    first: ToFFrame,
    frames: Iterable[ToFFrame],
    *,
    calibration: Calibration | None,
    where: str,
) -> AmplitudeSetting:
    """Decide from the first frame whether the filter applies; in mode noise fit the threshold on ``frames``.

    Says on stderr, once, why it is skipped or which threshold was derived.
    """
    a, where = config.amplitude_filter, printable(where)
    if not a.enabled or a.applies == "never":
        why = "amplitude_filter.enabled = false" if not a.enabled else 'amplitude_filter.applies = "never"'
        return AmplitudeSetting(_with_filter(config, enabled=False), False, why)
    scale = tof_scale(first, calibration)
    if a.applies == "auto" and scale is None:
        channel = first.amplitude_channel
        what = f"its field '{printable(channel)}'" if channel else "no amplitude channel"
        reason = f"the amplitude is {what}, not a ToF amplitude"
        warn(f'{where}: amplitude filter skipped: {reason} (amplitude_filter.applies = "always" runs it)')
        return AmplitudeSetting(_with_filter(config, enabled=False), False, reason)
    reason = scale or 'amplitude_filter.applies = "always"'
    if a.mode != "noise":
        return AmplitudeSetting(config, True, reason)
    used = list(frames)
    fit = fit_noise(used, a.noise_limit_m)
    if fit is None or fit.threshold is None:
        why = (
            ("the frames are not organized" if not first.organized else "too few pixels with both row neighbours")
            if fit is None
            else f"the noise floor {fit.floor_m:.4f} m exceeds amplitude_filter.noise_limit_m {a.noise_limit_m:g} m"
        )
        warn(
            f"{where}: amplitude threshold not derived from the range noise of {len(used)} frames ({why}); "
            f"amplitude_filter.threshold {a.threshold:g} used"
        )
        return AmplitudeSetting(config, True, f"{reason}; mode noise failed: {why}", fit, len(used))
    threshold = fit.threshold
    sys.stderr.write(
        f"tofnav: {where}: amplitude threshold {threshold:.4g} derived from the range noise of "
        f"{len(used)} frames (noise = hypot({fit.scale:.4g} / amplitude, {fit.floor_m:.4f} m), "
        f"{a.noise_limit_m:g} m at the threshold)\n"
    )
    resolved = _with_filter(config, threshold=threshold)
    if config.average_filter.noise_scale > 0.0:
        # the chain's other readers of the noise model (average tolerance, far holes) take the fitted one:
        # in the CamCube's constants an amplitude in other units would mean another noise
        noise = dataclasses.replace(config.average_filter, noise_scale=fit.scale, noise_floor_m=fit.floor_m)
        resolved = dataclasses.replace(resolved, average_filter=noise)
    return AmplitudeSetting(resolved, True, reason, fit, len(used))
