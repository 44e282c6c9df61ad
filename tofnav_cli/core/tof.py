"""Continuous-wave ToF relations shared by the reader, the simulator and the depth calibration."""

from __future__ import annotations

SPEED_OF_LIGHT_M_S = 299_792_458.0


def unambiguous_range_m(modulation_frequency_hz: float) -> float:
    """L = c / (2 f): the distance at which the measured phase wraps (7.49 m at 20 MHz)."""
    return SPEED_OF_LIGHT_M_S / (2.0 * modulation_frequency_hz)
