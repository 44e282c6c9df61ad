"""Camera intrinsics from checkerboard views (thesis 3.1.3, 4.1), for small dim ToF amplitude images too.

Every image is contrast-normalised (percentile stretch, then CLAHE), upsampled when small, searched
for the board with OpenCV's sector-based detector (the classic detector + cornerSubPix as fallback),
and calibrated with cv2.calibrateCamera. The distortion model is chosen from what the data can
determine (k3 fixed at 0 as in the thesis; tangential terms only with enough well-spread views), and
views whose reprojection error stands out are rejected and the calibration repeated.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from tofnav_cli.core.camera import CameraModel
from tofnav_cli.errors import InputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".pgm", ".ppm", ".bmp", ".tif", ".tiff")
DETECTION_SIZE = 600
SMALL_IMAGE = 400
MIN_VIEWS = 3
PARALLEL_DEG = 5.0
COVERAGE_CELLS = 10
MAX_ROUNDS = 8
SUBPIX_MAX_MOVE = 1.0  # px of the original image: cornerSubPix moved a detected corner this far
VIEW_OUTLIER = 3.0
VIEW_FLOOR_PX = 0.1
CORNER_OUTLIER = 3.5
CORNER_FLOOR_PX = 0.05
MAX_CORNER_LOSS = 0.4

Image = npt.NDArray[Any]


@dataclass
class ViewResult:
    name: str
    found: bool
    used: bool = False
    reason: str = ""
    rms_px: float | None = None
    corners: npt.NDArray[np.float32] | None = None
    residuals: npt.NDArray[np.float64] | None = None
    keep: npt.NDArray[np.bool_] | None = None  # corners used in the fit (outlying corners left out)

    @property
    def corners_rejected(self) -> int:
        return 0 if self.keep is None else int((~self.keep).sum())


@dataclass
class IntrinsicsResult:
    camera: CameraModel
    rms_px: float
    model: str
    views: list[ViewResult]
    coverage: float
    std_devs: dict[str, float] = field(default_factory=dict)
    view_normals_spread_deg: float = 0.0

    def summary(self) -> dict[str, Any]:
        return {
            "camera": self.camera.to_dict(),
            "rms_reprojection_px": self.rms_px,
            "distortion_terms": self.model,
            "std_devs": self.std_devs,
            "coverage": self.coverage,
            "view_normals_spread_deg": self.view_normals_spread_deg,
            "views_used": sum(v.used for v in self.views),
            "views_rejected": sum(not v.used for v in self.views),
            "views": [
                {
                    "name": v.name,
                    "used": v.used,
                    "reason": v.reason,
                    "rms_px": v.rms_px,
                    "corners_rejected": v.corners_rejected,
                }
                for v in self.views
            ],
            "corners_rejected": sum(v.corners_rejected for v in self.views if v.used),
        }


def parse_board(text: str) -> tuple[int, int]:
    """``COLSxROWS`` (inner corners) -> (cols, rows)."""
    try:
        cols, rows = (int(p) for p in text.lower().split("x"))
    except ValueError as exc:
        raise InputError(f"--board {text!r}: expected COLSxROWS inner corners, e.g. 8x6") from exc
    if cols < 2 or rows < 2:
        raise InputError(f"--board {text!r}: a board needs at least 2x2 inner corners")
    return cols, rows


def load_image_folder(folder: Path) -> list[tuple[str, Image]]:
    files = sorted(p for p in Path(folder).iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputError(f"{folder}: no images (expected {', '.join(IMAGE_SUFFIXES)})")
    images = []
    for path in files:
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise InputError(f"{path}: not a readable image")
        if image.ndim == 3:
            image = cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY if image.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
        images.append((path.name, image))
    return images


def stretch_contrast(image: Image) -> npt.NDArray[np.uint8]:
    """Any depth of grey image -> 8 bit by a 1-99.5 percentile stretch."""
    values = np.asarray(image, np.float64)
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return np.zeros(values.shape, np.uint8)
    lo, hi = np.percentile(finite, [1.0, 99.5])
    scaled = np.clip((np.nan_to_num(values, nan=lo) - lo) / max(hi - lo, 1e-9), 0.0, 1.0)
    out: npt.NDArray[np.uint8] = np.rint(scaled * 255.0).astype(np.uint8)
    return out


def normalise_contrast(image: Image) -> npt.NDArray[np.uint8]:
    """Percentile stretch, then CLAHE so that the dim borders of a ToF amplitude image get contrast."""
    eight = stretch_contrast(image)
    tiles = max(2, min(8, min(eight.shape) // 32))
    return np.asarray(cv2.createCLAHE(clipLimit=2.0, tileGridSize=(tiles, tiles)).apply(eight), dtype=np.uint8)


def upsample_factor(shape: tuple[int, ...]) -> int:
    """Images under SMALL_IMAGE pixels on their long side are enlarged to about DETECTION_SIZE."""
    side = max(shape[:2])
    return 1 if side >= SMALL_IMAGE else int(np.ceil(DETECTION_SIZE / side))


def detect_corners(image: Image, pattern: tuple[int, int]) -> tuple[npt.NDArray[np.float32] | None, str]:
    """Inner corners in original pixel coordinates (N x 2), or None and why."""
    factor = upsample_factor(np.shape(image))
    found, corners = False, None
    big: npt.NDArray[np.uint8] | None = None
    for prepare in (normalise_contrast, stretch_contrast):
        gray = prepare(image)
        big = (
            np.asarray(cv2.resize(gray, None, fx=factor, fy=factor, interpolation=cv2.INTER_CUBIC), dtype=np.uint8)
            if factor > 1
            else gray
        )
        found, corners = _find(big, pattern)
        if found:
            break
    if not found or corners is None or big is None:
        return None, "no board found"
    half = max(3, round(0.35 * _square_px(corners.reshape(-1, 2), pattern)))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 0.001)
    detected = corners.reshape(-1, 2).astype(np.float64)
    refined = cv2.cornerSubPix(big, corners.astype(np.float32), (half, half), (-1, -1), criteria)
    # cv2.resize puts original pixel centres at (u + 0.5) * factor - 0.5 of the enlarged image
    pts = (refined.reshape(-1, 2).astype(np.float64) + 0.5) / factor - 0.5
    detected = (detected + 0.5) / factor - 0.5
    if _square_px(pts, pattern) < 4.0:
        return None, "board too small in the image (squares under 4 px)"
    values = np.asarray(image, np.float64)
    pts, cost = refine_corners_model(values, pts, pattern, return_cost=True)
    # cornerSubPix's window can reach a neighbouring corner or the board's border (strong distortion,
    # blur) and leave the detected corner; where it moved far, the corner model fitted from the
    # detector's corner decides which of the two the image supports
    strayed = np.flatnonzero(np.linalg.norm(pts - detected, axis=1) > SUBPIX_MAX_MOVE)
    if strayed.size:
        alt, alt_cost = refine_corners_model(values, detected, pattern, return_cost=True, only=strayed)
        better = strayed[alt_cost[strayed] < cost[strayed]]
        pts[better] = alt[better]
    return pts.astype(np.float32), ""


def refine_corners_model(
    image: npt.NDArray[np.float64],
    pts: npt.NDArray[np.float64],
    pattern: tuple[int, int],
    *,
    return_cost: bool = False,
    only: npt.NDArray[np.intp] | None = None,
) -> Any:
    """Each corner moved to the saddle of a blurred two-line checker model fitted on the original pixels.

    The model of a window around a corner: two straight edges through (x0, y0) at angles t1, t2 (the
    board's grid directions there), each blurred by an error function of width sigma (the pixel's area
    and the optics); sectors alternate between levels a and b, times a linear illumination ramp. The
    image values are used as they are (no contrast stretch, no resampling), so the fit sees the linear
    amplitudes. A fit that fails or moves the corner by more than a pixel keeps the detector's corner.
    With ``return_cost`` also the mean squared residual of each corner's fit (inf where the corner was
    kept); ``only`` limits the fits to those corner indices.
    """
    from scipy.optimize import least_squares

    grid = pts.reshape(pattern[1], pattern[0], 2)
    along_row = np.asarray(np.gradient(grid, axis=1), np.float64)
    along_col = np.asarray(np.gradient(grid, axis=0), np.float64)
    step = np.minimum(np.linalg.norm(along_row, axis=2), np.linalg.norm(along_col, axis=2))
    values = np.nan_to_num(image, nan=0.0)
    height, width = values.shape[:2]
    out = pts.copy()
    cost = np.full(len(pts), np.inf)
    for index in range(len(pts)) if only is None else only:
        x, y = pts[index]
        r, c = divmod(int(index), pattern[0])
        half = int(np.clip(np.floor(0.4 * step[r, c]), 2, 9))
        cx, cy = round(float(x)), round(float(y))
        if cx - half < 0 or cy - half < 0 or cx + half >= width or cy + half >= height:
            continue
        win = values[cy - half : cy + half + 1, cx - half : cx + half + 1]
        span = float(win.max() - win.min())
        if span <= 0.0:
            continue
        obs = ((win - win.min()) / span).ravel()
        gy, gx = np.mgrid[cy - half : cy + half + 1, cx - half : cx + half + 1]
        fx, fy = gx.ravel().astype(np.float64), gy.ravel().astype(np.float64)
        t1 = float(np.arctan2(along_row[r, c, 1], along_row[r, c, 0]))
        t2 = float(np.arctan2(along_col[r, c, 1], along_col[r, c, 0]))

        start = np.array([x, y, t1, t2, 0.6, 0.0, 1.0, 0.0, 0.0])
        base = _checker_model(start, fx, fy)
        # the sign of the sectors (which pair is light) from a linear fit of the start geometry
        design = np.stack([np.ones_like(base), base], axis=1)
        coef = np.linalg.lstsq(design, obs, rcond=None)[0]
        start[5], start[6] = coef[0], coef[0] + coef[1]
        try:
            fit = least_squares(
                _checker_residual, start, jac=_checker_jacobian, method="lm", max_nfev=400, args=(fx, fy, obs)
            )
        except (ValueError, np.linalg.LinAlgError):
            continue
        moved = float(np.hypot(fit.x[0] - x, fit.x[1] - y))
        if fit.success and np.all(np.isfinite(fit.x)) and moved < max(1.0, 0.2 * step[r, c]):
            out[index] = fit.x[:2]
            cost[index] = 2.0 * float(fit.cost) / obs.size
    return (out, cost) if return_cost else out


def _checker_model(
    p: npt.NDArray[np.float64], fx: npt.NDArray[np.float64], fy: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    from scipy.special import erf

    x0, y0, a1, a2, sigma, lo, hi, rx, ry = p
    dx, dy = fx - x0, fy - y0
    s = np.sqrt(2.0) * max(abs(sigma), 0.05)
    e1 = 0.5 * (1.0 + erf((-dx * np.sin(a1) + dy * np.cos(a1)) / s))
    e2 = 0.5 * (1.0 + erf((-dx * np.sin(a2) + dy * np.cos(a2)) / s))
    white = e1 * e2 + (1.0 - e1) * (1.0 - e2)
    result: npt.NDArray[np.float64] = (lo + (hi - lo) * white) * (1.0 + rx * dx + ry * dy)
    return result


def _checker_jacobian(
    p: npt.NDArray[np.float64],
    fx: npt.NDArray[np.float64],
    fy: npt.NDArray[np.float64],
    obs: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """d model / d (x0, y0, a1, a2, sigma, lo, hi, rx, ry), one row per pixel (analytic: the fit
    then needs one model evaluation per step instead of ten)."""
    from scipy.special import erf

    x0, y0, a1, a2, sigma, lo, hi, rx, ry = p
    dx, dy = fx - x0, fy - y0
    clipped = abs(sigma) < 0.05
    s = np.sqrt(2.0) * (0.05 if clipped else abs(sigma))
    s1, c1, s2, c2 = np.sin(a1), np.cos(a1), np.sin(a2), np.cos(a2)
    u1 = (-dx * s1 + dy * c1) / s
    u2 = (-dx * s2 + dy * c2) / s
    e1, e2 = 0.5 * (1.0 + erf(u1)), 0.5 * (1.0 + erf(u2))
    # d e / d u of 0.5 (1 + erf u)
    g1, g2 = np.exp(-u1 * u1) / np.sqrt(np.pi), np.exp(-u2 * u2) / np.sqrt(np.pi)
    white = e1 * e2 + (1.0 - e1) * (1.0 - e2)
    ramp = 1.0 + rx * dx + ry * dy
    level = lo + (hi - lo) * white
    w1 = (hi - lo) * ramp * (2.0 * e2 - 1.0) * g1  # d model / d u1
    w2 = (hi - lo) * ramp * (2.0 * e1 - 1.0) * g2
    du_dsigma = 0.0 if clipped else -1.0 / sigma
    jac = np.empty((fx.size, 9))
    jac[:, 0] = (w1 * s1 + w2 * s2) / s - level * rx
    jac[:, 1] = -(w1 * c1 + w2 * c2) / s - level * ry
    jac[:, 2] = w1 * (-dx * c1 - dy * s1) / s
    jac[:, 3] = w2 * (-dx * c2 - dy * s2) / s
    jac[:, 4] = (w1 * u1 + w2 * u2) * du_dsigma
    jac[:, 5] = (1.0 - white) * ramp
    jac[:, 6] = white * ramp
    jac[:, 7] = level * dx
    jac[:, 8] = level * dy
    return jac


def _checker_residual(
    p: npt.NDArray[np.float64],
    fx: npt.NDArray[np.float64],
    fy: npt.NDArray[np.float64],
    obs: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    return _checker_model(p, fx, fy) - obs


def _find(image: npt.NDArray[np.uint8], pattern: tuple[int, int]) -> tuple[bool, Any]:
    """The sector-based detector first (more exact corners), the classic one as fallback."""
    flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY
    found, corners = cv2.findChessboardCornersSB(image, pattern, flags=flags)
    if not found:
        found, corners = cv2.findChessboardCorners(
            image, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        )
    return bool(found), corners


def _square_px(pts: npt.NDArray[Any], pattern: tuple[int, int]) -> float:
    grid = np.asarray(pts, np.float64).reshape(pattern[1], pattern[0], 2)
    steps = np.concatenate(
        [
            np.linalg.norm(np.diff(grid, axis=1), axis=2).ravel(),
            np.linalg.norm(np.diff(grid, axis=0), axis=2).ravel(),
        ]
    )
    return float(np.median(steps))


def coverage(corners: Iterable[npt.NDArray[Any]], width: int, height: int) -> float:
    """Fraction of a 10 x 10 grid of image cells holding at least one corner."""
    hit = np.zeros((COVERAGE_CELLS, COVERAGE_CELLS), bool)
    for pts in corners:
        cx = np.clip((pts[:, 0] / width * COVERAGE_CELLS).astype(int), 0, COVERAGE_CELLS - 1)
        cy = np.clip((pts[:, 1] / height * COVERAGE_CELLS).astype(int), 0, COVERAGE_CELLS - 1)
        hit[cy, cx] = True
    return float(hit.mean())


def choose_model(views: int, cover: float) -> tuple[int, str]:
    """calibrateCamera flags for the distortion terms the views can determine (k3 always fixed)."""
    base = cv2.CALIB_FIX_K3
    if views >= 8 and cover >= 0.4:
        return base, "k1 k2 p1 p2"
    if views >= 5:
        return base | cv2.CALIB_ZERO_TANGENT_DIST, "k1 k2"
    return base | cv2.CALIB_ZERO_TANGENT_DIST | cv2.CALIB_FIX_K2, "k1"


def object_points(pattern: tuple[int, int], square_m: float) -> npt.NDArray[np.float32]:
    gx, gy = np.meshgrid(np.arange(pattern[0]), np.arange(pattern[1]))
    return (np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1) * square_m).astype(np.float32)


def _run(
    objp: list[npt.NDArray[np.float32]],
    corners: list[npt.NDArray[np.float32]],
    size: tuple[int, int],
    flags: int,
) -> tuple[float, Image, Image, list[Image], list[Image], Image]:
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-12)
    rms, k, d, rvecs, tvecs, std_intr, _, _ = cv2.calibrateCameraExtended(
        objp,
        [c.reshape(-1, 1, 2) for c in corners],
        size,
        # without CALIB_USE_INTRINSIC_GUESS the initial values are not used and fixed terms are 0
        np.eye(3),
        np.zeros(5),
        flags=flags,
        criteria=criteria,
    )
    return float(rms), k, d, list(rvecs), list(tvecs), std_intr


def calibrate_intrinsics(
    images: list[tuple[str, Image]], pattern: tuple[int, int], square_m: float, source: str = "input"
) -> IntrinsicsResult:
    """Detect, select views and calibrate; raises InputError on input that cannot determine a camera."""
    if not images:
        raise InputError(f"{source}: no images")
    shapes = {img.shape[:2] for _, img in images}
    if len(shapes) > 1:
        first = images[0]
        odd = next(name for name, img in images if img.shape[:2] != first[1].shape[:2])
        raise InputError(
            f"{source}: images of different sizes ({first[0]} is {first[1].shape[1]}x{first[1].shape[0]}, "
            f"{odd} differs); one calibration needs one image size"
        )
    height, width = images[0][1].shape[:2]
    views = []
    for name, image in images:
        pts, reason = detect_corners(image, pattern)
        views.append(ViewResult(name, pts is not None, reason=reason, corners=pts))
    found = [v for v in views if v.found]
    if not found:
        raise InputError(f"{source}: no {pattern[0]}x{pattern[1]} board found in any of {len(images)} images")
    if len(found) < MIN_VIEWS:
        raise InputError(
            f"{source}: board found in {len(found)} of {len(images)} images, the model needs at least {MIN_VIEWS} views"
        )
    objp = object_points(pattern, square_m)
    active = list(found)
    for view in active:
        assert view.corners is not None
        view.keep = np.ones(len(view.corners), bool)
    for _ in range(MAX_ROUNDS):
        kept = [v.corners[v.keep] for v in active if v.corners is not None and v.keep is not None]
        cover = coverage(kept, width, height)
        flags, model = choose_model(len(active), cover)
        try:
            rms, k, d, rvecs, tvecs, std = _run(
                [objp[v.keep] for v in active if v.keep is not None], kept, (width, height), flags
            )
        except cv2.error as exc:
            raise InputError(
                f"{source}: calibration failed on {len(active)} views ({str(exc).strip().splitlines()[-1]})"
            ) from exc
        per_view = []
        for view, rvec, tvec in zip(active, rvecs, tvecs, strict=True):
            proj, _ = cv2.projectPoints(objp, rvec, tvec, k, d)
            assert view.corners is not None and view.keep is not None
            view.residuals = view.corners.astype(np.float64) - proj.reshape(-1, 2)
            view.rms_px = float(np.sqrt(np.mean(np.sum(view.residuals[view.keep] ** 2, axis=1))))
            per_view.append(view.rms_px)
        limit = max(VIEW_OUTLIER * float(np.median(per_view)), VIEW_FLOOR_PX)
        outliers = [v for v in active if v.rms_px is not None and v.rms_px > limit]
        if len(active) - len(outliers) < MIN_VIEWS:
            outliers = []
        for v in outliers:
            v.reason = f"reprojection error {v.rms_px:.3f} px > {limit:.3f} px ({VIEW_OUTLIER:g} x median)"
        changed = _reject_corners([v for v in active if v not in outliers], len(objp))
        if not outliers and not changed:
            break
        active = [v for v in active if v.reason == ""]
        if len(active) < MIN_VIEWS:
            raise InputError(
                f"{source}: {len(active)} views left after rejecting unreliable ones, "
                f"the model needs at least {MIN_VIEWS}"
            )
    normals = np.array([cv2.Rodrigues(r)[0][:, 2] for r in rvecs])
    spread = max(float(np.degrees(np.arccos(np.clip(abs(a @ b), -1.0, 1.0)))) for a in normals for b in normals)
    if spread < PARALLEL_DEG:
        raise InputError(
            f"{source}: all {len(active)} views are nearly parallel (board normals within {spread:.1f} deg); "
            f"tilt the board by more than {PARALLEL_DEG:.0f} deg between views"
        )
    for v in active:
        v.used = True
    dist = tuple(float(x) for x in d.ravel()[:5])
    camera = CameraModel(width, height, float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), dist)
    std_names = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"]
    std_devs = {n: float(s) for n, s in zip(std_names, std.ravel(), strict=False)}
    cover = coverage([v.corners for v in active if v.corners is not None], width, height)
    return IntrinsicsResult(camera, rms, model, views, cover, std_devs, spread)


def _reject_corners(views: list[ViewResult], count: int) -> bool:
    """Leave out corners whose residual stands out (a corner caught on noise or a neighbour's edge).

    A corner is out when its residual exceeds CORNER_OUTLIER times the median residual of all kept
    corners (at least CORNER_FLOOR_PX); a view losing more than a quarter of its corners is rejected
    as a whole. Returns whether anything changed.
    """
    norms = [np.linalg.norm(v.residuals, axis=1) for v in views if v.residuals is not None]
    masks = [v.keep for v in views if v.keep is not None]
    if not norms:
        return False
    limit = max(
        CORNER_OUTLIER * float(np.median(np.concatenate([n[m] for n, m in zip(norms, masks, strict=True)]))),
        CORNER_FLOOR_PX,
    )
    changed = False
    for view, norm in zip(views, norms, strict=True):
        assert view.keep is not None
        keep = view.keep & (norm <= limit)
        if not np.array_equal(keep, view.keep):
            changed = True
            view.keep = keep
        if keep.sum() < (1.0 - MAX_CORNER_LOSS) * count:
            view.reason = f"{count - int(keep.sum())} of {count} corners off by more than {limit:.3f} px"
    return changed


def undistorted_example(image: Image, camera: CameraModel) -> npt.NDArray[np.uint8]:
    gray = normalise_contrast(image)
    return np.asarray(cv2.undistort(gray, camera.k, camera.d), dtype=np.uint8)
