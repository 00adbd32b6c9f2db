"""Writing the procedural family to disk (docs/family.md): one SDFormat file per object (plus,
per prism, a Wavefront .obj surface and a .vtk tetrahedral mesh), loaded and checked through
the simulator's own path; rejected objects are resampled and counted; `family.json` lists
what was written.

`generate_family(n, seed, out_dir)` is what `drake-push objects` runs; `family_specs(split, n,
seed, out_dir)` gives campaign-ready (object file, friction pair, target) trials for the
`train` / `val` / `test` / `novel` splits.
"""

import dataclasses
import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from drake_push.io import write_text_atomic
from drake_push.sim.family import FamilyConfig, ObjectSpec, SampleRejected, sample_spec
from drake_push.sim.prism_mesh import prism_tetrahedra, vtk_text
from drake_push.sim.world import ObjectPlacement, WorldConfig, add_world, solve_friction

COLORS = {"box": "0.76 0.60 0.42", "cylinder": "0.25 0.45 0.70", "l_shape": "0.55 0.70 0.40",
          "t_shape": "0.80 0.45 0.35", "triangular_prism": "0.60 0.45 0.75",
          "hexagonal_prism": "0.85 0.70 0.30"}
"""Visual colour (RGB) of each class."""

RESOLUTION_HINTS = {"foot": 0.1, "cylinder": 0.03, "box": 0.05, "prism": 0.05}
"""`drake:mesh_resolution_hint` per part (m): as the catalogue's objects, a coarse cylinder
foot below the bumper and a fine (3 cm) cylinder side, so the bumper sees a round contact."""

START_CONTACT_DISTANCE = 1e-3
"""An object whose geometry starts closer than this (m) to the robot's is rejected."""


def obj_text(polygon, height: float) -> str:
    """A closed, outward-wound Wavefront mesh of the right prism over the CCW `polygon`,
    z ∈ [-height/2, height/2], with one outward normal per face (`vn`, flat shading: Drake's
    renderers refuse an OBJ without normals, so the LiDAR and the camera could not see it)."""
    p = np.asarray(polygon, dtype=float)
    k = len(p)
    vertices = np.array([(x, y, z) for z in (-0.5 * height, 0.5 * height) for x, y in p])
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
    faces = [(1, i + 2, i + 1) for i in range(1, k - 1)]  # bottom, normal -z
    faces += [(k + 1, k + i + 1, k + i + 2) for i in range(1, k - 1)]  # top, normal +z
    for i in range(k):
        j = (i + 1) % k
        faces += [(i + 1, j + 1, k + j + 1), (i + 1, k + j + 1, k + i + 1)]
    normals = []
    for a, b, c in faces:
        n = np.cross(vertices[b - 1] - vertices[a - 1], vertices[c - 1] - vertices[a - 1])
        normals.append(n / np.linalg.norm(n))
    lines += [f"vn {x:.9g} {y:.9g} {z:.9g}" for x, y, z in normals]
    lines += [f"f {a}//{n} {b}//{n} {c}//{n}" for n, (a, b, c) in enumerate(faces, start=1)]
    return "\n".join(lines) + "\n"


def _pose(xyz) -> str:
    return "<pose>" + " ".join(f"{v:.9g}" for v in xyz) + " 0 0 0</pose>"


def _geometry(part, mesh_uri: str | None) -> str:
    if part.kind == "box":
        return "<box><size>" + " ".join(f"{v:.9g}" for v in part.size) + "</size></box>"
    if part.kind == "cylinder":
        return (f"<cylinder><radius>{part.size[0]:.9g}</radius>"
                f"<length>{part.size[1]:.9g}</length></cylinder>")
    return f"<mesh><uri>{escape(mesh_uri)}</uri></mesh>"


