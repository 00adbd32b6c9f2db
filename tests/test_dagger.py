"""`drake-push dagger`: the rounds' figures, the plan's guards and two tiny rounds end to end."""

import json
import math

import pytest

from drake_push.cli import main
from drake_push.experiments.campaign import run_campaign
from drake_push.experiments.dagger import (
    DaggerPlan,
    RoundCampaign,
    RoundResult,
    in_loop_figures,
    round_specs,
    rounds_markdown,
)
from drake_push.experiments.executors import make_executor
from drake_push.experiments.paper import preset_specs
from drake_push.experiments.spec import grid_specs
from drake_push.experiments.summary import TrialSummary


def summary(success, estimated, min_distance, l_rmse, centre=math.nan, type_accuracy=0.9,
            end_reason="stopped"):
    return TrialSummary("lidar", "box", [0.3, 0.5], [1.0, 0.0], success, end_reason,
                        min_distance, 10.0, 0.1, 0.0, 20.0, 4.0, 5.0, l_rmse=l_rmse,
                        type_accuracy=type_accuracy, success_estimated=estimated,
                        l_rmse_centre=centre)


def test_in_loop_figures_by_hand():
    trials = [summary(True, True, 0.04, 0.03, 0.02), summary(False, True, 0.06, 0.04, 0.05),
              summary(False, False, 0.2, float("nan"), type_accuracy=0.6),
              summary(False, None, math.nan, math.nan, end_reason="error")]
    fig = in_loop_figures(trials)
    assert fig["trials"] == 3 and fig["errors"] == 1
    assert fig["true_5cm"] == pytest.approx(1 / 3)
    assert fig["true_7_5cm"] == pytest.approx(2 / 3)
    assert fig["paper"] == pytest.approx(2 / 3)
    assert fig["l_rmse_m"] == pytest.approx(math.sqrt((0.03 ** 2 + 0.04 ** 2) / 2))
    assert fig["l_rmse_centre_m"] == pytest.approx(math.sqrt((0.02 ** 2 + 0.05 ** 2) / 2))
    assert fig["type_accuracy"] == pytest.approx((0.9 + 0.9 + 0.6) / 3)


def test_rounds_table_by_hand():
    """One row per round and campaign; missing figures (a model without validation metrics, a
    campaign without CPM estimates) read "–"."""
    figures = in_loop_figures([summary(True, True, 0.04, 0.03), summary(False, True, 0.06, 0.05)])
    table = rounds_markdown([RoundResult(1, "shipped", {"paper-train-2": figures},
                                         {"train": 1000, "val": 10},
                                         {"cle_rmse_m": 0.0412, "cte_accuracy": None})])
    row = table.splitlines()[2]
    assert row == ("| 1 | shipped | paper-train-2 | 2 | 50.0 % | 100.0 % | 100.0 % | 4.12 | – "
                   "| 90.0 % | 1000 | 4.12 | – |")


@pytest.mark.parametrize("text, message", [
    ("paper-xx", "unknown preset 'paper-xx'"),
    ("paper-train:0", "must be a positive integer, got '0'"),
    ("paper-train:a", "must be a positive integer, got 'a'"),
])
def test_round_campaign_parse_errors(text, message):
    with pytest.raises(ValueError, match=message):
        RoundCampaign.parse(text)


def test_plan_guards(tmp_path):
    good = dict(expert=[tmp_path], val=[tmp_path], campaigns=[RoundCampaign("paper-train", 1)])
    DaggerPlan(**good).validate()
    with pytest.raises(ValueError, match="--expert folder .* does not exist"):
        DaggerPlan(**{**good, "expert": [tmp_path / "missing"]}).validate()
    with pytest.raises(ValueError, match="rounds must be a positive integer"):
        DaggerPlan(**good, rounds=0).validate()
    with pytest.raises(ValueError, match="has no model.json"):
        DaggerPlan(**good, start_model=str(tmp_path)).validate()


