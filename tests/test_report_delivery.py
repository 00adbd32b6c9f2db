"""The report's Delivery table (both verdicts, true min-distance percentiles, push time and its
paired ratio against the contact sensor) and the in-loop σ_l calibration, on small fabricated
campaign folders with hand-computed figures; no simulation."""

import json
import math

import numpy as np
import pytest

from drake_push.experiments.spec import TrialSpec
from drake_push.experiments.store import TrialStore
from drake_push.experiments.summary import TrialResult, TrialSummary
from drake_push.report.delivery import (
    delivered_where_reference_did,
    delivery_rows,
    push_time_ratio,
)
from drake_push.report.loading import EvalTrial, load_evaluations
from drake_push.report.markdown import write_report
from drake_push.report.uncertainty import (
    calibration_rows,
    has_sigma,
    in_loop_reports,
    trial_samples,
)

NAN = float("nan")
T = [(1.0, 0.5), (1.5, -0.5), (2.0, 0.0), (2.5, 0.5), (3.0, -1.0), (3.5, 1.0)]
"""Targets T1..T6 (any: the campaign comes from evaluation.json)."""


def series(samples=(), n_before=2):
    """A push of `n_before` untouched samples, then `samples`: (true type, l, estimated type,
    l̂, σ) each (m); without samples, 4 samples in which only the skin sees contact."""
    rows = [(0, 0.0, 0, 0.0, NAN)] * n_before + (list(samples) or [(1, 0.1, 0, 0.0, NAN)] * 4)
    kind, l, est_kind, l_hat, sigma = (np.array(c, dtype=float) for c in zip(*rows))
    n = len(rows)
    frac = np.linspace(0.0, 1.0, n)
    pose = np.column_stack([frac, 0.5 * frac, np.zeros(n)])
    distance = np.where(kind > 0, np.linspace(2.0, 0.05, n), NAN)
    return {"time": 0.1 * np.arange(n), "base_pose": pose, "object_pose": pose + [0.5, 0, 0],
            "contact": np.column_stack([kind, l]), "contact_distance": distance,
            "estimated_contact": np.column_stack([est_kind, l_hat]), "contact_sigma": sigma}


def trial(system, target, sim_time, min_d, *, paper=True, true=True, end="stopped",
          obj="box", seed=0, samples=(), skin=False):
    """(spec, TrialResult) of a finished trial on `obj`, μ1."""
    spec = TrialSpec(system, obj, "mu1", tuple(target), seed, ())
    summary = TrialSummary(
        system=system, object=obj, friction=[0.3, 0.35], target=list(target), success=true,
        end_reason=end, min_distance=min_d, min_distance_time=1.0, mean_abs_l=0.1,
        swept_angle_norm=0.02, sim_time=sim_time, wall_time=1.0, real_time_factor=1.0,
        error="boom" if end == "error" else "", success_estimated=paper,
        min_estimated_distance=0.04)
    data = series(samples)
    if skin:
        for key in ("estimated_contact", "contact_sigma"):
            del data[key]
    return spec, TrialResult(summary, {} if end == "error" else data)


def folder(root, name, condition, system, campaign, trials):
    path = root / name
    store = TrialStore(path)
    for spec, result in trials:
        store.add(spec, result)
    (path / "evaluation.json").write_text(json.dumps(
        {"condition": condition, "system": system, "campaign": campaign}))
    return path


# The in-loop samples of the σ-stop's T1 (box) and T2 (cylinder): (true type, l, estimated
# type, l̂, σ). Counted: both see contact. Errors against σ = 1 cm: 0.5, 1.5, 2.5 cm (point)
# and −0.5 cm (line); one point sample without σ; against σ = 2 cm: 0.1 and 3 cm (line).
T1_SAMPLES = [(1, 0.10, 1, 0.105, 0.01), (1, 0.10, 1, 0.115, 0.01), (1, 0.10, 1, 0.125, 0.01),
              (2, 0.00, 2, -0.005, 0.01), (1, 0.10, 1, 0.09, NAN),
              (1, 0.10, 0, 0.0, 0.01),    # the estimate sees no contact: not counted
              (0, 0.00, 1, 0.3, 0.01)]    # the skin sees none: not counted
