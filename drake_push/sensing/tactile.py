"""The tactile skin on the front bumper: contact type and location from hydroelastic contact.

The paper's simulated contact sensor: a contact region narrower than `point_width` (5 cm) is a
*point* located at its mean; a region wider than that, or several regions more than `point_width`
apart, is a *line* located at the mean of its two extreme boundaries.

The region here is where the bumper's line force density exceeds `density_threshold` (and
`relative_threshold` of its peak) after a first-order low-pass filter, as on the real robot,
whose taxels are "low-pass filtered and thresholded" (docs/paper.md §1.4). Each sample spreads
the hydroelastic bumper–object polygons over `profile_resolution`-wide bins along the bumper (the
force profile, N/m), filters the profile with time constant `filter_time_constant`, thresholds it
(optionally with hysteresis: a touched bin is released only below `release_fraction` of the
threshold) and finds the region's boundaries where the filtered profile crosses the threshold,
interpolated between bins.
Without the filter and threshold an object that rocks on the compliant bumper, or a box face just
leaving flush contact, flips the label between its extremes from one sample to the next (e.g.
+0.10 m and −0.23 m in alternate samples). The defaults are light on purpose: with a higher
threshold or a slower filter the RPS pushes the non-uniform box worse, and a slower filter turns
a point sliding along the bumper into a line (docs/results/README.md, "The skin's filter").
"""


import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import Value
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import LeafSystem

from drake_push.sensing.tactile_profile import (  # noqa: F401  (the profile's API, from here too)
    ContactPatch,
    ContactType,
    bin_centres,
    binned_forces,
    classify_profile,
    filter_and_classify,
    force_weighted_centre,
)
from drake_push.sim.world import BUMPER_HALF_WIDTH
from drake_push.validation import check_positive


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
    profile_resolution: float = 0.005
    """Width of the bins of the force profile along the bumper (m)."""
    filter_time_constant: float = 0.1
    """Time constant of the low-pass filter on the force profile (s); 0 disables it."""
    density_threshold: float = 2.0
    """Filtered line force density from which the bumper counts as touched (N/m)."""
    relative_threshold: float = 0.02
    """The threshold is at least this fraction of the filtered profile's peak, so that a strong
    contact sliding along the bumper does not leave a trail above an absolute threshold."""
    release_fraction: float = 1.0
    """Hysteresis: a bin already touched stays touched down to this fraction of the threshold
    (1 = none, the default). 0.25 halves the non-uniform box's label flicker, but the CPM
    trained on it pushed worse (docs/results/README.md, "The skin's filter")."""

    def validate(self) -> None:
        for name in ("period", "point_width", "taxel_size", "taxel_threshold",
                     "profile_resolution", "density_threshold"):
            check_positive(f"tactile.{name}", getattr(self, name))
        release = self.release_fraction
        if not (isinstance(release, (int, float)) and 0 < release <= 1):
            raise ValueError(f"tactile.release_fraction must be a fraction in (0, 1], got "
                             f"{release!r}")
        if not (isinstance(self.relative_threshold, (int, float))
                and 0 <= self.relative_threshold < 1):
            raise ValueError(f"tactile.relative_threshold must be a fraction in [0, 1), got "
                             f"{self.relative_threshold!r}")
        tau = self.filter_time_constant
        if not (isinstance(tau, (int, float)) and math.isfinite(tau) and tau >= 0):
            raise ValueError(f"tactile.filter_time_constant must be a number >= 0 (s), got "
                             f"{tau!r}")
        for name in ("taxel_size", "profile_resolution"):
            count = 2 * BUMPER_HALF_WIDTH / getattr(self, name)
            if abs(count - round(count)) > 1e-6:
                raise ValueError(f"tactile.{name} must divide the bumper width "
                                 f"{2 * BUMPER_HALF_WIDTH} m, got {getattr(self, name)}")
        if self.num_profile_bins % self.num_taxels:
            raise ValueError(f"tactile.profile_resolution must divide tactile.taxel_size "
                             f"{self.taxel_size} m (the taxels sum the profile's bins), got "
                             f"{self.profile_resolution}")

    @property
    def num_taxels(self) -> int:
        return int(round(2 * BUMPER_HALF_WIDTH / self.taxel_size))

    @property
    def num_profile_bins(self) -> int:
        return int(round(2 * BUMPER_HALF_WIDTH / self.profile_resolution))

    @property
    def filter_gain(self) -> float:
        """The weight of a new sample in the filtered profile, 1 − exp(−period / τ)."""
        if self.filter_time_constant == 0:
            return 1.0
        return 1.0 - math.exp(-self.period / self.filter_time_constant)


