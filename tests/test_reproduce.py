"""`evaluate`, `report` and `reproduce`: condition names, guards, and the --quick pipeline end to
end (collect -> dataset -> train -> evaluate -> report), resumed by a second run."""

import json

import pytest
from strict_json import strict_loads

from drake_push.cli import main
from drake_push.experiments.evaluate import evaluate
from drake_push.experiments.paper import campaign_target_set, condition_name
from drake_push.experiments.reproduce import EVALUATED, make_plan, reproduce


@pytest.mark.parametrize("source, campaign, expected", [
    ("tactile", "paper-tt", "contact sensor"), ("tactile", "paper-nt", "contact sensor NT"),
    ("lidar", "paper-tt", "LiDAR TT"), ("lidar", "paper-nt", "LiDAR NT"),
    ("rgbd", "paper-nt", "RGB-D NT"), ("tactile", "paper-near-val", "contact sensor near val"),
    ("lidar_delivery", "paper-near-val", "LiDAR delivery near val")])
def test_condition_names_follow_the_paper(source, campaign, expected):
    assert condition_name(source, campaign_target_set(campaign)) == expected


def test_full_plan_is_the_paper_s_campaigns():
    plan = make_plan(quick=False)
    assert (len(plan.train_specs), len(plan.val_specs)) == (156, 36)
    assert {c: len(s) for c, s in plan.eval_specs.items()} == {
        "LiDAR TT": 144, "LiDAR NT": 72, "RGB-D NT": 72}
    assert plan.epochs == 200
    assert [c for c, _, _ in EVALUATED] == list(plan.eval_specs)


def test_reproduce_overrides_reach_every_trial_and_are_checked_first(tmp_path):
    """`reproduce --override`: appended last to every spec of every step (so it wins over the
    collection's own LiDAR settings); a bad value is refused before any folder is written."""
    override = ("sensors.lidar.backend", "raycast")
    plan = make_plan(quick=False, overrides=[override])
    specs = [*plan.train_specs, *plan.val_specs, *(s for v in plan.eval_specs.values() for s in v)]
    assert len(specs) == 156 + 36 + 144 + 72 + 72
    assert all(spec.overrides[-1] == override for spec in specs)
    plain = make_plan(quick=False)
    assert [s.overrides for s in plain.train_specs] == [s.overrides[:-1] for s in plan.train_specs]
    with pytest.raises(ValueError, match=r"lidar\.backend must be one of"):
        reproduce(tmp_path / "r", quick=True, progress=False,
                  overrides=[("sensors.lidar.backend", "optix")])
    assert not (tmp_path / "r").exists()
    with pytest.raises(ValueError, match="precision must be one of .* got 'float16'"):
        reproduce(tmp_path / "r", quick=True, progress=False, precision="float16")
    assert not (tmp_path / "r").exists()


def test_evaluate_refuses_a_model_for_the_skin_and_an_unknown_campaign(tmp_path):
    with pytest.raises(ValueError, match="driven by the skin and has no CPM"):
        evaluate("tactile", "paper-tt", tmp_path / "e", model_dir=tmp_path)
    with pytest.raises(ValueError, match="unknown campaign 'paper-xx'"):
        evaluate("lidar", "paper-xx", tmp_path / "e")


def test_what_evaluation_json_records_is_read_with_the_overrides(tmp_path):
    """The model and the condition come from the config the trials run: `--system
    rgbd_delivery --override cpm.estimator=geometric` runs no model and is a geometric
    condition; `--model` lands among the overrides."""
    from drake_push.experiments.evaluate import _model_files, evaluated_config
    from drake_push.experiments.paper import variant_name

    config, overrides = evaluated_config("rgbd_delivery", None,
                                         [("cpm.estimator", "geometric")])
    assert config.cpm.estimator == "geometric" and _model_files(config) == {}
    assert variant_name(config.contact_source, config.cpm.estimator, True) == \
        "rgbd_geometric_delivery"
    assert overrides == [("cpm.estimator", "geometric")]
    config, overrides = evaluated_config("lidar", tmp_path / "m")
    assert config.cpm.model_dir == str((tmp_path / "m").resolve())
    assert overrides == [("cpm.model_dir", str((tmp_path / "m").resolve()))]
    assert _model_files(evaluated_config("lidar")[0])["model_dir"].endswith("cpm")


