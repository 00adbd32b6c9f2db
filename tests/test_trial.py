import math
import warnings

import numpy as np
import pytest
import tqdm

from drake_push.control.rps import RpsMode, contact_points_world
from drake_push.experiments.metrics import mean_abs_l, swept_angle_normalised
from drake_push.experiments.trial import TrialEnding, configure, run_trial
from drake_push.station.config import SystemConfig, load_system_config
from drake_push.station.poses import yaw_from_quaternion


def test_contact_points_world_by_hand():
    # Base at (1, 0) facing +y: the contact [0.30, l=0.1] in R is at (1 - 0.1, 0.30) in W.
    points = contact_points_world([[1.0, 0.0, math.pi / 2], [0.0, 0.0, 0.0]], [0.1, -0.2], 0.30)
    np.testing.assert_allclose(points, [[0.9, 0.30], [0.30, -0.2]], atol=1e-15)


def test_swept_angle_by_hand():
    time = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    theta = np.array([0.0, 0.2, 0.1, 0.3, 5.0])
    # Up to t = 3: |0.2| + |-0.1| + |0.2| = 0.5 rad over 3 s.
    assert swept_angle_normalised(time, theta, 3.0) == pytest.approx(0.5 / 3.0)
    # Crossing ±π counts the short way round.
    assert swept_angle_normalised(np.array([0.0, 1.0]), np.array([3.1, -3.1]), 1.0) \
        == pytest.approx(2 * math.pi - 6.2)


def test_mean_abs_l_and_yaw():
    assert mean_abs_l([[0, 0.9], [1, -0.1], [2, 0.3]]) == pytest.approx(0.2)
    assert math.isnan(mean_abs_l([[0, 0.0]]))
    half = math.pi / 8
    assert yaw_from_quaternion([math.cos(half), 0, 0, math.sin(half)])[0] \
        == pytest.approx(math.pi / 4)


def test_short_trial_succeeds():
    """The box pushed to a target 1.5 m ahead: a success with a consistent time series."""
    config = configure(load_system_config("tactile"), "box", "mu1")
    config.trial.max_time = 60.0
    result = run_trial(config, [1.5, 0.2])
    summary, series = result.summary, result.series
    assert summary.success and summary.end_reason == "success"
    assert summary.min_distance < 0.05
    assert np.nanmin(series["contact_distance"]) == summary.min_distance
    assert np.isnan(series["contact_distance"][0])  # no contact at the start
    assert 20.0 < summary.sim_time < 60.0
    n = len(series["time"])
    np.testing.assert_allclose(np.diff(series["time"]), 0.1, atol=1e-9)
    for key, width in (("base_pose", 3), ("object_pose", 3), ("contact", 2), ("taxels", 12),
                       ("twist", 3)):
        assert series[key].shape == (n, width), key
    assert series["rps_mode"][0] == RpsMode.APPROACH
    assert RpsMode.NORMAL in series["rps_mode"]
    # The base never exceeds its limits and the object ends ahead of the base, near the target.
    assert np.hypot(series["twist"][:, 0], series["twist"][:, 1]).max() <= 0.05 + 1e-12
    assert np.abs(series["twist"][:, 2]).max() <= 0.15 + 1e-12
    assert np.linalg.norm(series["object_pose"][-1, :2] - [1.5, 0.2]) < 0.35
    assert summary.real_time_factor > 1.0


def test_trial_that_cannot_reach_contact_times_out(capsys, monkeypatch):
    # Pushing to a target behind the start with 5 s: the robot is still approaching.
    config = SystemConfig()
    config.world.placement.gap = 0.2
    config.trial.max_time = 5.0
    bars = []

    class Bar(tqdm.tqdm):  # shows every update, so any count past the total would warn
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **{**kwargs, "mininterval": 0, "miniters": 1})
            self.counts = []
            bars.append(self)

        def update(self, n=1):
            super().update(n)
            self.counts.append(self.n)

    monkeypatch.setattr(tqdm, "tqdm", Bar)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # e.g. TqdmWarning "clamping frac to range [0, 1]"
        summary = run_trial(config, [-2.0, 0.0], progress=True).summary
    (bar,) = bars
    assert bar.total == 5.0 and max(bar.counts) <= bar.total
    assert bar.counts[-1] == pytest.approx(5.0) and "sim s" in capsys.readouterr().err
    assert summary.end_reason == "timeout" and not summary.success
    assert math.isnan(summary.min_distance)
    assert summary.sim_time == pytest.approx(5.0)