def polygon_members(face_data) -> tuple[np.ndarray, np.ndarray]:
    """Parses a PolygonSurfaceMesh's `face_data()` ([n₀, v…, n₁, v…, …]: each polygon's vertex
    count, then its vertex indices) into (members, offsets): the polygons' vertex indices one
    after the other, and where each polygon's run starts in `members` (for `ufunc.reduceat`)."""
    counts = list(face_data)
    members, offsets, i, size = [], [], 0, len(counts)
    while i < size:  # plain lists: a few dozen polygons cost less so than in numpy calls
        offsets.append(len(members))
        members += counts[i + 1:i + 1 + counts[i]]
        i += counts[i] + 1
    if i != size:
        raise ValueError(f"face_data must be polygon runs [count, vertex indices...], got a "
                         f"run overrunning its {size} entries")
    return np.array(members, dtype=np.intp), np.array(offsets, dtype=np.intp)


_POINTS = np.dtype((np.float64, 3))


def surface_mesh(surface):
    """(mesh, pressure field, (V, 3) vertices in the world, members, offsets) of a hydroelastic
    ContactSurface in either representation (`world.plant.contact_surface_representation`):
    the polygons' or triangles' vertex indices one after the other and where each face's run
    starts (`polygon_members`)."""
    if surface.is_triangle():
        mesh = surface.tri_mesh_W()
        triangles = mesh.triangles()
        members = np.fromiter((t.vertex(i) for t in triangles for i in range(3)),
                              dtype=np.intp, count=3 * len(triangles))
        return (mesh, surface.tri_e_MN(), np.array(mesh.vertices(), dtype=float).reshape(-1, 3),
                members, np.arange(0, 3 * len(triangles), 3, dtype=np.intp))
    mesh = surface.poly_mesh_W()
    count = mesh.num_vertices()
    vertices = np.fromiter(map(mesh.vertex, range(count)), dtype=_POINTS, count=count)
    return (mesh, surface.poly_e_MN(), vertices) + polygon_members(mesh.face_data())


def bumper_patch(contact_results: ContactResults, bumper_ids, object_ids,
                 base_pose: np.ndarray, centroids: bool = True) -> ContactPatch:
    """Collects the bumper–object hydroelastic faces of `contact_results` in the base frame
    R given the base pose [x, y, θ] in the world. A polygon's force is its centroid pressure ×
    its area, exact for the linear pressure field on it. With `centroids` False the patch's
    y_centroid is left empty (the skin reads only the y ranges and the forces).

    A polygon mesh is read with one binding call per vertex and three per polygon (pydrake has
    no bulk accessor for polygon meshes): through `map` into `np.fromiter`, which costs less
    than a Python loop and a list. A triangle mesh (the plant 2.0–3.2 times slower;
    docs/results/README.md, "Triangle contact surfaces") has its vertices in one call."""
    x, y, theta = base_pose
    c, s = math.cos(theta), math.sin(theta)
    parts = []
    for i in range(contact_results.num_hydroelastic_contacts()):
        surface = contact_results.hydroelastic_contact_info(i).contact_surface()
        ids = {surface.id_M(), surface.id_N()}
        if not (ids & bumper_ids and ids & object_ids):
            continue
        mesh, field, vertices, members, offsets = surface_mesh(surface)
        faces = range(mesh.num_elements())
        vertex_y = -s * (vertices[:, 0] - x) + c * (vertices[:, 1] - y)
        y_members = vertex_y[members]
        points = list(map(mesh.element_centroid, faces))
        force = (np.fromiter(map(field.EvaluateCartesian, faces, points), dtype=float,
                             count=len(faces))
                 * np.fromiter(map(mesh.area, faces), dtype=float, count=len(faces)))
        if centroids:
            points = np.array(points)
            y_centroid = -s * (points[:, 0] - x) + c * (points[:, 1] - y)
        else:
            y_centroid = np.zeros(0)
        parts.append((np.minimum.reduceat(y_members, offsets),
                      np.maximum.reduceat(y_members, offsets), y_centroid, force))
    if not parts:
        return ContactPatch.empty()
    if len(parts) == 1:
        return ContactPatch(*parts[0])
    return ContactPatch(*(np.concatenate(column) for column in zip(*parts)))


