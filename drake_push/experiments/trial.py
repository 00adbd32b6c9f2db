"""One trial: one system pushing one object with one friction set to one target.

A trial ends on the first of: success (the true contact point within `success_distance` of the
target; only where the skin drives), the controller stopping (it believes it has arrived),
`max_time` of simulated time, or
`max_contact_lost` seconds *cumulated* without contact after the first contact (a momentary loss
that is re-established does not reset the count; the paper's rule reads either way and the
cumulative one is the stricter).

Where a CPM drives, the trial goes on past the true contact point reaching the target, until the
controller stops, so that success can be judged both ways: `success` is the true contact point
having come within `success_distance` of the target, `success_estimated` the controller having
stopped there by its own (estimated) contact point, which is the paper's verdict. Where the skin
drives the two are the same.
"""

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_push.control.rps import RpsMode
from drake_push.experiments.metrics import (
    estimate_metrics,
    mean_abs_l,
    swept_angle_normalised,
    yaw_from_quaternion,
)
from drake_push.experiments.system import SystemConfig, build_system
from drake_push.sensing.tactile import ContactType

END_REASONS = ("success", "stopped", "timeout", "contact_lost", "error")


@dataclass
class TrialSummary:
    """What a trial achieved. Distances in m, times in s, angles in rad."""

    system: str
    object: str
    friction: list[float]
    target: list[float]
    success: bool
    """The true contact point came within success_distance of the target."""
    end_reason: str
    min_distance: float
    min_distance_time: float
    mean_abs_l: float
    swept_angle_norm: float
    sim_time: float
    wall_time: float
    real_time_factor: float
    error: str = ""
    l_rmse: float = float("nan")
    """RMSE (m) of the estimated l against the true l over the samples where both see contact
    (CPM systems; NaN for the skin)."""
    presence_accuracy: float = float("nan")
    """Fraction of samples where the estimate and the truth agree on contact vs no contact."""
    type_accuracy: float = float("nan")
    """Fraction of samples where the estimated contact type equals the true one."""
    success_estimated: bool | None = None
    """The paper's verdict: the contact point the controller uses came within success_distance
    of the target (it stopped there). Equals `success` where the skin drives; None in records
    written before this field existed."""
    min_estimated_distance: float = float("nan")
    """Smallest distance (m) of the contact point the controller uses to the target (equals
    min_distance where the skin drives)."""

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), allow_nan=True)

    def one_line(self) -> str:
        verdict = "SUCCESS" if self.success else f"FAIL ({self.end_reason})"
        if self.success_estimated is not None and self.success_estimated != self.success:
            verdict += (" (by its estimated contact: " +
                        ("success)" if self.success_estimated else "fail)"))
        return (f"{self.system} | {self.object} | friction {self.friction} | target "
                f"{self.target}: {verdict}, min distance {self.min_distance:.3f} m at "
                f"{self.min_distance_time:.1f} s, mean |l| {self.mean_abs_l:.3f} m, "
                f"dTheta_norm {self.swept_angle_norm:.4f} rad/s, {self.sim_time:.1f} s simulated "
                f"in {self.wall_time:.1f} s ({self.real_time_factor:.1f}x real time)")


def paper_success(summary: TrialSummary) -> bool:
    """The paper's verdict: `success_estimated`, or `success` in records without it; False for
    error trials."""
    if summary.end_reason == "error":
        return False
    verdict = summary.success if summary.success_estimated is None else summary.success_estimated
    return bool(verdict)


@dataclass
class TrialResult:
    """The summary plus the time series sampled every `record_period` seconds.

    series keys: time (N,) s; base_pose (N, 3) world [x, y, θ]; object_pose (N, 3) world
    [x, y, yaw]; contact (N, 2) true [type, l] from the tactile skin; taxels (N, T) taxel normal
    forces (N); normal_force (N,) N; twist (N, 3) commanded base-frame twist after the limits;
    rps_mode (N,) RpsMode; contact_distance (N,) true contact point to target (m, NaN without
    contact) as evaluated at the latest controller update — the very data the controller saw.
    With a CPM driving: estimated_contact (N, 2) its [type, l] and contact_probabilities (N, 3).
    With visual sensors: lidar_descriptor and/or rgbd_descriptor (N, S) proximity norms (m); with
    `record_clouds` too: lidar_cloud_points (P, 3) base-frame points of all samples stacked and
    lidar_cloud_counts (N,) points per sample.
    """

    summary: TrialSummary
    series: dict[str, np.ndarray] = field(default_factory=dict)


