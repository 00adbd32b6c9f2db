"""The tactile skin's force profile along the bumper: the contact polygons binned into a line
force density, its first-order filter and threshold, and the paper's 5 cm rule that reads the
contact type and location off it (`drake_push.sensing.tactile` describes the model).

Positions along the bumper are y in the base frame R (m), right (−y) to left (+y), over the
bumper's 2 · BUMPER_HALF_WIDTH; forces are in N, densities in N/m. The functions run at every
skin sample, so their constants (bin edges and centres) are computed once per bin count, and
the work is done in a few numpy calls whose floating-point operations are those of the plain
formulas (the tactile labels and a trial's series depend on them to the bit).
"""

import functools
import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from drake_push.sim.world import BUMPER_HALF_WIDTH


class ContactType(IntEnum):
    """The `type` entry of a `contact` vector."""

    NONE = 0
    POINT = 1
    LINE = 2


@dataclass
class ContactPatch:
    """Bumper–object contact polygons in the base frame: per polygon its y range and centroid
    y (m) and its normal force, centroid pressure × area (N)."""

    y_low: np.ndarray
    y_high: np.ndarray
    y_centroid: np.ndarray
    force: np.ndarray

    @staticmethod
    def empty() -> "ContactPatch":
        return ContactPatch(*(np.zeros(0) for _ in range(4)))


