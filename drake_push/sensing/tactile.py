"""The tactile skin on the front bumper: contact type and location from hydroelastic contact.

The paper's simulated contact sensor: a contact region narrower than `point_width` (5 cm) is a
*point* located at its mean; a region wider than that, or several regions more than `point_width`
apart, is a *line* located at the mean of its two extreme boundaries. Here the region is the set of
hydroelastic contact-surface polygons between the bumper and the object, in the base frame.
"""


import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import LeafSystem

from drake_push.sim.world import BUMPER_HALF_WIDTH


class ContactType(IntEnum):
    """The `type` entry of a `contact` vector."""

    NONE = 0
    POINT = 1
    LINE = 2


@dataclass
class TactileSkinConfig:
    """Parameters of the simulated skin."""

    period: float = 0.1
    """Sampling period (s): the skin is read at 10 Hz like the paper's sensors."""
    point_width: float = 0.05
    """Regions narrower than this are point contacts (m)."""
    taxel_size: float = 0.05
    """Length of one taxel along the bumper (m): 0.05 gives the paper's 12 columns."""
    taxel_threshold: float = 1.0
    """Normal force at which a taxel activates (N)."""

    def validate(self) -> None:
        for name in ("period", "point_width", "taxel_size", "taxel_threshold"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"tactile.{name} must be a positive number, got {value!r}")
        count = 2 * BUMPER_HALF_WIDTH / self.taxel_size
        if abs(count - round(count)) > 1e-6:
            raise ValueError(f"tactile.taxel_size must divide the bumper width "
                             f"{2 * BUMPER_HALF_WIDTH} m, got {self.taxel_size}")

    @property
    def num_taxels(self) -> int:
        return int(round(2 * BUMPER_HALF_WIDTH / self.taxel_size))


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


def classify_contact(patch: ContactPatch, point_width: float = 0.05) -> tuple[ContactType, float]:
    """The paper's 5 cm rule: (type, l) of a bumper contact patch. No contact gives (NONE, 0)."""
    if patch.force.size == 0 or patch.force.sum() <= 0:
        return ContactType.NONE, 0.0
    low, high = patch.y_low.min(), patch.y_high.max()
    if high - low < point_width:
        return ContactType.POINT, float(np.dot(patch.force, patch.y_centroid) / patch.force.sum())
    return ContactType.LINE, float(0.5 * (low + high))


def taxel_forces(patch: ContactPatch, taxel_size: float = 0.05) -> np.ndarray:
    """Normal force on each taxel (N), taxel 0 at y = −BUMPER_HALF_WIDTH (the robot's right).
    Each polygon's force is shared among the taxels its y range overlaps, by overlap length."""
    count = int(round(2 * BUMPER_HALF_WIDTH / taxel_size))
    edges = -BUMPER_HALF_WIDTH + taxel_size * np.arange(count + 1)
    low = np.clip(patch.y_low, edges[0], edges[-1])[:, None]
    high = np.clip(patch.y_high, edges[0], edges[-1])[:, None]
    overlap = np.clip(np.minimum(high, edges[1:]) - np.maximum(low, edges[:-1]), 0.0, None)
    span = overlap.sum(axis=1, keepdims=True)
    share = np.divide(overlap, span, out=np.zeros_like(overlap), where=span > 0)
    return patch.force @ share


