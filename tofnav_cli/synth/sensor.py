"""A measurement model of the PMD CamCube 3.0: four-bucket samples of a correlation with odd harmonics.

Each pixel receives one or more returns (sub-pixel rays: coverage weights at depth edges, so a pixel
on an edge is the coverage-weighted sum of the two phasors: a mixed or "flying" pixel). Every return
contributes a phasor of amplitude M_i = reference * IT / IT_ref * reflectance_i / r_i^2 * vignetting
/ S (reflectance = albedo * cos(incidence)) and phase 4 pi f (r_i + p) / c, p the pixel's
fixed-pattern delay. The four samples are

    m_k = B + sum_i M_i * c(phi_i + theta_k),  theta = (-pi/2, 0, pi/2, pi),  c(x) = cos x + h3 cos 3x

with B = dark + background * IT / IT_ref + offset_per_amplitude * sum M_i, so that the four-bucket
demodulation (:func:`tofnav_cli.io.camcube.demodulate`, section 3.1.1) recovers amplitude, offset and
phase. The third harmonic h3 makes the distance wiggle with period L/4 (1.87 m at 20 MHz), the
cyclic error of section 3.1.2. Shot noise (variance shot_gain * m_k) plus read noise is added to
every sample, so depth noise grows as amplitude falls and as background light raises B; a shorter
integration time lowers M and raises the relative noise. Samples above full scale saturate (the
pixel is flagged, its distance dropped). Distances beyond L = c / 2f wrap (phase modulo 2 pi).

Sources of the values: resolution, modulation and integration time from the thesis (4.2); the
reference amplitude is set so that the thesis amplitude threshold of 200 keeps the ground out to
about 2 m with the thesis mounting (figure 15); noise figures give about 1 cm of depth noise at 2 m on
a matt target (albedo 0.5), the order reported for the CamCube 3.0. docs/synthetic.md lists them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

import tofnav_cli.core.compiled  # noqa: F401  (a compilation at run time says so)
from tofnav_cli.config import CameraConfig
from tofnav_cli.core.tof import SPEED_OF_LIGHT_M_S, unambiguous_range_m

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SensorParams:
    """Parameters of the CamCube measurement model, all in one place; :meth:`of` takes the camera's
    modulation and integration time from the configuration (thesis 4.2)."""

    modulation_frequency_hz: float
    integration_time_us: float
    reference_integration_us: float = 800.0  # integration time at which reference_amplitude holds
    reference_amplitude: float = 20000.0  # amplitude of albedo 1 at 1 m, normal incidence, image centre
    wiggling_amplitude_m: float = 0.03  # half peak-to-peak of the cyclic distance error
    # B = dark + background + this * M: above 1 + h3, so that no noise-free sample goes negative
    offset_per_amplitude: float = 1.2
    background: float = 0.0  # background light (sunlight) in camera units at the reference integration
    dark_offset: float = 50.0  # B of a pixel in the dark
    shot_gain: float = 0.3  # sample variance per camera unit of signal
    read_noise: float = 10.0  # sample noise floor, camera units
    full_scale: float = 65535.0  # a sample above this saturates (16-bit ADC)
    vignetting_power: float = 4.0  # amplitude falls as cos(off-axis angle) ** power
    fixed_pattern_std_m: float = 0.004  # per-pixel distance offset
    fixed_pattern_tilt_m: float = 0.01  # distance offset across the image width (image-plane rotation)

    @classmethod
    def of(cls, camera: CameraConfig) -> SensorParams:
        """The model of the configured camera, its other values at their defaults."""
        return cls(
            modulation_frequency_hz=camera.modulation_frequency_hz, integration_time_us=camera.integration_time_us
        )

    @property
    def unambiguous_range_m(self) -> float:
        return unambiguous_range_m(self.modulation_frequency_hz)

    @property
    def third_harmonic(self) -> float:
        """h3 giving a cyclic error of amplitude ``wiggling_amplitude_m`` (small-signal: L h3 / 2 pi)."""
        return self.wiggling_amplitude_m * 2.0 * np.pi / self.unambiguous_range_m

    @property
    def integration_scale(self) -> float:
        return self.integration_time_us / self.reference_integration_us

    def sample_std(self, level: npt.ArrayLike) -> Array:
        """Noise std of one raw sample at a mean level (camera units)."""
        out: Array = np.sqrt(self.shot_gain * np.maximum(np.asarray(level, np.float64), 0.0) + self.read_noise**2)
        return out

    def expected_depth_std(self, amplitude: npt.ArrayLike, offset: npt.ArrayLike) -> Array:
        """Depth noise std of the four-bucket estimate: L / (2 pi) * sigma / (sqrt(2) M)."""
        sigma = self.sample_std(offset)
        out: Array = (
            self.unambiguous_range_m / (2.0 * np.pi) * sigma / (np.sqrt(2.0) * np.asarray(amplitude, np.float64))
        )
        return out


@dataclass
class Measurement:
    distance: npt.NDArray[np.float32]  # radial metres, NaN where no return or saturated
    amplitude: npt.NDArray[np.float32]
    intensity: npt.NDArray[np.float32]
    samples: npt.NDArray[np.float32]  # 4 x H x W raw samples m0..m3
    saturated: npt.NDArray[np.bool_]


def fixed_pattern(height: int, width: int, params: SensorParams, seed: int) -> Array:
    """The per-pixel distance offset of one camera: white part plus a tilt across the image."""
    rng = np.random.default_rng([seed, 7919])
    tilt = params.fixed_pattern_tilt_m * (np.arange(width) / max(width - 1, 1) - 0.5)
    out: Array = rng.normal(0.0, params.fixed_pattern_std_m, (height, width)) + tilt[np.newaxis, :]
    return out


def vignetting(rays: Array, params: SensorParams) -> Array:
    """Relative illumination of every pixel from the z component of its unit ray."""
    out: Array = np.clip(rays[..., 2], 0.0, 1.0) ** params.vignetting_power
    return out


def measure(
    ranges: npt.ArrayLike,
    reflectance: npt.ArrayLike,
    vignette: npt.ArrayLike,
    params: SensorParams,
    rng: np.random.Generator,
    pattern: npt.ArrayLike | None = None,
) -> Measurement:
    """Simulate one frame.

    Args:
        ranges: H x W x S radial distance of each sub-pixel return (NaN or inf: no return).
        reflectance: H x W x S albedo * cos(incidence) of each return (0 for none).
        vignette: H x W relative illumination (see :func:`vignetting`).
        params: the model's parameters.
        rng: seeded generator (the caller owns determinism).
        pattern: H x W fixed-pattern distance offset in metres.
    """
    r = np.ascontiguousarray(ranges, np.float64)
    if r.ndim == 2:
        r = r[..., np.newaxis]
    refl = np.ascontiguousarray(np.asarray(reflectance, np.float64).reshape(r.shape))
    vig = np.ascontiguousarray(np.broadcast_to(np.asarray(vignette, np.float64), r.shape[:2]))
    height, width = r.shape[:2]
    clean = np.empty((4, height, width), np.float64)
    has_return = np.empty((height, width), np.bool_)
    scale = params.reference_amplitude * params.integration_scale
    k_phase = 4.0 * np.pi * params.modulation_frequency_hz / SPEED_OF_LIGHT_M_S
    base = params.dark_offset + params.background * params.integration_scale
    pat = (
        np.zeros((height, width))
        if pattern is None
        else np.ascontiguousarray(np.broadcast_to(np.asarray(pattern, np.float64), (height, width)))
    )
    _clean_samples(
        r,
        refl,
        vig,
        pat,
        scale,
        k_phase,
        params.third_harmonic,
        base,
        params.offset_per_amplitude,
        clean,
        has_return,
    )
    noise = rng.standard_normal(clean.shape)
    samples = np.empty((4, height, width), np.float32)
    distance = np.empty((height, width), np.float32)
    amplitude = np.empty((height, width), np.float32)
    intensity = np.empty((height, width), np.float32)
    saturated = np.empty((height, width), np.bool_)
    _noisy_demodulate(
        clean,
        noise,
        has_return,
        params.shot_gain,
        params.read_noise**2,
        params.full_scale,
        params.unambiguous_range_m,
        samples,
        distance,
        amplitude,
        intensity,
        saturated,
    )
    return Measurement(
        distance=distance, amplitude=amplitude, intensity=intensity, samples=samples, saturated=saturated
    )


@numba.njit(cache=True, fastmath=False)
def _clean_samples(r, refl, vig, pattern, scale, k_phase, h3, base, offset_gain, out, has_return):  # type: ignore[no-untyped-def]
    """Noise-free m0..m3 of the sum of every sub-pixel phasor (cos/sin of phi and 3 phi per return).

    The fixed-pattern offset is a per-pixel delay: it shifts the phase of every return of the pixel.
    """
    height, width, subs = r.shape
    for y in range(height):
        for x in range(width):
            c1 = 0.0
            s1 = 0.0
            c3 = 0.0
            s3 = 0.0
            total = 0.0
            any_hit = False
            for k in range(subs):
                rk = r[y, x, k]
                ak = refl[y, x, k]
                if not (np.isfinite(rk) and rk > 0.0 and ak > 0.0):
                    continue
                any_hit = True
                m = scale * ak / (rk * rk) * vig[y, x] / subs
                phi = k_phase * (rk + pattern[y, x])
                cp = np.cos(phi)
                sp = np.sin(phi)
                c1 += m * cp
                s1 += m * sp
                c3 += m * cp * (4.0 * cp * cp - 3.0)
                s3 += m * sp * (3.0 - 4.0 * sp * sp)
                total += m
            offset = base + offset_gain * total
            # theta = -pi/2, 0, pi/2, pi: c(phi + theta) = cos(phi + theta) + h3 cos(3 phi + 3 theta)
            out[0, y, x] = offset + s1 - h3 * s3
            out[1, y, x] = offset + c1 + h3 * c3
            out[2, y, x] = offset - s1 + h3 * s3
            out[3, y, x] = offset - c1 - h3 * c3
            has_return[y, x] = any_hit


@numba.njit(cache=True, fastmath=False)
def _noisy_demodulate(  # type: ignore[no-untyped-def]
    clean,
    noise,
    has_return,
    shot_gain,
    read_var,
    full_scale,
    unambiguous,
    samples,
    distance,
    amplitude,
    intensity,
    saturated,
):
    """Shot + read noise on every sample, saturation, then the four-bucket demodulation of section 3.1.1."""
    height, width = has_return.shape
    two_pi = 2.0 * np.pi
    for y in range(height):
        for x in range(width):
            sat = False
            m = np.empty(4)
            for k in range(4):
                level = clean[k, y, x]
                value = level + noise[k, y, x] * np.sqrt(shot_gain * max(level, 0.0) + read_var)
                if value > full_scale:
                    sat = True
                    value = full_scale
                elif value < 0.0:
                    value = 0.0
                value = np.float32(value)  # the stored samples are float32: demodulate what is stored
                m[k] = value
                samples[k, y, x] = value
            a = m[0] - m[2]
            b = m[1] - m[3]
            amplitude[y, x] = np.sqrt(a * a + b * b) / 2.0
            intensity[y, x] = (m[0] + m[1] + m[2] + m[3]) / 4.0
            saturated[y, x] = sat
            if sat or not has_return[y, x]:
                distance[y, x] = np.nan
            else:
                phase = np.arctan2(a, b) % two_pi
                distance[y, x] = unambiguous * phase / two_pi