def configure(config: SystemConfig, object_name: str | None = None,
              friction=None, placement=None) -> SystemConfig:
    """A copy of `config` with the trial's object, friction set and placement."""
    from drake_push.sim.world import friction_pair

    world = config.world
    if object_name is not None:
        world = dataclasses.replace(world, object=str(object_name))
    if friction is not None:
        world = dataclasses.replace(world, friction=friction_pair(friction))
    if placement is not None:
        world = dataclasses.replace(world, placement=placement)
    return dataclasses.replace(config, world=world)


def run_trial(config: SystemConfig, target, system_name: str = "", meshcat=None,
              progress: bool = False) -> TrialResult:
    """Simulates one trial of `config` towards `target` [x, y] (m) and returns its result."""
    system = build_system(config, target, meshcat=meshcat)
    plant = system.world.plant
    limits = config.trial
    target = np.asarray(target, dtype=float)
    simulator = Simulator(system.diagram)
    root = simulator.get_mutable_context()
    plant_context = plant.GetMyContextFromRoot(root)
    skin_context = system.skin.GetMyContextFromRoot(root)
    controller_context = system.controller.GetMyContextFromRoot(root)
    base_context = system.omni_base.GetMyContextFromRoot(root)
    monitor_context = system.monitor.GetMyContextFromRoot(root)

    names = ("time", "base_pose", "object_pose", "contact", "taxels", "normal_force", "twist",
             "rps_mode", "contact_distance")
    sensors = system.sensors
    extra_ports = {}
    if sensors is not None:
        extra_ports.update(lidar_descriptor=sensors.lidar_descriptor,
                           rgbd_descriptor=sensors.rgbd_descriptor)
    if system.cpm is not None:
        extra_ports.update(estimated_contact=system.cpm.contact_output,
                           contact_probabilities=system.cpm.contact_probabilities_output)
    extra_ports = {name: (port, port.get_system().GetMyContextFromRoot(root))
                   for name, port in extra_ports.items() if port is not None}
    names += tuple(extra_ports)
    clouds = [] if sensors is not None and config.record_clouds and sensors.lidar_cloud else None
    rows = {name: [] for name in names}

    def record(t):
        q_object = plant.GetPositions(plant_context, system.world.object)
        rows["time"].append(t)
        rows["base_pose"].append(plant.GetPositions(plant_context, system.world.base).copy())
        rows["object_pose"].append([q_object[4], q_object[5],
                                    yaw_from_quaternion(q_object[:4])[0]])
        rows["contact"].append(system.skin.contact_output_port.Eval(skin_context).copy())
        rows["taxels"].append(system.skin.taxels_output_port.Eval(skin_context).copy())
        rows["normal_force"].append(system.skin.normal_force_output_port.Eval(skin_context)[0])
        rows["twist"].append(system.omni_base.limited_twist_output_port.Eval(base_context).copy())
        rows["rps_mode"].append(int(system.controller.mode_output.Eval(controller_context)[0]))
        rows["contact_distance"].append(
            system.monitor.distance_output_port.Eval(monitor_context)[0])
        for name, (port, context) in extra_ports.items():
            rows[name].append(port.Eval(context).copy())
        if clouds is not None:
            lidar_context = sensors.lidar.GetMyContextFromRoot(root)
            clouds.append(sensors.lidar_cloud.Eval(lidar_context).xyzs().T.copy())

    if meshcat is not None:
        meshcat.StartRecording(frames_per_second=10.0, set_visualizations_while_recording=False)
    steps = int(math.ceil(limits.max_time / limits.record_period - 1e-9))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(limits.max_time), unit="sim s", desc="simulating", leave=False,
                   bar_format="{desc}: {n:.0f}/{total} sim s |{bar}| {elapsed}<{remaining}")
    end_reason, error, had_contact, lost = "timeout", "", False, 0.0
    wall_start = time.perf_counter()
    try:
        simulator.Initialize()
        for k in range(steps + 1):
            t = k * limits.record_period
            if k > 0:
                simulator.AdvanceTo(t)
            record(t)
            contact = rows["contact"][-1]
            touching = contact[0] > ContactType.NONE
            had_contact |= touching
            if had_contact and not touching and k > 0:
                lost += limits.record_period
            if rows["contact_distance"][-1] < limits.success_distance \
                    and system.cpm is None:
                end_reason = "success"
                break
            if rows["rps_mode"][-1] == RpsMode.STOP:
                end_reason = "stopped"
                break
            if lost > limits.max_contact_lost:
                end_reason = "contact_lost"
                break
            if bar is not None:
                bar.update(limits.record_period)
    except RuntimeError as exception:
        end_reason, error = "error", str(exception).splitlines()[0]
    finally:
        if bar is not None:
            bar.close()
    wall_time = time.perf_counter() - wall_start
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()

    series = {name: np.asarray(values, dtype=float) for name, values in rows.items()}
    series["rps_mode"] = series["rps_mode"].astype(int)
    if clouds is not None:
        series["lidar_cloud_points"] = (np.concatenate(clouds) if clouds
                                        else np.zeros((0, 3), np.float32))
        series["lidar_cloud_counts"] = np.array([len(c) for c in clouds], dtype=int)
    summary = summarize(series, config, target, system_name, end_reason, error, wall_time)
    return TrialResult(summary=summary, series=series)


