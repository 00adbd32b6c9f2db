import dataclasses
import math

import numpy as np
import pytest

from drake_push.station.builder import build_system
from drake_push.station.config import (
    SystemConfig,
    available_systems,
    check_keys,
    load_system_config,
)
from drake_push.station.overrides import apply_overrides, canonical_override


def test_shipped_systems_load():
    assert {"tactile", "tactile_nps"} <= set(available_systems())
    tactile = load_system_config("tactile")
    # The YAML holds only its description: the rest are the defaults (MultibodyPlantConfig
    # has no __eq__, so compare reprs).
    assert repr(tactile) == repr(SystemConfig(description=tactile.description))
    nps = load_system_config("tactile_nps")
    assert not nps.rps.adaptive and not nps.rps.realignment
    # The skin with the family's RPS settings: only d_th, the realigning turn and the
    # realignment's minimum distance differ.
    family = load_system_config("tactile_family")
    assert family.rps.d_th == 1.0 and family.rps.realign_hold_opposed
    assert family.rps.realign_min_distance == 0.15
    assert (repr(dataclasses.replace(family.rps, d_th=0.5, realign_hold_opposed=False,
                                     realign_min_distance=0.0)) == repr(tactile.rps))
    assert repr(dataclasses.replace(family, rps=tactile.rps, description="")) == repr(
        dataclasses.replace(tactile, description=""))
    # The fast plant: only the step and the bumper differ from the tactile defaults.
    fast = load_system_config("tactile_fast")
    assert (fast.world.plant.time_step, fast.world.bumper_compliance) == (0.02, "rigid")
    fast.world.plant.time_step = tactile.world.plant.time_step
    assert repr(dataclasses.replace(fast, description="", world=dataclasses.replace(
        fast.world, bumper_compliance="compliant"))) == repr(
        dataclasses.replace(tactile, description=""))
    # The model-free LiDAR robot on the same plant, with cast beams.
    geometric_fast = load_system_config("lidar_geometric_fast")
    geometric = load_system_config("lidar_geometric_delivery")
    assert geometric_fast.sensors.lidar.backend == "raycast"
    assert repr(geometric_fast.world) == repr(load_system_config("tactile_fast").world)
    rendered = dataclasses.replace(geometric_fast.sensors.lidar, backend="render")
    assert repr(dataclasses.replace(
        geometric_fast, description="", world=geometric.world,
        sensors=dataclasses.replace(geometric_fast.sensors, lidar=rendered))) == repr(
        dataclasses.replace(geometric, description=""))


def test_unknown_yaml_key_is_named(tmp_path):
    path = tmp_path / "typo.yaml"
    path.write_text("rps:\n  k_vv: 0.2\n")
    with pytest.raises(ValueError, match=r"invalid system file .*typo.yaml: unknown key rps.k_vv "
                                         r"\(known in RpsParams: k_v, eta"):
        load_system_config(path)


