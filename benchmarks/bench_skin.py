"""Cost of one tactile-skin sample's contact read-out (`bumper_patch`) against the reference
implementation it replaced, on the same contacts, in one process.

Contacts: the tactile system pushing each paper object towards (2, 2); the plant's ContactResults
are copied at every skin sample (0.1 s) of the first `--sim-time` seconds that has a bumper–object
contact. For each, the reference (a Python loop over the vertices and faces, as before issue 17)
and the current `bumper_patch` must give the same ContactPatch to the bit; then both are timed on
all the contacts, alternating, median of `--repeats`. Also printed: the rest of a skin sample
(`binned_forces` + `filter_and_classify`) and the closed loop's wall time per 0.1 s of the same
push, for scale. Wall times on a shared machine are noisy: compare the ratio.

    python benchmarks/bench_skin.py [--sim-time 20] [--repeats 5]
"""

import argparse
import copy
import math
import statistics
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_push.experiments.trial import configure
from drake_push.sensing.tactile import (
    ContactPatch,
    binned_forces,
    bumper_patch,
    filter_and_classify,
)
from drake_push.sim.objects import OBJECTS
from drake_push.station.builder import build_system
from drake_push.station.config import SystemConfig


def reference_bumper_patch(contact_results, bumper_ids, object_ids, base_pose) -> ContactPatch:
    """`bumper_patch` as it was before issue 17 (kept as the benchmark's baseline)."""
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


def captured_contacts(object_name: str, sim_time: float):
    """(contact results, base pose) at each skin sample with a bumper contact, the closed loop's
    wall time (s) per 0.1 s simulated, and the skin."""
    system = build_system(configure(SystemConfig(), object_name, "mu1"), [2.0, 2.0])
    skin = system.skin
    simulator = Simulator(system.diagram)
    simulator.Initialize()
    captures, wall = [], 0.0
    for k in range(1, int(round(sim_time / 0.1)) + 1):
        start = time.perf_counter()
        simulator.AdvanceTo(0.1 * k)
        wall += time.perf_counter() - start
        context = skin.GetMyContextFromRoot(simulator.get_context())
        results = copy.copy(skin.get_contact_results_input_port().Eval(context))
        pose = skin.get_base_pose_input_port().Eval(context).copy()
        if len(bumper_patch(results, skin._bumper_ids, skin._object_ids, pose).force):
            captures.append((results, pose))
    return captures, wall / (sim_time / 0.1), skin


def same_patch(a: ContactPatch, b: ContactPatch) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f))
               for f in ("y_low", "y_high", "y_centroid", "force"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-time", type=float, default=20.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"{'object':16s} {'contacts':>8s} {'reference':>10s} {'current':>10s} {'ratio':>7s} "
          f"{'rest':>8s} {'loop/0.1s':>10s}  (per skin sample)")
    for name in OBJECTS:
        captures, plant, skin = captured_contacts(name, args.sim_time)
        for results, pose in captures:
            ids = (skin._bumper_ids, skin._object_ids)
            if not same_patch(reference_bumper_patch(results, *ids, pose),
                              bumper_patch(results, *ids, pose)):
                raise SystemExit(f"{name}: bumper_patch differs from the reference")

        def run(fn):
            start = time.perf_counter()
            for results, pose in captures:
                fn(results, skin._bumper_ids, skin._object_ids, pose)
            return (time.perf_counter() - start) / len(captures)

        walls = {"reference": [], "current": []}
        for _ in range(args.repeats):
            walls["reference"].append(run(reference_bumper_patch))
            walls["current"].append(run(bumper_patch))
        ref, cur = (statistics.median(walls[k]) for k in ("reference", "current"))
        config = skin._config
        patches = [bumper_patch(r, skin._bumper_ids, skin._object_ids, p) for r, p in captures]
        profile = np.zeros(config.num_profile_bins)
        touched = np.zeros(config.num_profile_bins, dtype=bool)
        start = time.perf_counter()
        for patch in patches:
            forces = binned_forces(patch, config.profile_resolution)
            filter_and_classify(config, profile, touched, forces / config.profile_resolution)
        rest = (time.perf_counter() - start) / len(patches)
        print(f"{name:16s} {len(captures):8d} {1e6 * ref:8.0f}us {1e6 * cur:8.0f}us "
              f"{cur / ref:6.2f}x {1e6 * rest:6.0f}us {1e3 * plant:8.2f}ms")
    print("bit-identical ContactPatch on every contact: yes")


if __name__ == "__main__":
    main()