def sdf_text(spec: ObjectSpec, mesh_uris: dict, config: FamilyConfig) -> str:
    """The SDFormat model of `spec`: one link, the composite inertia about the centre of mass,
    and per part a visual and a compliant hydroelastic collision geometry whose μ makes
    Drake's combination with the world's ground and bumper μ give the spec's friction pair.
    `mesh_uris`: part index → (visual .obj, collision .vtk) of each prism part."""
    props = spec.mass_properties()
    inertia = props.inertia
    mu = solve_friction(spec.friction)[0]
    color = COLORS[spec.shape_class]
    body = []
    for k, part in enumerate(spec.parts):
        foot = part.kind == "cylinder" and part.z_range()[0] == 0.0 and len(spec.parts) > 1
        hint = RESOLUTION_HINTS["foot" if foot else part.kind]
        visual, collision = (_geometry(part, uri) for uri in mesh_uris.get(k, (None, None)))
        body.append(
            f'    <visual name="visual_{k}">{_pose(part.center)}<geometry>{visual}'
            f"</geometry>\n      <material><diffuse>{color} 1</diffuse></material></visual>\n"
            f'    <collision name="collision_{k}">{_pose(part.center)}<geometry>{collision}'
            "</geometry>\n      <drake:proximity_properties>\n"
            "        <drake:compliant_hydroelastic/>\n"
            f"        <drake:hydroelastic_modulus>{config.hydroelastic_modulus:.9g}"
            "</drake:hydroelastic_modulus>\n"
            f"        <drake:mesh_resolution_hint>{hint}</drake:mesh_resolution_hint>\n"
            "        <drake:hunt_crossley_dissipation>5.0</drake:hunt_crossley_dissipation>\n"
            f"        <drake:mu_dynamic>{mu:.9g}</drake:mu_dynamic>\n"
            f"        <drake:mu_static>{mu:.9g}</drake:mu_static>\n"
            "      </drake:proximity_properties>\n    </collision>\n")
    moments = "".join(f"<{n}>{inertia[i, j]:.12g}</{n}>" for n, (i, j) in
                      zip(("ixx", "iyy", "izz", "ixy", "ixz", "iyz"),
                          ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))))
    return ('<?xml version="1.0"?>\n'
            f"<!-- drake-push procedural object {spec.name}: {spec.shape_class}, "
            f"{spec.mass:.3f} kg. Model frame at the footprint centroid on the floor. -->\n"
            '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">\n'
            f'  <model name="{spec.name}">\n  <link name="{spec.name}">\n'
            f"    <inertial>{_pose(props.com)}<mass>{props.mass:.12g}</mass>\n"
            f"      <inertia>{moments}</inertia></inertial>\n"
            + "".join(body) + "  </link>\n  </model>\n</sdf>\n")


def write_object(spec: ObjectSpec, directory, config: FamilyConfig) -> list[Path]:
    """Writes `spec`'s .sdf (and per prism part its surface .obj, the visual, and its
    tetrahedral .vtk, the collision geometry: `drake_push.sim.prism_mesh`) into `directory`,
    atomically; returns the files written, the .sdf first."""
    directory = Path(directory)
    uris, written = {}, []
    for k, part in enumerate(spec.parts):
        if part.kind == "prism":
            uris[k] = (f"{spec.name}_{k}.obj", f"{spec.name}_{k}.vtk")
            written.append(write_text_atomic(directory / uris[k][0],
                                             obj_text(part.polygon, part.size[0])))
            written.append(write_text_atomic(directory / uris[k][1], vtk_text(
                *prism_tetrahedra(part.polygon, part.size[0]))))
    sdf = write_text_atomic(directory / f"{spec.name}.sdf", sdf_text(spec, uris, config))
    return [sdf, *written]


def load_rejection(path, spec: ObjectSpec, placement: ObjectPlacement) -> str | None:
    """Why the written object cannot be used, or None: it is loaded into the pushing world
    exactly as `--object PATH` is (`add_world`), its mass and centre of mass checked as loaded,
    and its geometry must start at least START_CONTACT_DISTANCE away from the robot's."""
    builder = DiagramBuilder()
    try:
        world = add_world(builder, WorldConfig(object=str(path), friction=spec.friction,
                                               placement=placement))
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
    except (ValueError, RuntimeError) as error:
        return f"drake_cannot_load: {str(error).splitlines()[0] if str(error) else error!r}"
    plant = world.plant
    body = plant.GetBodyByName(world.object_body_name, world.object)
    if not (math.isclose(body.default_mass(), spec.mass, rel_tol=1e-6)
            and np.allclose(body.default_com(), spec.com, atol=1e-6)
            and body.default_spatial_inertia().IsPhysicallyValid()):
        return "loaded_mismatch"
    sg_context = world.scene_graph.GetMyContextFromRoot(context)
    query = world.scene_graph.get_query_output_port().Eval(sg_context)
    base = {g for b in plant.GetBodyIndices(world.base)
            for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))}
    for id_base in base:
        for id_object in world.object_geometries:
            pair = query.ComputeSignedDistancePairClosestPoints(id_base, id_object)
            if pair.distance < START_CONTACT_DISTANCE:
                return "starts_in_contact"
    return None


@dataclass
class FamilyResult:
    """What `generate_family` wrote: the manifest entries and specs of the objects, and the
    rejected draws by reason."""

    objects: list
    specs: list = field(default_factory=list)
    rejections: Counter = field(default_factory=Counter)
    manifest: Path | None = None

    @property
    def rejected(self) -> int:
        return sum(self.rejections.values())


def manifest_entry(spec: ObjectSpec, sdf: Path, root: Path) -> dict:
    props = spec.mass_properties()
    footprint = np.vstack(spec.footprints())
    return dict(name=spec.name, shape_class=spec.shape_class, file=sdf.relative_to(root).as_posix(),
                dimensions={k: v if isinstance(v, int) else round(float(v), 6)
                            for k, v in spec.dimensions.items()},
                footprint_extent=np.round(footprint.max(0) - footprint.min(0), 6).tolist(),
                mass=round(spec.mass, 6), com=[round(v, 6) for v in spec.com],
                com_offset=[round(v, 6) for v in spec.com[:2]],
                ballast_fraction=round(spec.ballast_fraction, 4),
                inertia=np.round(props.inertia, 9).tolist(),
                friction=dataclasses.asdict(spec.friction))