def bumper_patch(contact_results: ContactResults, bumper_ids, object_ids,
                 base_pose: np.ndarray) -> ContactPatch:
    """Collects the bumper–object hydroelastic polygons of `contact_results` in the base frame
    R given the base pose [x, y, θ] in the world. A polygon's force is its centroid pressure ×
    its area, exact for the linear pressure field on it."""
    x, y, theta = base_pose
    c, s = math.cos(theta), math.sin(theta)
    parts = []
    for i in range(contact_results.num_hydroelastic_contacts()):
        surface = contact_results.hydroelastic_contact_info(i).contact_surface()
        ids = {surface.id_M(), surface.id_N()}
        if not (ids & bumper_ids and ids & object_ids):
            continue
        mesh, field = surface.poly_mesh_W(), surface.poly_e_MN()
        vertices = np.array([mesh.vertex(v) for v in range(mesh.num_vertices())])
        vertex_y = -s * (vertices[:, 0] - x) + c * (vertices[:, 1] - y)
        face_data = np.asarray(mesh.face_data())
        starts = [0]
        for _ in range(mesh.num_faces() - 1):
            starts.append(starts[-1] + face_data[starts[-1]] + 1)
        starts = np.array(starts)
        counts = face_data[starts]
        offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
        members = np.delete(face_data, starts)
        y_members = vertex_y[members]
        centroids = [mesh.element_centroid(f) for f in range(mesh.num_faces())]
        force = np.array([field.EvaluateCartesian(f, p) * mesh.area(f)
                          for f, p in enumerate(centroids)])
        centroids = np.array(centroids)
        parts.append((np.minimum.reduceat(y_members, offsets),
                      np.maximum.reduceat(y_members, offsets),
                      -s * (centroids[:, 0] - x) + c * (centroids[:, 1] - y), force))
    if not parts:
        return ContactPatch.empty()
    return ContactPatch(*(np.concatenate(column) for column in zip(*parts)))


class TactileSkin(LeafSystem):
    """The tactile bumper, sampled every `config.period` seconds.

    Input ports:
      contact_results: the plant's ContactResults.
      base_pose: [x, y, θ] of the base in the world (m, m, rad).
    `offset` (s) shifts the sampling instants; a system sets it one plant step before the
    controller's updates so the controller acts on a contact 10 ms old rather than one period.

    Output ports (state, updated at the skin rate):
      contact: [type, l] — ContactType and lateral position l on the bumper in the base frame (m).
      taxels: normal force on each taxel, right (−y) to left (+y) (N).
      taxels_active: 1.0 where a taxel's force reaches `taxel_threshold`, else 0.0.
      normal_force: total bumper–object normal force (N).
    """

    def __init__(self, bumper_geometries, object_geometries,
                 config: TactileSkinConfig = TactileSkinConfig(), offset: float = 0.0):
        super().__init__()
        config.validate()
        self._config = config
        self._bumper_ids = set(bumper_geometries)
        self._object_ids = set(object_geometries)
        self.contact_results_input_port = self.DeclareAbstractInputPort(
            "contact_results", Value(ContactResults()))
        self.base_pose_input_port = self.DeclareVectorInputPort("base_pose", 3)
        n = config.num_taxels
        self._contact_state = self.DeclareDiscreteState(2)
        self._taxel_state = self.DeclareDiscreteState(n)
        self._active_state = self.DeclareDiscreteState(n)
        self._force_state = self.DeclareDiscreteState(1)
        self.contact_output_port = self.DeclareStateOutputPort("contact", self._contact_state)
        self.taxels_output_port = self.DeclareStateOutputPort("taxels", self._taxel_state)
        self.taxels_active_output_port = self.DeclareStateOutputPort(
            "taxels_active", self._active_state)
        self.normal_force_output_port = self.DeclareStateOutputPort(
            "normal_force", self._force_state)
        self.DeclarePeriodicDiscreteUpdateEvent(config.period, offset, self._sample)

    def _sample(self, context, discrete_state):
        patch = bumper_patch(self.contact_results_input_port.Eval(context), self._bumper_ids,
                             self._object_ids, self.base_pose_input_port.Eval(context))
        kind, l = classify_contact(patch, self._config.point_width)
        forces = taxel_forces(patch, self._config.taxel_size)
        discrete_state.set_value(self._contact_state, [float(kind), l])
        discrete_state.set_value(self._taxel_state, forces)
        discrete_state.set_value(self._active_state,
                                 (forces >= self._config.taxel_threshold).astype(float))
        discrete_state.set_value(self._force_state, [forces.sum()])
