"""docs/results/end_x_study.py: the trial-held-out network fit, on data of known form."""

import numpy as np
import pytest

import pydrake  # noqa: F401  (before torch)

from script_helpers import load_script


@pytest.fixture(scope="module")
def study():
    return load_script("docs/results/end_x_study.py")


def test_a_feature_that_determines_l_is_learned_one_that_does_not_is_not(study):
    rng = np.random.default_rng(0)
    n = 4000
    X = rng.uniform(0.0, 0.06, (n, 12))
    y = (X[:, 3] - 0.03) * 10.0                     # l in [-0.3, 0.3] m from column 3 alone
    group = np.repeat(np.arange(8), n // 8)         # 8 trials, 2 per held-out fold
    informative = study.cross_validated_errors(X, y, group, epochs=15)
    noise = study.cross_validated_errors(rng.uniform(0.0, 0.06, (n, 12)), y, group, epochs=15)
    assert informative.shape == noise.shape == (n,)
    # y's own RMS is 0.17 m: the informative features bring it under 3 cm, noise does not.
    assert np.sqrt(np.mean(informative ** 2)) < 0.03
    assert np.sqrt(np.mean(noise ** 2)) > 0.15


def _store(folder, with_ends):
    from drake_push.experiments.spec import TrialSpec
    from drake_push.experiments.store import TrialStore
    from drake_push.experiments.summary import TrialResult, TrialSummary

    summary = TrialSummary(system="lidar_geometric", object="box", friction=[0.3, 0.35],
                           target=[1.0, 0.0], success=True, end_reason="stopped",
                           min_distance=0.04, min_distance_time=2.0, mean_abs_l=0.05,
                           swept_angle_norm=0.01, sim_time=3.0, wall_time=1.0,
                           real_time_factor=3.0)
    # Four samples, the first without contact; the ends 5, 10, 40 and 100 mm out.
    series = {"time": 0.1 * np.arange(4),
              "contact": np.array([[0, 0.0], [1, 0.1], [2, -0.05], [1, 0.2]]),
              "lidar_descriptor": np.full((4, 12), 0.02)}
    if with_ends:
        series["lidar_end_x"] = 0.30 + np.repeat([[0.005], [0.010], [0.040], [0.100]], 12, 1)
    TrialStore(folder).add(TrialSpec("lidar_geometric", "box", "mu1", (1.0, 0.0)),
                           TrialResult(summary=summary, series=series))
    return folder


def test_frames_are_the_contact_samples_with_gaps_clipped_at_6_cm(study, tmp_path):
    norms, gaps, l, group = study.frames(_store(tmp_path, with_ends=True))
    assert l.tolist() == [0.1, -0.05, 0.2]
    assert gaps[:, 0].tolist() == pytest.approx([0.010, 0.040, 0.060])
    assert norms.shape == (3, 12) and group.tolist() == [0, 0, 0]


def test_a_folder_recorded_without_the_ends_is_refused(study, tmp_path):
    with pytest.raises(SystemExit, match="has no lidar_end_x series"):
        study.frames(_store(tmp_path, with_ends=False))