def test_malformed_yaml_is_reported(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("tactile: [1\n")
    with pytest.raises(ValueError, match="invalid system file .*broken.yaml"):
        load_system_config(path)


def test_wrong_type_and_out_of_range_values(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("omni_base:\n  max_linear_speed: fast\n")
    with pytest.raises(ValueError, match="invalid system file"):
        load_system_config(path)
    path.write_text("world:\n  plant:\n    time_step: 0.0\n")
    with pytest.raises(ValueError, match=r"plant.time_step must be in \(0, 0.05\]"):
        load_system_config(path)


def test_unknown_system_name():
    with pytest.raises(ValueError, match="unknown system 'lidarr': expected one of"):
        load_system_config("lidarr")


@pytest.mark.parametrize("target", [[float("nan"), 1.0], [1.0, float("inf")], [1.0, 2.0, 3.0]])
def test_bad_target(target):
    with pytest.raises(ValueError, match=r"target must be two finite numbers"):
        build_system(SystemConfig(), target)


def test_diagram_wiring():
    system = build_system(SystemConfig(), [2.0, 2.0])
    names = {s.get_name() for s in system.diagram.GetSystems()}
    assert {"tactile_skin", "rps", "omni_base", "target", "base_pose", "object_pose"} <= names
    context = system.diagram.CreateDefaultContext()
    controller = system.controller
    target = controller.get_target_input_port().Eval(controller.GetMyContextFromRoot(context))
    assert list(target) == [2.0, 2.0]


def test_the_station_exports_its_ports_by_name():
    """The skin-driven station exports the truth, the poses and the controller's outputs; no
    CPM or sensor ports. Before anything moves, the base is at the origin and the object (the
    box, 0.01 m ahead of the bumper face at x = 0.30 m) straight ahead, unrotated."""
    system = build_system(SystemConfig(), [2.0, 2.0])
    assert system.output_port_names() == [
        "true_contact", "base_pose", "object_pose", "twist", "rps_mode", "contact_distance",
        "taxels", "normal_force", "force_profile", "contact_centre"]
    diagram = system.diagram
    context = diagram.CreateDefaultContext()
    assert list(diagram.GetOutputPort("base_pose").Eval(context)) == [0.0, 0.0, 0.0]
    x, y, yaw = diagram.GetOutputPort("object_pose").Eval(context)
    assert x > 0.31 and y == pytest.approx(0.0) and yaw == pytest.approx(0.0)
    assert list(diagram.GetOutputPort("true_contact").Eval(context)) == [0.0, 0.0]
    assert np.isnan(diagram.GetOutputPort("contact_distance").Eval(context)[0])
    assert diagram.GetOutputPort("taxels").size() == 12


def test_the_object_pose_port_follows_a_yawed_placement():
    config = SystemConfig()
    config.world.placement.yaw_deg = 30.0
    config.world.placement.lateral = 0.2
    diagram = build_system(config, [2.0, 2.0]).diagram
    x, y, yaw = diagram.GetOutputPort("object_pose").Eval(diagram.CreateDefaultContext())
    assert y == pytest.approx(0.2) and yaw == pytest.approx(math.radians(30.0))


def test_a_recording_station_exports_the_sensor_ports():
    config = SystemConfig(record_sensors=True)
    names = build_system(config, [2.0, 2.0]).output_port_names()
    assert {"lidar_descriptor", "lidar_cloud", "rgbd_descriptor", "rgbd_depth_image"} <= set(names)
    assert "estimated_contact" not in names


def test_simulator_settings_are_loaded_and_checked(tmp_path):
    path = tmp_path / "sim.yaml"
    path.write_text("simulator: {integration_scheme: runge_kutta2, max_step_size: 0.05}\n")
    config = load_system_config(path)
    assert (config.simulator.integration_scheme, config.simulator.max_step_size) == \
        ("runge_kutta2", 0.05)
    assert config.simulator.target_realtime_rate == 0.0
    path.write_text("simulator: {integration_scheme: magic}\n")
    with pytest.raises(ValueError, match=r"simulator.integration_scheme must be one of \("):
        load_system_config(path)
    path.write_text("simulator: {max_step: 0.05}\n")
    with pytest.raises(ValueError, match=r"unknown key simulator.max_step \(known in "
                                         r"SimulatorConfig: integration_scheme"):
        load_system_config(path)


def test_overrides_are_layered_by_the_loader():
    """Overrides become one mapping layered over the config by yaml_load_typed: a list field
    takes a list, an Optional field takes null or a number, an integer in a float field becomes
    a float, later pairs win, and the given config is not changed."""
    config = load_system_config("lidar")
    changed = apply_overrides(config, [("sensors.lidar.mount.xyz", [0.0, 0.0, 0.1]),
                                       ("sensors.lidar.vertical_pitch_deg", 1),
                                       ("trial.max_time", 10), ("trial.max_time", 20)])
    assert changed.sensors.lidar.mount.xyz == [0.0, 0.0, 0.1]
    assert changed.sensors.lidar.vertical_pitch_deg == 1.0
    assert changed.trial.max_time == 20.0 and isinstance(changed.trial.max_time, float)
    assert changed.contact_source == "lidar" and config.trial.max_time == 300.0
    assert config.sensors.lidar.mount.xyz == [0.0, 0.0, 0.0]
    assert canonical_override("sensors.lidar.mount.xyz", [1, 2, 3]) == \
        ("sensors.lidar.mount.xyz", (1, 2, 3))
    assert canonical_override("sensors.lidar.vertical_pitch_deg", None)[1] is None
    with pytest.raises(ValueError, match=r"override sensors.lidar.mount.xyz=5: expected a list"):
        canonical_override("sensors.lidar.mount.xyz", 5)
    with pytest.raises(ValueError, match=r"override simulator.accuracy=nan: expected a finite"):
        canonical_override("simulator.accuracy", math.nan)


def test_one_key_checker_names_every_problem():
    data = {"trial": {"max_tme": 3, "max_time": "long"}, "world": 5, "rps": {"k_v": 1}}
    normal, problems = check_keys(data)
    assert [(p.key, p.kind) for p in problems] == [
        ("trial.max_tme", "unknown"), ("trial.max_time", "type"), ("world", "section")]
    assert problems[0].schema == "TrialLimits" and "max_time" in problems[0].expected
    assert normal["rps"]["k_v"] == 1.0 and isinstance(normal["rps"]["k_v"], float)
