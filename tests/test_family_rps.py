"""The orbit of the paper's RPS on a family object and the family settings that end it, and
the realignment near the target that keeps a cylinder from its target (docs/index.md, "Orbits
on the family" and "Realigning near the target"). Slow (≈ 1–1.5 min on two busy cores): run
with `make test-full` or `pytest -m slow`."""

import dataclasses

import numpy as np
import pytest

from drake_push.control.rps import RpsMode
from drake_push.experiments.paper import FAMILY_SEED, FAMILY_SIZES
from drake_push.experiments.trial import configure, run_trial
from drake_push.sim.family_io import family_specs
from drake_push.station.config import load_system_config


def push_for_150_s(config, trial):
    """The trial of `config` on the family spec `trial` (its object, friction and target),
    ended after 150 s instead of the preset's 300 s."""
    config = configure(config, trial.object_path, trial.friction)
    config = dataclasses.replace(config, trial=dataclasses.replace(config.trial,
                                                                   max_time=150.0))
    return run_trial(config, trial.target)


@pytest.mark.slow
def test_family_settings_deliver_a_box_the_paper_law_orbits(tmp_path):
    # family-val's object 36: a 28.3 kg box, friction ground 0.27 / bumper 0.31, its target
    # 2.2 m away at −71°. Under the paper's law the skin circles the target for the whole
    # trial, never nearer than 11 cm (measured 0.113 m in 300 s).
    trial = family_specs("val", FAMILY_SIZES["val"], FAMILY_SEED, tmp_path)[36]
    assert trial.object_path.endswith("obj_0036_box.sdf")
    paper, family = (push_for_150_s(load_system_config(system), trial)
                     for system in ("tactile", "tactile_family"))
    assert not paper.summary.success and paper.summary.min_distance > 0.1
    # It circles: in the last 100 s the base turns through more than half a turn (3.9 rad
    # measured) while the contact point stays 0.1-1.5 m from the target.
    t, yaw = paper.series["time"], np.unwrap(paper.series["base_pose"][:, 2])
    late = t >= t[-1] - 100.0
    assert abs(yaw[late][-1] - yaw[late][0]) > np.pi
    distance = paper.series["contact_distance"][late]
    assert 0.1 < np.nanmin(distance) and np.nanmax(distance) < 1.5
    assert family.summary.success and family.summary.end_reason == "success"
    assert family.summary.sim_time < 150.0


@pytest.mark.slow
def test_no_realignment_near_the_target_delivers_a_cylinder(tmp_path):
    # family-val's object 45: a cylinder, its target about 2 m away. With d_th = 1 m and the hold
    # but realigning to the end, the skin reaches 9.8 cm at 80 s and then slides the cylinder
    # off the line to the target and sweeps it back, for the rest of the trial (0.087 m in
    # 300 s). Without realignment inside 0.15 m it is delivered at 76.7 s.
    trial = family_specs("val", FAMILY_SIZES["val"], FAMILY_SEED, tmp_path)[45]
    assert trial.object_path.endswith("obj_0045_cylinder.sdf")
    family = load_system_config("tactile_family")
    realigning, near = (
        push_for_150_s(dataclasses.replace(
            family, rps=dataclasses.replace(family.rps, realign_min_distance=distance)), trial)
        for distance in (0.0, 0.15))
    assert not realigning.summary.success and realigning.summary.min_distance > 0.07
    # after its closest approach it realigns and, in its last 50 s, gets farther than 0.2 m
    distance = realigning.series["contact_distance"]
    closest = int(np.nanargmin(distance))
    assert np.any(realigning.series["rps_mode"][closest:] == RpsMode.REALIGN)
    assert np.nanmax(distance[-500:]) > 0.2
    assert near.summary.success and near.summary.sim_time < 100.0