def test_evaluate_refuses_a_folder_of_another_model(tmp_path):
    out = tmp_path / "lidar-nt"
    out.mkdir()
    (out / "evaluation.json").write_text(json.dumps(
        {"condition": "LiDAR NT", "model": {"sha256": {"cle": "0" * 64, "cte": "1" * 64}}}))
    with pytest.raises(ValueError, match="holds trials of another CPM model"):
        evaluate("lidar", "paper-nt", out, progress=False)
    assert not (out / "trials").exists()  # refused before running anything


def test_evaluate_refuses_an_override_that_makes_the_system_invalid(tmp_path):
    """A value that fails the system's validation (here a point's hold threshold under its
    slow one) is one error naming the field before the campaign starts, not 72 trial errors."""
    out = tmp_path / "bad-override"
    with pytest.raises(ValueError, match=r"rps.uncertainty.point.hold_sigma \(0.01\) must "
                                         r"exceed slow_sigma"):
        evaluate("lidar_sigma", "paper-nt", out, progress=False,
                 overrides=[("rps.uncertainty.point.hold_sigma", 0.01)])
    assert not out.exists()


def test_evaluate_refuses_a_folder_of_the_same_networks_calibrated_otherwise(tmp_path):
    """`drake-push calibrate` keeps the network files (their digests) and changes σ_l, so the
    calibration recorded in evaluation.json is compared too."""
    from drake_push.experiments.evaluate import _model_files, evaluated_config

    shipped = _model_files(evaluated_config("lidar_sigma")[0])
    assert shipped["uncertainty"]["sigma_scale_by_type"]  # what the record holds
    out = tmp_path / "sigma-nt"
    out.mkdir()
    other = {**shipped, "uncertainty": {**shipped["uncertainty"], "sigma_scale_by_type": {}}}
    (out / "evaluation.json").write_text(json.dumps({"condition": "LiDAR σ-stop NT",
                                                     "model": other}))
    with pytest.raises(ValueError, match="with another σ_l calibration"):
        evaluate("lidar_sigma", "paper-nt", out, progress=False)
    assert not (out / "trials").exists()


def test_cli_errors_are_one_line(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["evaluate", "--system", "tactile", "--campaign", "paper-tt", "--model", "x",
              "--out", "y"])
    assert exit_info.value.code == 2
    assert "has no CPM" in capsys.readouterr().err


def test_quick_reproduction_end_to_end_and_resumed(tmp_path, capsys):
    out = tmp_path / "repro"
    assert main(["reproduce", "--out", str(out), "--quick", "--workers", "2",
                 "--no-progress"]) == 0
    log = strict_loads((out / "reproduce.json").read_text())
    assert log["quick"] and log["machine"]["cpus"] >= 1
    assert {"collect paper-train", "collect paper-val", "dataset", "train",
            "evaluate LiDAR TT", "evaluate LiDAR NT", "evaluate RGB-D NT", "report"} \
        == set(log["steps"])
    model = json.loads((out / "model" / "model.json").read_text())
    assert model["training"]["epochs"] == 5
    for condition, system, campaign in EVALUATED:
        info = strict_loads((out / "eval" / condition.lower().replace(" ", "-")
                             / "evaluation.json").read_text())
        assert (info["condition"], info["system"], info["campaign"]) == \
            (condition, system, campaign)
        assert info["trials"] == info["finished"] == 2
        assert info["model"]["sha256"] == {k: v["sha256"] for k, v in model["files"].items()}
    report = (out / "report" / "report.md").read_text()
    for row in ("| contact sensor |", "| LiDAR TT |", "| LiDAR NT |", "| RGB-D NT |"):
        assert report.count(row) >= 2  # the paper's way and by the true contact point
    assert "(88.19 %)" in report and "(95.83 %)" in report
    assert (out / "report" / "metrics.png").read_bytes()[:4] == b"\x89PNG"
    # the tactile TT pushes of the collection are the contact-sensor row: 3 quick targets
    assert "contact sensor**: " in report and "(3 trials" in report

    # A second run finds every step's output and runs no trial.
    capsys.readouterr()
    trials = sorted(out.glob("**/trials/*.npz"))
    assert len(trials) == 3 + 1 + 3 * 2
    stamps = [p.stat().st_mtime_ns for p in trials]
    log = reproduce(out, quick=True, progress=False)
    assert [p.stat().st_mtime_ns for p in sorted(out.glob("**/trials/*.npz"))] == stamps
    printed = capsys.readouterr().out
    assert "reproduce: train" not in printed and "reproduce: dataset" not in printed
    assert "reproduce: report" in printed