T2_SAMPLES = [(2, -0.05, 2, -0.049, 0.02), (2, -0.05, 2, -0.02, 0.02)]


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """paper-nt: the contact sensor (T1..T5), the CPM with the σ-stop (T1..T6, T5 an error,
    σ recorded), the geometric estimator (T1, T2, σ NaN); paper-tt: a CPM on T1 alone."""
    root = tmp_path_factory.mktemp("delivery")
    skin = [trial("tactile", T[0], 100.0, 0.049, end="success", skin=True),
            trial("tactile", T[1], 80.0, 0.048, end="success", obj="cylinder", skin=True),
            trial("tactile", T[2], 120.0, 0.047, end="success", skin=True),
            trial("tactile", T[3], 90.0, 0.046, end="success", skin=True),
            trial("tactile", T[4], 110.0, 0.045, end="success", skin=True)]
    sigma = [trial("lidar_sigma", T[0], 110.0, 0.02, samples=T1_SAMPLES),
             trial("lidar_sigma", T[1], 104.0, 0.04, obj="cylinder", samples=T2_SAMPLES),
             trial("lidar_sigma", T[2], 120.0, 0.06, true=False),
             trial("lidar_sigma", T[3], 120.0, 0.10, paper=False, true=False, end="timeout"),
             trial("lidar_sigma", T[4], 5.0, NAN, paper=False, true=False, end="error"),
             trial("lidar_sigma", T[5], 90.0, 0.03)]
    geometric = [trial("lidar_geometric", T[0], 100.0, 0.051, true=False),
                 trial("lidar_geometric", T[1], 80.0, 0.052, true=False, obj="cylinder")]
    return {"skin": folder(root, "skin", "contact sensor NT", "tactile", "paper-nt", skin),
            "sigma": folder(root, "sigma", "LiDAR σ-stop NT", "lidar_sigma", "paper-nt", sigma),
            "geometric": folder(root, "geometric", "LiDAR geometric NT", "lidar_geometric",
                                "paper-nt", geometric),
            "tt": folder(root, "tt", "LiDAR TT", "lidar", "paper-tt",
                         [trial("lidar", T[0], 100.0, 0.03)])}


def _rows(campaign):
    header, rows = delivery_rows(load_evaluations(campaign.values()))
    return header, {row[0]: dict(zip(header, row)) for row in rows}


def test_delivery_row_of_the_sigma_stop_by_hand(campaign):
    header, rows = _rows(campaign)
    assert header[:4] == ["condition", "campaign", "trials", "paper verdict"]
    row = rows["LiDAR σ-stop NT"]
    assert row["trials"] == "6"
    assert row["paper verdict"] == "4/6 = 66.67 %"        # the error and the timeout fail
    assert row["true < 5 cm"] == "3/6 = 50.00 %"          # T1, T2, T6
    assert row["true < 7.5 cm"] == "4/6 = 66.67 %"        # and T3 (6 cm)
    # finite min distances 2, 3, 4, 6, 10 cm; numpy's linear percentiles at ranks 0.4, 2, 3.6
    assert row["min true d p10 (cm)"] == "2.4"
    assert row["min true d p50 (cm)"] == "4.0"
    assert row["min true d p90 (cm)"] == "8.4 (1 left out)"   # the error trial
    assert row["median push time (s)"] == "110.0"         # of 90, 104, 110, 120, 120
    # paired with the skin: 110/100, 104/80, 120/120, 120/90; T5 (error) and T6 (no skin
    # trial) unpaired: median of 1.0, 1.1, 1.3, 1.333 = 1.2
    assert row["push time / contact sensor"] == "1.20 (4 pairs)"
    # the skin delivered T1..T5; of those the σ-stop delivered T1 and T2 (T5 is its error)
    assert row["true < 5 cm where the contact sensor delivered"] == "2/5 = 40.00 %"