def test_recording_trial_pairs_descriptors_with_the_contact():
    """The data-collection set-up: the skin drives while both sensors record. Pushing the 0.40 m
    box straight ahead, both descriptors read the box face at the bumper in the columns it
    covers (2..9) and an empty column (0.31 m) at the bumper's ends."""
    config = configure(load_system_config("tactile_record"), "box", "mu1")
    config.trial.max_time = 3.0
    config.record_clouds = True
    series = run_trial(config, [3.0, 0.0]).series
    n = len(series["time"])
    in_contact = series["contact"][:, 0] > 0
    assert in_contact[-5:].all()
    for key in ("lidar_descriptor", "rgbd_descriptor"):
        descriptor = series[key]
        assert descriptor.shape == (n, 12)
        np.testing.assert_allclose(descriptor[0], 0.31)  # nothing sensed before the first frame
        last = descriptor[-1]
        assert np.all(last[2:10] < 0.03), (key, last)
        assert np.all(last[[0, 11]] > 0.30), (key, last)
    counts = series["lidar_cloud_counts"]
    assert counts.shape == (n,) and counts.sum() == len(series["lidar_cloud_points"])
    assert counts[-1] > 1000


def test_contact_lost_is_cumulated_after_the_first_contact():
    """0.1 s records, max_contact_lost 0.25 s: no time counts before the first contact; two
    losses of 0.2 s each (re-established in between) cumulate to 0.4 s > 0.25 s and end the
    trial at the 4th lost sample, not at the 3rd (0.3 s would already exceed; 0.2 + 0.1 = 0.3)."""
    config = SystemConfig()
    config.trial.max_contact_lost = 0.25
    ending = TrialEnding(config, judge_success=True)
    none, point = [0.0, 0.0], [1.0, 0.05]
    samples = [none, none, point, none, none, point, none]
    reasons = [ending.check(contact, math.nan, 1) for contact in samples]
    assert reasons == [None] * 6 + ["contact_lost"]
    assert ending.lost == pytest.approx(0.3)


def test_success_is_judged_only_where_the_skin_drives_and_stop_ends_a_trial():
    config = SystemConfig()
    skin, cpm = TrialEnding(config, True), TrialEnding(config, False)
    assert skin.check([1.0, 0.0], 0.04, 1) == "success"
    assert cpm.check([1.0, 0.0], 0.04, 1) is None
    assert cpm.check([1.0, 0.0], 0.04, int(RpsMode.STOP)) == "stopped"


def test_observers_see_every_record_instant_after_its_sample():
    """An observer is called at each record instant t with the system and the root context;
    the station's ports it reads then hold the values the series recorded at t."""
    config = SystemConfig()
    config.world.placement.gap = 0.2  # no contact within the 2 s
    config.trial.max_time = 2.0
    seen = []

    def observer(t, system, root):
        diagram = system.diagram
        pose = diagram.GetOutputPort("base_pose").Eval(diagram.GetMyContextFromRoot(root))
        seen.append((t, root.get_time(), pose.copy()))

    series = run_trial(config, [2.0, 0.0], observers=[observer]).series
    assert [t for t, _, _ in seen] == list(series["time"])
    assert all(t == now for t, now, _ in seen)
    np.testing.assert_array_equal([pose for _, _, pose in seen], series["base_pose"])
    # 2 s approaching at 0.01 m/s (from the first twist at 0.01 s): about 2 cm forward.
    assert 0.015 < series["base_pose"][-1, 0] < 0.025