class TactileSkin(LeafSystem):
    """The tactile bumper, sampled every `config.period` seconds.

    .. pydrake_system::

        name: TactileSkin
        input_ports:
        - contact_results
        - base_pose
        output_ports:
        - contact
        - force_profile
        - contact_centre
        - taxels
        - taxels_active
        - normal_force

    Input ports:
      contact_results: the plant's ContactResults.
      base_pose: [x, y, θ] of the base in the world (m, m, rad).
    `offset` (s) shifts the sampling instants; a system sets it one plant step before the
    controller's updates so the controller acts on a contact 10 ms old rather than one period.

    Output ports (state, updated at the skin rate):
      contact: [type, l] — ContactType and lateral position l on the bumper in the base frame (m),
        from the filtered, thresholded force profile (see the module docstring).
      force_profile: the filtered line force density along the bumper, right (−y) to left (+y),
        one value per `profile_resolution` bin (N/m).
      contact_centre: [l_c], the force-weighted centre of the touched region
        (`force_weighted_centre`, m in the base frame; NaN without contact).
      taxels: instantaneous normal force on each taxel, right (−y) to left (+y) (N).
      taxels_active: 1.0 where a taxel's force reaches `taxel_threshold`, else 0.0.
      normal_force: instantaneous total bumper–object normal force (N).
    """

    def __init__(self, bumper_geometries, object_geometries,
                 config: TactileSkinConfig = TactileSkinConfig(), offset: float = 0.0):
        super().__init__()
        config.validate()
        self._config = config
        self._bumper_ids = set(bumper_geometries)
        self._object_ids = set(object_geometries)
        self._contact_results_input_port = self.DeclareAbstractInputPort(
            "contact_results", Value(ContactResults()))
        self._base_pose_input_port = self.DeclareVectorInputPort("base_pose", 3)
        n = config.num_taxels
        self._contact_state = self.DeclareDiscreteState(2)
        self._taxel_state = self.DeclareDiscreteState(n)
        self._active_state = self.DeclareDiscreteState(n)
        self._force_state = self.DeclareDiscreteState(1)
        self._profile_state = self.DeclareDiscreteState(config.num_profile_bins)
        self._centre_state = self.DeclareDiscreteState([math.nan])
        self._touched_state = self.DeclareDiscreteState(config.num_profile_bins)
        self._contact_output_port = self.DeclareStateOutputPort("contact", self._contact_state)
        self._taxels_output_port = self.DeclareStateOutputPort("taxels", self._taxel_state)
        self._taxels_active_output_port = self.DeclareStateOutputPort(
            "taxels_active", self._active_state)
        self._normal_force_output_port = self.DeclareStateOutputPort(
            "normal_force", self._force_state)
        self._force_profile_output_port = self.DeclareStateOutputPort(
            "force_profile", self._profile_state)
        self._contact_centre_output_port = self.DeclareStateOutputPort(
            "contact_centre", self._centre_state)
        self.DeclarePeriodicDiscreteUpdateEvent(config.period, offset, self._sample)

    def get_contact_results_input_port(self):
        return self._contact_results_input_port

    def get_base_pose_input_port(self):
        return self._base_pose_input_port

    def get_contact_output_port(self):
        return self._contact_output_port

    def get_taxels_output_port(self):
        return self._taxels_output_port

    def get_taxels_active_output_port(self):
        return self._taxels_active_output_port

    def get_normal_force_output_port(self):
        return self._normal_force_output_port

    def get_force_profile_output_port(self):
        return self._force_profile_output_port

    def get_contact_centre_output_port(self):
        return self._contact_centre_output_port

    def _sample(self, context, discrete_state):
        patch = bumper_patch(self._contact_results_input_port.Eval(context), self._bumper_ids,
                             self._object_ids, self._base_pose_input_port.Eval(context),
                             centroids=False)
        config = self._config
        bin_forces = binned_forces(patch, config.profile_resolution)
        forces = bin_forces.reshape(config.num_taxels, -1).sum(axis=1)  # bins nest in taxels
        profile, touched, kind, l = filter_and_classify(
            config, context.get_discrete_state(self._profile_state).value(),
            context.get_discrete_state(self._touched_state).value() > 0.5,
            bin_forces / config.profile_resolution)
        discrete_state.set_value(self._profile_state, profile)
        discrete_state.set_value(self._touched_state, touched.astype(float))
        # NaN exactly where the label has no contact: both read the same touched bins
        discrete_state.set_value(self._centre_state, [force_weighted_centre(profile, touched)])
        discrete_state.set_value(self._contact_state, [float(kind), l])
        discrete_state.set_value(self._taxel_state, forces)
        discrete_state.set_value(self._active_state,
                                 (forces >= config.taxel_threshold).astype(float))
        discrete_state.set_value(self._force_state, [forces.sum()])