def test_delivery_reference_and_other_campaigns(campaign):
    _, rows = _rows(campaign)
    skin = rows["contact sensor NT"]
    assert skin["push time / contact sensor"] == "reference"
    assert (skin["min true d p10 (cm)"], skin["min true d p50 (cm)"],
            skin["min true d p90 (cm)"]) == ("4.5", "4.7", "4.9")   # 4.54, 4.7, 4.86 cm
    assert skin["median push time (s)"] == "100.0"
    assert skin["true < 5 cm"] == "5/5 = 100.00 %"
    geometric = rows["LiDAR geometric NT"]
    assert geometric["paper verdict"] == "2/2 = 100.00 %"
    assert geometric["true < 5 cm"] == "0/2 = 0.00 %"
    assert geometric["push time / contact sensor"] == "1.00 (2 pairs)"
    # no contact sensor on paper-tt: no ratio
    assert rows["LiDAR TT"]["campaign"] == "paper-tt"
    assert rows["LiDAR TT"]["push time / contact sensor"] == "–"
    assert rows["LiDAR TT"]["true < 5 cm where the contact sensor delivered"] == "–"
    assert skin["true < 5 cm where the contact sensor delivered"] == "reference"


def _eval_trial(target, sim_time, seed=0, end="stopped"):
    spec, result = trial("lidar", target, sim_time, 0.03, seed=seed, end=end)
    return EvalTrial(spec=spec, summary=result.summary, series=result.series)


def test_push_time_ratio_averages_seeds_and_skips_errors():
    condition = [_eval_trial(T[0], 120.0, seed=0), _eval_trial(T[0], 100.0, seed=1),
                 _eval_trial(T[1], 60.0), _eval_trial(T[2], 50.0, end="error")]
    reference = [_eval_trial(T[0], 100.0), _eval_trial(T[1], 40.0), _eval_trial(T[2], 50.0)]
    ratio, pairs = push_time_ratio(condition, reference)
    assert pairs == 2                                  # T3's error side is left out
    assert ratio == pytest.approx(np.median([110.0 / 100.0, 60.0 / 40.0]))   # 1.3
    assert math.isnan(push_time_ratio(condition, [_eval_trial(T[5], 10.0)])[0])


def _delivered(target, true, seed=0, end="stopped"):
    spec, result = trial("lidar", target, 100.0, 0.03 if true else 0.09, true=true, seed=seed,
                         end=end)
    return EvalTrial(spec=spec, summary=result.summary, series=result.series)


def test_delivered_where_the_reference_did_by_hand():
    # the reference delivered T1, T2 and T4 (both seeds of T4), missed T3; T5 it never ran
    reference = [_delivered(T[0], True), _delivered(T[1], True), _delivered(T[2], False),
                 _delivered(T[3], True, seed=0), _delivered(T[3], True, seed=1)]
    # the condition: T1 yes, T2 no, T3 yes (not counted: the reference missed it), T4 one seed
    # of two (not delivered), T5 yes (unpaired)
    condition = [_delivered(T[0], True), _delivered(T[1], False), _delivered(T[2], True),
                 _delivered(T[3], True, seed=0), _delivered(T[3], False, seed=1),
                 _delivered(T[4], True)]
    # in key order T1, T2, T4
    assert delivered_where_reference_did(condition, reference) == [True, False, False]
    # an error trial is not a delivery, whatever its summary says
    assert delivered_where_reference_did([_delivered(T[0], True, end="error")],
                                         reference) == [False]
    assert delivered_where_reference_did(condition, [_delivered(T[5], True)]) == []