def _frozen(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


@functools.lru_cache(maxsize=None)
def _bin_edges(bin_size: float, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) edges (m) of `count` bins `bin_size` wide from the bumper's right end,
    read-only."""
    edges = -BUMPER_HALF_WIDTH + bin_size * np.arange(count + 1)
    return _frozen(edges[:-1].copy()), _frozen(edges[1:].copy())


@functools.lru_cache(maxsize=None)
def _centres(count: int) -> np.ndarray:
    """`bin_centres(count)`, computed once and read-only."""
    size = 2 * BUMPER_HALF_WIDTH / count
    return _frozen(-BUMPER_HALF_WIDTH + size * (np.arange(count) + 0.5))


def binned_forces(patch: ContactPatch, bin_size: float = 0.05) -> np.ndarray:
    """Normal force in each `bin_size`-wide bin along the bumper (N), bin 0 at
    y = −BUMPER_HALF_WIDTH (the robot's right). Each polygon's force is shared among the bins its
    y range overlaps, by overlap length. With bin_size = taxel_size these are the taxel forces."""
    count = int(round(2 * BUMPER_HALF_WIDTH / bin_size))
    if not len(patch.force):
        return np.zeros(count)
    lower, upper = _bin_edges(bin_size, count)
    # No clip to the bumper's ends: a range past an end overlaps the end bins as the clipped
    # one does, and max(…, 0) zeroes the bins it misses either way.
    low, high = np.asarray(patch.y_low)[:, None], np.asarray(patch.y_high)[:, None]
    overlap = np.minimum(high, upper) - np.maximum(low, lower)
    np.maximum(overlap, 0.0, out=overlap)  # what np.clip(overlap, 0.0, None) computes
    span = overlap.sum(axis=1, keepdims=True)
    touching = span > 0
    if touching.all():  # every polygon on the bumper: the plain quotient, in place
        share = np.divide(overlap, span, out=overlap)
    else:
        share = np.divide(overlap, span, out=np.zeros_like(overlap), where=touching)
    return patch.force @ share


def bin_centres(count: int) -> np.ndarray:
    """Centres (m, in R, right −y to left +y) of `count` equal bins spanning the bumper."""
    return _centres(count).copy()


def _excess(density: np.ndarray, threshold) -> np.ndarray:
    """density − threshold (N/m), refusing a threshold that is not positive."""
    if isinstance(threshold, float):  # the skin's one threshold: no array to check
        if not threshold > 0:
            raise ValueError(f"the contact threshold must be a positive density (N/m), got "
                             f"{threshold!r}")
        return density - threshold
    threshold = np.asarray(threshold, dtype=float)
    if not np.all(threshold > 0):
        raise ValueError(f"the contact threshold must be a positive density (N/m), got "
                         f"{threshold.min()!r}")
    return density - threshold


def _boundary(excess: np.ndarray, centres: np.ndarray, inside: int, outside: int) -> float:
    """Where the excess changes sign between bins `inside` and `outside` (m), linearly
    interpolated between their centres; the bumper's end when `outside` is past it."""
    if outside < 0 or outside >= len(excess):
        return math.copysign(BUMPER_HALF_WIDTH, outside - inside)
    fraction = excess[inside] / (excess[inside] - excess[outside])
    return float(centres[inside] + fraction * (centres[outside] - centres[inside]))


def _classify(density: np.ndarray, excess: np.ndarray,
              point_width: float) -> tuple[ContactType, float]:
    active = np.flatnonzero(excess >= 0)
    if active.size == 0:
        return ContactType.NONE, 0.0
    centres = _centres(len(density))
    first, last = int(active[0]), int(active[-1])
    low = _boundary(excess, centres, first, first - 1)
    high = _boundary(excess, centres, last, last + 1)
    if high - low < point_width:
        weights = density[active]
        return ContactType.POINT, float(np.dot(weights, centres[active]) / weights.sum())
    return ContactType.LINE, 0.5 * (low + high)


def classify_profile(density: np.ndarray, threshold,
                     point_width: float = 0.05) -> tuple[ContactType, float]:
    """The paper's 5 cm rule on a force profile: (type, l) of the region where `density` (N/m,
    equal bins spanning the bumper from −y to +y) reaches `threshold` (N/m, one value or one per
    bin). Each boundary is where density − threshold changes sign, linearly interpolated between
    bin centres (the bumper's ends bound it). A region narrower than `point_width` is a point at
    its density-weighted mean, a wider one (or several spanning more) a line at the mean of the
    two boundaries. No bin at its threshold gives (NONE, 0); thresholds must be positive."""
    threshold = np.broadcast_to(np.asarray(threshold, dtype=float), np.shape(density))
    return _classify(density, _excess(density, threshold), point_width)


def force_weighted_centre(profile: np.ndarray, touched: np.ndarray) -> float:
    """The continuous truth beside the 5 cm rule's label: the force-weighted centre (m, in R,
    right −y to left +y) of the touched bins of a filtered `profile` (N/m, equal bins spanning
    the bumper), Σ y_b p_b / Σ p_b over the bins where `touched`; NaN where none is touched.

    For a point contact it is the label's l. For a line it moves with the pressure rather than
    with the region's extreme boundaries, so where a box face rocks on the compliant bumper it
    swings from end to end: measured, it flickers as much as the label (models/README.md, "The
    training target")."""
    profile = np.asarray(profile, dtype=float)
    touched = np.asarray(touched, dtype=bool)
    if not touched.any():
        return math.nan
    weights = np.where(touched, profile, 0.0)
    total = weights.sum()
    if not total > 0:
        return math.nan
    return float(np.dot(weights, _centres(len(profile))) / total)


def filter_and_classify(config, profile: np.ndarray, touched: np.ndarray,
                        density: np.ndarray):
    """One skin sample: filters the new force `density` (N/m per bin) into the previous filtered
    `profile`, thresholds it with hysteresis given the bins `touched` at the previous sample, and
    applies the 5 cm rule. `config` is a `TactileSkinConfig`. Returns (profile, touched, type,
    l)."""
    profile = profile + config.filter_gain * (density - profile)
    threshold = max(config.density_threshold, config.relative_threshold * profile.max())
    if config.release_fraction != 1:  # without hysteresis every bin has the one threshold
        threshold = np.where(touched, config.release_fraction * threshold, threshold)
    excess = _excess(profile, threshold)
    kind, l = _classify(profile, excess, config.point_width)
    return profile, profile >= threshold, kind, l