def test_the_rounds_train_on_the_start_models_feature(tmp_path):
    good = dict(expert=[tmp_path], val=[tmp_path], campaigns=[RoundCampaign("paper-train", 1)])
    assert DaggerPlan(**good).validate().descriptor_key == "lidar_descriptor"  # the shipped CPM
    model = tmp_path / "ends"
    model.mkdir()
    (model / "model.json").write_text(json.dumps({"descriptor": {"kind": "lidar",
                                                                 "feature": "end_x"}}))
    assert DaggerPlan(**good, start_model=str(model)).validate().descriptor_key == "lidar_end_x"
    (model / "model.json").write_text(json.dumps({"descriptor": {"kind": "lidar"}}))
    assert DaggerPlan(**good, start_model=str(model)).descriptor_key == "lidar_descriptor"
    (model / "model.json").write_text(json.dumps({"descriptor": {"feature": "gaps"}}))
    with pytest.raises(ValueError, match="descriptor feature must be one of .* got 'gaps'"):
        DaggerPlan(**good, start_model=str(model)).validate()
    (model / "model.json").write_text("{")
    with pytest.raises(ValueError, match="dagger start model .*model.json is unreadable"):
        DaggerPlan(**good, start_model=str(model)).validate()


def test_round_specs_drive_with_the_previous_model_and_vary_the_lidar(tmp_path):
    plan = DaggerPlan([tmp_path], [tmp_path], [RoundCampaign("paper-train", 4)],
                      max_time=60.0)
    specs = round_specs(plan, plan.campaigns[0], tmp_path / "c", tmp_path / "model")
    assert len(specs) == 4 and {s.system for s in specs} == {"lidar_delivery"}
    # spread over the preset's 156 trials: its first, the last no-contact one, two between
    assert [s.object for s in specs][:3] == ["box", "cylinder", "nonuniform_box"]
    assert [s.target for s in specs][0] == preset_specs("paper-train")[0].target
    overrides = [dict(s.overrides) for s in specs]
    assert all(o["cpm.model_dir"] == str((tmp_path / "model").resolve()) for o in overrides)
    assert all(o["trial.max_time"] == 60.0 for o in overrides)
    assert [o["sensors.lidar.range_noise"] for o in overrides] == [0.01, 0.02, 0.03, 0.01]
    shipped = round_specs(plan, plan.campaigns[0], tmp_path / "c", None)
    assert all("cpm.model_dir" not in dict(s.overrides) for s in shipped)


def test_two_rounds_end_to_end_and_resumed(tmp_path, capsys):
    """One 8 s expert push and one of validation (LiDAR only); each round one 8 s push of paper-train's
    first trial driven by the previous round's model, then 2 epochs of training. The second
    round trains on more windows than the first (its own pushes joined), and a rerun trains
    nothing again."""
    executor = make_executor("serial")
    fast = (("trial.max_time", 8.0), ("sensors.rgbd_enabled", False))
    run_campaign(grid_specs("tactile_record", ("box",), ("mu1",), ((1.0, 0.0),), overrides=fast),
                 tmp_path / "expert", executor, progress=False)
    run_campaign(grid_specs("tactile_record", ("box",), ("mu1",), ((1.0, 0.3),), overrides=fast),
                 tmp_path / "val", executor, progress=False)
    argv = ["dagger", "--out", str(tmp_path / "dagger"), "--rounds", "2",
            "--expert", str(tmp_path / "expert"), "--val", str(tmp_path / "val"),
            "--campaign", "paper-train:1", "--max-time", "8", "--executor", "serial",
            "--epochs", "2", "--no-progress"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "| 1 | shipped | paper-train-1 | 1 |" in out
    log = json.loads((tmp_path / "dagger" / "dagger.json").read_text())
    first, second = log["rounds"]
    assert second["driver"] == "round_1/model"
    assert second["windows"]["train"] > first["windows"]["train"] > 0
    assert first["windows"]["val"] == second["windows"]["val"] > 0
    assert first["in_loop"]["paper-train-1"]["trials"] == 1
    model = tmp_path / "dagger" / "round_2" / "model" / "model.json"
    stamp = model.stat().st_mtime_ns
    assert main(argv) == 0
    assert model.stat().st_mtime_ns == stamp