def test_in_loop_samples_need_contact_on_both_sides(campaign):
    evaluation = load_evaluations([campaign["sigma"]])[0]
    first = evaluation.trials[0]
    samples = trial_samples(first)
    np.testing.assert_allclose(samples["l_hat"] - samples["l_true"],
                               [0.005, 0.015, 0.025, -0.005, -0.01], atol=1e-12)
    assert samples["type"].tolist() == [1, 1, 1, 2, 1]
    assert has_sigma(evaluation)
    skin, geometric = load_evaluations([campaign["skin"], campaign["geometric"]])
    assert not has_sigma(skin) and not has_sigma(geometric)   # no series / NaN only


def test_in_loop_coverage_by_hand(campaign):
    reports = in_loop_reports(load_evaluations(campaign.values()))
    assert list(reports) == ["LiDAR σ-stop NT"]
    report = reports["LiDAR σ-stop NT"]
    overall = report["overall"]
    assert (overall["windows"], overall["sigma_nonfinite"]) == (7, 1)
    assert overall["coverage_1sigma"] == pytest.approx(3 / 6)   # 0.5, −0.5 @1 cm; 0.1 @2 cm
    assert overall["coverage_2sigma"] == pytest.approx(5 / 6)   # all but 2.5 @1 cm
    assert report["by_object"]["box"]["coverage_1sigma"] == pytest.approx(2 / 4)
    assert report["by_object"]["box"]["coverage_2sigma"] == pytest.approx(3 / 4)
    assert report["by_object"]["cylinder"]["coverage_2sigma"] == pytest.approx(1.0)
    assert report["by_type"]["point"]["coverage_1sigma"] == pytest.approx(1 / 3)
    assert report["by_type"]["line"]["coverage_1sigma"] == pytest.approx(2 / 3)
    assert report["by_type"]["line"]["coverage_2sigma"] == pytest.approx(1.0)
    # reliability at nominal 50 % (k = 0.674) and 95 % (k = 1.960)
    levels = report["reliability"]["levels"]
    observed = dict(zip(levels, report["reliability"]["observed"]))
    assert observed[0.5] == pytest.approx(3 / 6)
    assert observed[0.95] == pytest.approx(5 / 6)
    header, rows = calibration_rows(reports)
    assert header[5].endswith("nominal 68.3)") and header[6].endswith("nominal 95.4)")
    table = {row[1]: row[2:] for row in rows}
    assert table["all"] == ["7", "1", "1.00", "50.0", "83.3"]   # median σ 1 cm
    assert table["point contact"] == ["4", "1", "1.00", "33.3", "66.7"]
    assert table["line contact"] == ["3", "0", "2.00", "66.7", "100.0"]


def test_report_sections_and_reliability_figure(campaign, tmp_path):
    report = write_report(campaign.values(), tmp_path / "with").read_text()
    delivery = report[report.index("## Delivery"):report.index("## σ_l calibration")]
    assert "| LiDAR σ-stop NT | paper-nt | 6 | 4/6 = 66.67 %" in delivery
    calibration = report[report.index("## σ_l calibration"):report.index("## Success rates")]
    assert "| LiDAR σ-stop NT | cylinder | 2 | 0 | 2.00 | 50.0 | 100.0 |" in calibration
    assert ("Without a finite σ_l, omitted: LiDAR TT, contact sensor NT, LiDAR geometric NT."
            in calibration)
    assert "![in-loop σ_l reliability](reliability.png)" in calibration
    assert (tmp_path / "with" / "reliability.png").stat().st_size > 0
    plain = write_report([campaign["skin"], campaign["geometric"]], tmp_path / "without")
    text = plain.read_text()
    assert "No condition recorded a finite σ_l" in text
    assert not (tmp_path / "without" / "reliability.png").exists()


def test_series_of_different_lengths_are_refused(campaign):
    evaluation = load_evaluations([campaign["sigma"]])[0]
    broken = evaluation.trials[0]
    broken = EvalTrial(spec=broken.spec, summary=broken.summary,
                       series={**broken.series, "contact_sigma": np.zeros(3)}, path=broken.path)
    with pytest.raises(ValueError, match="differ in length"):
        trial_samples(broken)
