"""One trial: one system pushing one object with one friction set to one target.

A trial ends on the first of: success (the true contact point within `success_distance` of the
target; only where the skin drives), the controller stopping (it believes it has arrived),
`max_time` of simulated time, or
`max_contact_lost` seconds *cumulated* without contact after the first contact (a momentary loss
that is re-established does not reset the count; the paper's rule reads either way and the
cumulative one is the stricter; `drake_push.experiments.summary.contact_lost_step`).

Where a CPM drives, the trial goes on past the true contact point reaching the target, until the
controller stops, so that success can be judged both ways: `success` is the true contact point
having come within `success_distance` of the target, `success_estimated` the controller having
stopped there by its own (estimated) contact point, which is the paper's verdict. Where the skin
drives the two are the same.

The Drake way: the station (`build_system`) is one subsystem of the trial's Diagram, each series
a `VectorLogSink` (`LogVectorOutput`) on one of its exported ports at `record_period`, the end
rules a `Simulator.set_monitor` that reads the exported ports at each record instant, and the
simulator set up by `ApplySimulatorConfig(config.simulator)`. The loggers publish at
k · record_period, at the end of the step that reaches that instant and before the discrete
updates due at it, which is what `AdvanceTo(k · record_period)` followed by a read gave.
"""

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, TriggerType
from pydrake.systems.primitives import LogVectorOutput

from drake_push.control.rps import RpsMode
from drake_push.experiments.summary import TrialResult, contact_lost_step, summarize
from drake_push.sensing.tactile import ContactType
from drake_push.sim.world import friction_pair
from drake_push.station.builder import PushingSystem, build_system
from drake_push.station.config import SystemConfig

SERIES_PORTS = {"base_pose": "base_pose", "object_pose": "object_pose",
                "contact": "true_contact", "contact_centre": "contact_centre", "taxels": "taxels",
                "normal_force": "normal_force",
                "twist": "twist", "rps_mode": "rps_mode", "contact_distance": "contact_distance",
                "lidar_descriptor": "lidar_descriptor", "rgbd_descriptor": "rgbd_descriptor",
                "lidar_end_x": "lidar_end_x", "rgbd_end_x": "rgbd_end_x",
                "estimated_contact": "estimated_contact",
                "contact_probabilities": "contact_probabilities",
                "contact_sigma": "contact_sigma",
                "learned_contact": "learned_contact", "learned_used": "learned_used"}
"""Series key -> exported port of the station, in the series' order; a port the station does
not export (a sensor it does not carry, a CPM where the skin drives) gives no series."""
SCALAR_SERIES = ("normal_force", "contact_distance", "rps_mode", "contact_sigma",
                 "contact_centre", "learned_used")
"""Series recorded from one-element ports, kept as (N,) arrays."""

Observer = Callable[[float, PushingSystem, object], None]
"""`observer(t, system, root_context)`, called at every record instant t after the series
sample at t (e.g. to write the LiDAR cloud or the depth image of that instant to disk)."""


def configure(config: SystemConfig, object_name: str | None = None,
              friction=None, placement=None) -> SystemConfig:
    """A copy of `config` with the trial's object, friction set and placement."""
    world = config.world
    if object_name is not None:
        world = dataclasses.replace(world, object=str(object_name))
    if friction is not None:
        world = dataclasses.replace(world, friction=friction_pair(friction))
    if placement is not None:
        world = dataclasses.replace(world, placement=placement)
    return dataclasses.replace(config, world=world)


class TrialEnding:
    """The end rules, applied at each record instant to the station's exported ports; `reason`
    is the end reason so far ("timeout" until a rule fires)."""

    def __init__(self, config: SystemConfig, judge_success: bool):
        self.limits = config.trial
        self.judge_success = judge_success
        self.had_contact, self.lost = False, 0.0
        self.reason = "timeout"

    def check(self, contact, distance: float, mode: int) -> str | None:
        """The end reason after this sample, or None to go on."""
        self.had_contact, self.lost = contact_lost_step(
            self.had_contact, self.lost, contact[0] > ContactType.NONE, self.limits.record_period)
        if self.judge_success and distance < self.limits.success_distance:
            return "success"
        if mode == RpsMode.STOP:
            return "stopped"
        if self.lost > self.limits.max_contact_lost:
            return "contact_lost"
        return None