def generate_family(n: int, seed: int, out_dir, config: FamilyConfig | None = None,
                    placement: ObjectPlacement | None = None, progress: bool = False,
                    max_attempts: int = 100) -> FamilyResult:
    """Samples, writes and checks `n` objects (classes in turn, so each class gets n/k) with
    `numpy.random.default_rng(seed)`; a rejected draw (`SampleRejected`, `load_rejection`) is
    resampled and counted. Writes `out_dir/family.json`. A class that fails `max_attempts`
    draws in a row is a ValueError naming it and the rejections. The first m objects of a
    seed do not depend on n."""
    config = config or FamilyConfig()
    config.validate()
    placement = placement or ObjectPlacement()
    placement.validate()
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be a positive integer, got {n!r}")
    out_dir = Path(out_dir)
    rng = np.random.default_rng(seed)
    result = FamilyResult(objects=[])
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="object", desc="objects", leave=False)
    try:
        for i in range(n):
            shape_class = config.classes[i % len(config.classes)]
            name = f"obj_{i:04d}_{shape_class}"
            for _ in range(max_attempts):
                try:
                    spec = sample_spec(rng, shape_class, config, name)
                except SampleRejected as rejection:
                    result.rejections[rejection.reason] += 1
                    continue
                files = write_object(spec, out_dir, config)
                reason = load_rejection(files[0], spec, placement)
                if reason is None:
                    result.objects.append(manifest_entry(spec, files[0], out_dir))
                    result.specs.append(spec)
                    break
                result.rejections[reason.split(":")[0]] += 1
                for path in files:
                    path.unlink(missing_ok=True)
            else:
                raise ValueError(f"could not sample a usable {shape_class} in {max_attempts} "
                                 f"draws (rejections so far: {dict(result.rejections)}); "
                                 "widen the family's ranges or the placement gap")
            if bar is not None:
                bar.update(1)
                bar.set_postfix(rejected=result.rejected)
    finally:
        if bar is not None:
            bar.close()
    manifest = dict(seed=seed, n=n, config=dataclasses.asdict(config),
                    placement=dataclasses.asdict(placement),
                    rejections=dict(sorted(result.rejections.items())),
                    objects=result.objects)
    result.manifest = write_text_atomic(out_dir / "family.json",
                                        json.dumps(manifest, indent=1, allow_nan=False) + "\n")
    return result


def load_manifest(path) -> dict:
    """The `family.json` of a generated folder (or the file itself)."""
    path = Path(path)
    path = path / "family.json" if path.is_dir() else path
    if not path.is_file():
        raise ValueError(f"no family manifest at {str(path)!r}; run drake-push objects first")
    return json.loads(path.read_text())


SPLITS = {"train": 0, "val": 1, "test": 2, "novel": 3}
"""Split name → the index that, with the seed, seeds its objects and targets."""

NOVEL_CLASSES = ("t_shape", "triangular_prism")
"""Shape classes held out of `train`/`val`/`test` entirely: only `novel` has them."""

TARGET_RING = (1.0, 3.0)
"""Radii (m) of the ring the family's targets are drawn on (uniform over its area, any
bearing)."""


@dataclass(frozen=True)
class FamilyTrial:
    """One campaign trial on the family: object model file, its friction pair, target (m)."""

    object_path: str
    friction: str
    """'OBJECT_GROUND,OBJECT_ROBOT', as `--friction` takes it."""
    target: tuple


def family_specs(split: str, n: int, seed: int, out_dir,
                 config: FamilyConfig | None = None) -> list[FamilyTrial]:
    """`n` trials of `split` (`SPLITS`), each on its own object generated into
    `out_dir/<split>/` with its sampled friction pair, towards a target drawn over the whole
    ring `TARGET_RING` around the start. `train`, `val` and `test` use the classes of `config`
    without `NOVEL_CLASSES`; `novel` only those. Splits never share a seed stream."""
    if split not in SPLITS:
        raise ValueError(f"unknown family split {split!r}: expected one of {list(SPLITS)}")
    base = config or FamilyConfig()
    classes = [c for c in base.classes if (c in NOVEL_CLASSES) == (split == "novel")]
    if not classes:
        raise ValueError(f"family split {split!r} has no shape class in {base.classes}")
    config = dataclasses.replace(base, classes=classes)
    objects_seed, targets_seed = np.random.SeedSequence([seed, SPLITS[split]]).spawn(2)
    folder = Path(out_dir) / split
    family = generate_family(n, int(objects_seed.generate_state(1)[0]), folder, config)
    rng = np.random.default_rng(targets_seed)
    radius = np.sqrt(rng.uniform(TARGET_RING[0] ** 2, TARGET_RING[1] ** 2, size=n))
    bearing = rng.uniform(-math.pi, math.pi, size=n)
    return [FamilyTrial(object_path=str(folder / o["file"]),
                        friction=f"{o['friction']['object_ground']},"
                                 f"{o['friction']['object_robot']}",
                        target=(round(float(r * math.cos(a)), 4),
                                round(float(r * math.sin(a)), 4)))
            for o, r, a in zip(family.objects, radius, bearing)]
