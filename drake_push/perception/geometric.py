"""A geometric, model-free contact estimator: the proximity vectors' ends read with the paper's
5 cm rule, no learning.

It reads the descriptor before its norm: per 5 cm column s, the x in R of the proximity vector's
end (`drake_push.sensing.descriptor.proximity_vectors`; the LiDAR's mean x of the nearest
occupied cell), so gap_s = end_x_s − x_min is how far in front of the bumper face the nearest
points of that column lie (m). The norm the CPM reads folds the first cell's front half onto its
back half (a point 4 mm in front of the face reads as one 16 mm out), which hides the side of a
slanted face that presses on the bumper (docs/index.md, "The geometric estimator").

The touching columns are those whose gap is at most `contact_distance` and within `tolerance`
of the smallest gap (the part of the object nearest the face is the part that presses: a face
yawed by a few degrees touches at its near end, not along the whole bumper). They are read with
the skin's 5 cm rule (docs/paper.md §1.4) at the columns' resolution: touching columns whose
centres lie less than `point_width` apart (one column, for 5 cm columns) are a point at their
mean centre; a wider set is a line at the midpoint of its two extreme columns. (The skin
interpolates each boundary between its 5 mm bins; between 5 cm columns that would make a single
touching column up to 10 cm wide.) It is the baseline that tells how much the learned CPM adds
(the report's "geometric estimator" row) and a controller option that needs no trained model
and no training shapes.

Its resolution is the descriptor's: l is quantised to the 5 cm columns for a point contact,
and a rounded object touching the bumper (a cylinder) brings its neighbouring columns within a
few millimetres of the face, so the rule reads it as a line of two or three columns. With
`curvature_rise` > 0 a rounded surface is read finer (`vertex_refinement`): a parabola fitted
to the gaps of the run of columns within `contact_distance` around the nearest one, rising by
at least `curvature_rise` from its lowest point to the run's ends, is a point contact at the
parabola's vertex, between the column centres (an option the shipped systems leave off:
docs/index.md, "Rounded surfaces: the vertex").
"""

import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_push.sensing.descriptor import DescriptorConfig
from drake_push.sensing.tactile import ContactType
from drake_push.sim.world import BUMPER_HALF_WIDTH
from drake_push.validation import check_non_negative, check_positive


@dataclass
class GeometricEstimatorConfig:
    """Parameters of the geometric estimator (m)."""

    contact_distance: float = 0.02
    """A column whose nearest points lie at most this far in front of the bumper face can be
    touching (m); none that close: no contact."""
    tolerance: float = 0.005
    """Of those, only the columns within this of the smallest gap are touching (m). 5 mm, not
    2 mm: both delivered 26/48 on family-val, but with 2 mm the range noise makes a face-on
    box a point at a random column in 28 % of frames (docs/index.md, "The geometric
    estimator")."""
    point_width: float = 0.05
    """The paper's 5 cm rule: a touching region narrower than this is a point (m)."""
    curvature_rise: float = 0.0
    """A run of at least three columns within `contact_distance` whose fitted parabola rises by
    at least this from its vertex to the run's ends is a rounded surface, a point at the vertex
    (m; `vertex_refinement`). 0 (the default and the shipped systems'): off, the columns' rule
    alone. 3 mm cut the cylinders' l̂ error but lost pushes of a flush box on paper-tt
    (docs/index.md, "Rounded surfaces: the vertex")."""

    def validate(self) -> None:
        check_positive("geometric.contact_distance", self.contact_distance)
        check_non_negative("geometric.tolerance", self.tolerance)
        check_positive("geometric.point_width", self.point_width)
        check_non_negative("geometric.curvature_rise", self.curvature_rise)


def _check_roi(cfg: DescriptorConfig) -> None:
    if not (math.isclose(cfg.y_min, -BUMPER_HALF_WIDTH) and
            math.isclose(cfg.y_max, BUMPER_HALF_WIDTH)):
        raise ValueError(f"the geometric estimator needs descriptor columns spanning the bumper "
                         f"(y from {-BUMPER_HALF_WIDTH} to {BUMPER_HALF_WIDTH} m), got y_min "
                         f"{cfg.y_min} and y_max {cfg.y_max}")


def geometric_contact(end_x, cfg: DescriptorConfig | None = None,
                      params: GeometricEstimatorConfig | None = None) -> tuple[ContactType, float]:
    """(type, l) of one frame's (S,) proximity-vector ends `end_x` (x in R, m; column s centred
    at y = y_min + (s + 1/2) g_y): the columns within `params.contact_distance` of the bumper
    face and `params.tolerance` of the nearest read with the 5 cm rule (see the module
    docstring); (NONE, 0) when none is that close."""
    cfg = DescriptorConfig() if cfg is None else cfg
    params = GeometricEstimatorConfig() if params is None else params
    _check_roi(cfg)
    end_x = np.asarray(end_x, dtype=float)
    if end_x.shape != (cfg.S,) or not np.all(np.isfinite(end_x)):
        raise ValueError(f"end_x must be {cfg.S} finite x values (m), got shape {end_x.shape}")
    gap = end_x - cfg.x_min
    nearest = gap.min()
    if nearest > params.contact_distance:
        return ContactType.NONE, 0.0
    if params.curvature_rise > 0:
        vertex = vertex_refinement(gap, params.contact_distance, params.curvature_rise)
        if vertex is not None:
            return ContactType.POINT, cfg.y_min + cfg.g_y * (vertex + 0.5)
    active = np.flatnonzero(gap <= min(params.contact_distance, nearest + params.tolerance))
    centres = cfg.y_min + cfg.g_y * (active + 0.5)
    if centres[-1] - centres[0] < params.point_width - 1e-9:  # adjacent 5 cm columns: a line
        return ContactType.POINT, float(centres.mean())
    return ContactType.LINE, float(0.5 * (centres[0] + centres[-1]))