def _trial_diagram(system: PushingSystem, period: float):
    """The trial's Diagram: the station and one periodic logger per recorded vector port."""
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", system.diagram)
    loggers = {}
    for key, port_name in SERIES_PORTS.items():
        if station.HasOutputPort(port_name):
            loggers[key] = LogVectorOutput(station.GetOutputPort(port_name), builder,
                                           {TriggerType.kPeriodic}, period)
            loggers[key].set_name(f"log_{key}")
    return builder.Build(), station, loggers


def _progress_bar(limits, progress: bool):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=float(limits.max_time), unit="sim s", desc="simulating", leave=False,
                bar_format="{desc}: {n:.0f}/{total:.0f} sim s |{bar}| {elapsed}<{remaining}")


def _series(loggers, root, clouds) -> dict[str, np.ndarray]:
    logs = {key: logger.FindLog(root) for key, logger in loggers.items()}
    series = {"time": np.asarray(logs["base_pose"].sample_times(), dtype=float)}
    for key, log in logs.items():
        data = np.asarray(log.data(), dtype=float).T
        series[key] = data[:, 0] if key in SCALAR_SERIES else data
    series["rps_mode"] = series["rps_mode"].astype(int)
    if clouds is not None:
        series["lidar_cloud_points"] = (np.concatenate(clouds) if clouds
                                        else np.zeros((0, 3), np.float32))
        series["lidar_cloud_counts"] = np.array([len(c) for c in clouds], dtype=int)
    return series


def run_trial(config: SystemConfig, target, system_name: str = "", meshcat=None,
              progress: bool = False, observers: Sequence[Observer] = ()) -> TrialResult:
    """Simulates one trial of `config` towards `target` [x, y] (m) and returns its result.

    `observers` are called at every record instant, after its series sample (see `Observer`).
    """
    system = build_system(config, target, meshcat=meshcat)
    limits = config.trial
    target = np.asarray(target, dtype=float)
    diagram, station, loggers = _trial_diagram(system, limits.record_period)
    simulator = Simulator(diagram)
    ApplySimulatorConfig(config.simulator, simulator)
    root = simulator.get_mutable_context()
    ports = {name: station.GetOutputPort(name)
             for name in ("true_contact", "contact_distance", "rps_mode")}
    cloud_port = station.GetOutputPort("lidar_cloud") \
        if config.record_clouds and station.HasOutputPort("lidar_cloud") else None
    clouds = [] if cloud_port is not None else None
    ending = TrialEnding(config, judge_success=system.cpm is None)
    log = loggers["base_pose"]
    recorded = [0]
    bar = _progress_bar(limits, progress)
    # The monitor runs after every plant step (10 per record period by default): before half
    # way to the next record instant no sample can be new, so it returns on the time alone.
    half_period = 0.5 * limits.record_period
    did_nothing = EventStatus.DidNothing()

    def monitor(root_context):
        t = root_context.get_time()
        if t < recorded[0] * limits.record_period - half_period:
            return did_nothing
        count = log.FindLog(root_context).num_samples()
        if count == recorded[0]:
            return did_nothing
        recorded[0] = count
        context = station.GetMyContextFromRoot(root_context)
        if clouds is not None:
            clouds.append(cloud_port.Eval(context).xyzs().T.copy())
        for observer in observers:
            observer(t, system, root_context)
        reason = ending.check(ports["true_contact"].Eval(context),
                              ports["contact_distance"].Eval(context)[0],
                              int(ports["rps_mode"].Eval(context)[0]))
        if reason is not None:
            ending.reason = reason
            return EventStatus.ReachedTermination(diagram, reason)
        if bar is not None:  # the simulated time so far, never past the bar's total
            bar.update(max(0.0, min(t, bar.total) - bar.n))
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    if meshcat is not None:
        meshcat.StartRecording(frames_per_second=10.0, set_visualizations_while_recording=False)
    steps = int(math.ceil(limits.max_time / limits.record_period - 1e-9))
    error = ""
    wall_start = time.perf_counter()
    try:
        simulator.Initialize()
        if ending.reason == "timeout":
            simulator.AdvanceTo(steps * limits.record_period)
    except RuntimeError as exception:
        ending.reason, error = "error", str(exception).splitlines()[0]
    finally:
        if bar is not None:
            bar.close()
    wall_time = time.perf_counter() - wall_start
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()

    series = _series(loggers, root, clouds)
    summary = summarize(series, config, target, system_name, ending.reason, error, wall_time)
    return TrialResult(summary=summary, series=series)
