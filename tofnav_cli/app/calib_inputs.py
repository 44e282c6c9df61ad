"""What the chain does with a calibration directory (``--calib DIR``): depth correction, re-projection.

The files are read by :func:`tofnav_cli.io.calibration_files.load_calibration` (docs/calibration.md).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.core.depth_correction import correct_frame
from tofnav_cli.core.frames import ToFFrame
from tofnav_cli.errors import InputError
from tofnav_cli.io.calibration_files import Calibration


def correct_depth(frame: ToFFrame, calibration: Calibration) -> ToFFrame:
    """The frame with the calibration's depth correction applied (unchanged when there is none)."""
    if calibration.depth is None:
        return frame
    return correct_frame(frame, calibration.depth)


def reproject(frame: ToFFrame, camera: CameraModel, zdepth: bool) -> ToFFrame:
    """The frame's measurements re-projected through another camera model.

    A depth image measured z-depth (REP 118), a ToF cloud or capture the radial range; that measurement
    is kept and the rays change.
    """
    if not frame.organized or (frame.height, frame.width) != (camera.height, camera.width):
        raise InputError(
            f"calibration intrinsics are {camera.width}x{camera.height}, "
            f"the frames {frame.width}x{frame.height}{'' if frame.organized else ' (unorganized)'}"
        )
    with np.errstate(invalid="ignore"):
        if zdepth:
            points = camera.zdepth_to_points(frame.points[..., 2])
        else:
            points = camera.radial_to_points(np.linalg.norm(frame.points, axis=-1))
    kept = np.where(frame.valid[..., None], points, np.nan).astype(np.float32)
    return replace(frame, points=kept, camera=camera)
