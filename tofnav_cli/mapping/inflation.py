"""costmap_2d cost values, inflation and the OccupancyGrid translation, shared by mapping and planning.

Values: 0 free, 253 inscribed, 254 lethal, 255 unknown. Beyond the inscribed radius the cost is
252 * exp(-cost_scaling_factor * (d - inscribed_radius)) out to the inflation radius, d being the
Euclidean distance in metres from the cell centre to the nearest lethal cell centre (as costmap_2d's
InflationLayer, which measures in whole cells times the resolution).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from tofnav_cli.mapping.distance import distance_cells

FREE = 0
INSCRIBED = 253
LETHAL = 254
UNKNOWN = 255

Costs = npt.NDArray[np.uint8]


def footprint_radii(footprint: npt.ArrayLike) -> tuple[float, float]:
    """(inscribed, circumscribed) radius of a footprint polygon about its origin, as costmap_2d."""
    poly = np.asarray(footprint, dtype=np.float64)
    circumscribed = float(np.max(np.hypot(poly[:, 0], poly[:, 1])))
    inscribed = np.inf
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        edge = b - a
        t = np.clip(-a @ edge / max(edge @ edge, 1e-12), 0.0, 1.0)
        inscribed = min(inscribed, float(np.hypot(*(a + t * edge))))
    return float(inscribed), circumscribed


def inflation_cost(distance_m: npt.NDArray[np.float64], inscribed_radius: float, cost_scaling_factor: float) -> Costs:
    """The costmap_2d cost at a distance from the nearest obstacle (no cut-off at the inflation radius)."""
    d = np.asarray(distance_m, dtype=np.float64)
    cost = np.where(
        d <= 0.0,
        LETHAL,
        np.where(
            d <= inscribed_radius,
            INSCRIBED,
            np.floor((INSCRIBED - 1) * np.exp(-cost_scaling_factor * (d - inscribed_radius))),
        ),
    )
    out: Costs = cost.astype(np.uint8)
    return out


def inflate(
    costs: Costs,
    resolution: float,
    inscribed_radius: float,
    inflation_radius: float,
    cost_scaling_factor: float,
) -> Costs:
    """Inflate the lethal cells of a costmap; unknown cells stay unknown unless within the inscribed radius.

    A cell's distance is the square root of a whole number n of squared cells, so its inflated cost
    depends on n alone: the costs come from a table over the n up to the inflation radius (each entry
    computed as for a cell at that distance), every farther cell is free.
    """
    lethal = costs == LETHAL
    if not lethal.any():
        return costs.copy()
    squared = distance_cells(~lethal)
    np.multiply(squared, squared, out=squared)
    reach = inflation_radius / resolution
    beyond = int(min(reach * reach, float(1 << 40))) + 2  # the first n surely farther than the radius
    n = np.minimum(np.rint(squared), beyond).astype(np.intp)
    distance = np.sqrt(np.arange(beyond + 1, dtype=np.float64)) * resolution
    table = inflation_cost(distance, inscribed_radius, cost_scaling_factor)
    table[distance > inflation_radius] = FREE
    inflated = table[n]
    unknown = costs == UNKNOWN
    claimed = np.where(inflated >= INSCRIBED, inflated, costs)
    out: Costs = np.where(unknown, claimed, np.maximum(costs, inflated))
    return out


def to_occupancy(costs: Costs) -> npt.NDArray[np.int8]:
    """costmap_2d_publisher's translation: 0 -> 0, 1..252 -> 1..98, 253 -> 99, 254 -> 100, 255 -> -1."""
    table = np.zeros(256, dtype=np.int16)
    i = np.arange(1, 253)
    table[1:253] = 1 + (97 * (i - 1)) // 251
    table[INSCRIBED] = 99
    table[LETHAL] = 100
    table[UNKNOWN] = -1
    out: npt.NDArray[np.int8] = table[costs].astype(np.int8)
    return out


def from_occupancy(data: npt.NDArray[np.int8]) -> Costs:
    """OccupancyGrid values back to costmap_2d values (inverse of :func:`to_occupancy` up to rounding)."""
    values = np.asarray(data, dtype=np.int16)
    out = np.zeros(values.shape, dtype=np.uint8)
    out[values < 0] = UNKNOWN
    out[values >= 100] = LETHAL
    out[values == 99] = INSCRIBED
    mid = (values >= 1) & (values <= 98)
    out[mid] = np.clip(np.ceil((values[mid] - 1) * 251 / 97) + 1, 1, 252).astype(np.uint8)
    return out