def vertex_refinement(gap, contact_distance: float, curvature_rise: float) -> float | None:
    """The vertex, in columns (column s spans [s − 1/2, s + 1/2] around index s), of the
    parabola fitted by least squares to the (S,) `gap` (m) over the run of adjacent columns
    within `contact_distance` around the smallest gap, when the run has at least three columns,
    the parabola opens upwards, rises by at least `curvature_rise` (m) from its vertex to the
    run's ends (a·((n − 1)/2)² for a run of n columns) and has its vertex inside the run; None
    otherwise (a flat or slanted face, or too few columns to tell)."""
    gap = np.asarray(gap, dtype=float)
    nearest = int(np.argmin(gap))
    near = gap <= contact_distance
    first = nearest
    while first > 0 and near[first - 1]:
        first -= 1
    last = nearest
    while last + 1 < gap.size and near[last + 1]:
        last += 1
    n = last - first + 1
    if n < 3:
        return None
    offsets = np.arange(first, last + 1) - nearest
    a, b, _ = np.polyfit(offsets, gap[first:last + 1], 2)
    if a <= 0 or a * (0.5 * (n - 1)) ** 2 < curvature_rise:
        return None
    vertex = -b / (2.0 * a)
    if not offsets[0] <= vertex <= offsets[-1]:
        return None
    return float(nearest + vertex)


def geometric_estimate(end_x, cfg: DescriptorConfig | None = None,
                       params: GeometricEstimatorConfig | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """contact [type, l] (type as a float) and one-hot probabilities over (none, point, line):
    the CPM's output convention (`drake_push.perception.cpm_system.cpm_step`)."""
    kind, l = geometric_contact(end_x, cfg, params)
    probabilities = np.zeros(3)
    probabilities[int(kind)] = 1.0
    return np.array([float(kind), l]), probabilities


class GeometricContactEstimator(LeafSystem):
    """The geometric estimator as a System, a drop-in for the ContactPerceptionModule.

    .. pydrake_system::

        name: GeometricContactEstimator
        input_ports:
        - proximity_end_x
        output_ports:
        - contact
        - contact_probabilities
        - contact_sigma

    Input port:
        proximity_end_x: the S (12) proximity-vector ends of the newest sensor frame, x in R (m;
            the descriptor Systems' `proximity_end_x` port).
    Output ports (discrete state, change only at the periodic update):
        contact: [type, l], the TactileSkin's convention (type 0 none / 1 point / 2 line; l the
            lateral contact position on the bumper, y in the base frame R, m; 0 without contact).
        contact_probabilities: one-hot over (none, point, line).
        contact_sigma: [NaN]: the geometric estimator gives no σ_l (`has_uncertainty` False).

    Unlike the CPM it keeps no window: each update reads the newest frame alone.
    """

    def __init__(self, descriptor_config: DescriptorConfig | None = None,
                 params: GeometricEstimatorConfig | None = None, period: float = 0.1,
                 offset: float = 0.0):
        LeafSystem.__init__(self)
        self._cfg = DescriptorConfig() if descriptor_config is None else descriptor_config
        self._params = GeometricEstimatorConfig() if params is None else params
        self._params.validate()
        _check_roi(self._cfg)
        check_positive("GeometricContactEstimator.period", period)
        check_non_negative("GeometricContactEstimator.offset", offset)
        self._end_x = self.DeclareVectorInputPort("proximity_end_x", self._cfg.S)
        self._contact_state = self.DeclareDiscreteState(np.zeros(2))
        self._probabilities_state = self.DeclareDiscreteState(np.array([1.0, 0.0, 0.0]))
        self._contact = self.DeclareStateOutputPort("contact", self._contact_state)
        self._probabilities = self.DeclareStateOutputPort("contact_probabilities",
                                                          self._probabilities_state)
        self._sigma = self.DeclareVectorOutputPort(
            "contact_sigma", 1, lambda context, output: output.SetFromVector([math.nan]))
        self.DeclarePeriodicDiscreteUpdateEvent(float(period), float(offset), self._update)

    def get_proximity_end_x_input_port(self):
        return self._end_x

    def get_contact_output_port(self):
        return self._contact

    def get_contact_probabilities_output_port(self):
        return self._probabilities

    def get_contact_sigma_output_port(self):
        return self._sigma

    has_uncertainty = False
    """The geometric estimator gives no σ_l."""

    SENSOR_OUTPUT = "end_x"
    """The VisualSensors output its one input reads (`lidar_end_x` / `rgbd_end_x`)."""

    def _update(self, context, discrete_state):
        contact, probabilities = geometric_estimate(self._end_x.Eval(context), self._cfg,
                                                    self._params)
        discrete_state.get_mutable_vector(self._contact_state).SetFromVector(contact)
        discrete_state.get_mutable_vector(self._probabilities_state).SetFromVector(probabilities)