def estimated_contact_distance(series, target, params) -> np.ndarray:
    """(N,) distance (m) of the CPM's estimated contact point to `target` at each record, NaN
    where the estimate says no contact; the twin of series["contact_distance"]."""
    from drake_push.control.rps import contact_point_error

    estimated = series["estimated_contact"]
    return np.array([np.linalg.norm(contact_point_error(pose, l, target, params))
                     if kind > 0 else np.nan
                     for pose, (kind, l) in zip(series["base_pose"], estimated)])


def summarize(series, config: SystemConfig, target, system_name, end_reason, error,
              wall_time) -> TrialSummary:
    """The TrialSummary of a recorded time series."""
    distance = series["contact_distance"]
    if np.all(np.isnan(distance)):
        min_distance, t_min = float("nan"), float("nan")
        swept = 0.0
    else:
        index = int(np.nanargmin(distance))
        min_distance, t_min = float(distance[index]), float(series["time"][index])
        swept = swept_angle_normalised(series["time"], series["base_pose"][:, 2], t_min)
    sim_time = float(series["time"][-1]) if len(series["time"]) else 0.0
    estimate, success = {}, end_reason == "success"
    success_estimated, min_estimated = success, min_distance
    if "estimated_contact" in series:
        estimate = estimate_metrics(series["contact"], series["estimated_contact"])
        success = bool(np.nanmin(distance, initial=np.inf) < config.trial.success_distance)
        success_estimated = end_reason == "stopped"
        estimated = estimated_contact_distance(series, target, config.rps)
        min_estimated = float(np.nanmin(estimated)) if not np.all(np.isnan(estimated)) \
            else float("nan")
    friction = config.world.friction
    return TrialSummary(
        system=system_name or config.contact_source, object=config.world.object,
        friction=[friction.object_ground, friction.object_robot],
        target=[float(v) for v in target], success=success,
        success_estimated=success_estimated, min_estimated_distance=min_estimated,
        end_reason=end_reason, min_distance=min_distance, min_distance_time=t_min,
        mean_abs_l=mean_abs_l(series["contact"]), swept_angle_norm=swept, sim_time=sim_time,
        wall_time=wall_time, real_time_factor=sim_time / wall_time if wall_time > 0 else 0.0,
        error=error, **estimate)
