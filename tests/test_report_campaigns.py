"""The report on campaigns other than the paper's: a family campaign tabled by shape class, the
continuous truth's l̂ RMSE, two models of one condition side by side, grouped tables. Small
fabricated campaign folders, no simulation."""

import contextlib
import io
import json
import math

import numpy as np
import pytest

from drake_push.cli import main
from drake_push.experiments.spec import TrialSpec
from drake_push.experiments.store import TrialStore
from drake_push.experiments.summary import TrialResult, TrialSummary, centre_rmse
from drake_push.report.breakdown import cell_rows, overview_rows
from drake_push.report.cells import shape_class, trial_cell
from drake_push.report.loading import grouped, load_evaluations
from drake_push.report.markdown import write_report
from drake_push.report.statistics import trial_centre_rmse, wilcoxon_tests
from drake_push.report.tables import object_friction_table, success_table_rows

NAN = float("nan")
FAMILY = [("obj_0000_box", (0.31, 0.42)), ("obj_0001_cylinder", (0.22, 0.51)),
          ("obj_0002_l_shape", (0.40, 0.45)), ("obj_0003_box", (0.27, 0.33)),
          ("obj_0004_cylinder", (0.35, 0.38)), ("obj_0005_l_shape", (0.25, 0.60))]
"""The fabricated family-test objects and their sampled (object-ground, object-robot) pairs."""


def make_series(l_true, l_centre, l_hat, n=20, untouched=2, min_d=0.03):
    """A push with contact after `untouched` samples at the label l_true, the contact centre
    l_centre and the CPM's estimate l_hat (constant), the true distance falling to min_d."""
    contact = np.column_stack([np.ones(n), np.full(n, l_true)])
    contact[:untouched] = 0.0
    centre = np.full(n, float(l_centre))
    centre[:untouched] = NAN
    estimate = np.column_stack([np.ones(n), np.full(n, l_hat)])
    estimate[:untouched] = 0.0
    distance = np.linspace(2.0, min_d, n)
    distance[:untouched] = NAN
    frac = np.linspace(0.0, 1.0, n)
    pose = np.column_stack([frac, 0.5 * frac, np.zeros(n)])
    return {"time": 0.1 * np.arange(n), "base_pose": pose, "object_pose": pose + [0.5, 0, 0],
            "contact": contact, "contact_centre": centre, "estimated_contact": estimate,
            "contact_distance": distance}


def add(store, obj, friction, target, *, paper=True, true=True, end="stopped", min_d=0.03,
        l_true=0.10, l_centre=0.12, l_hat=0.07, kind=0.9, centre_in_summary=True, overrides=()):
    """A finished LiDAR trial on `obj` (a path) with `friction` ("OG,OR" or a set name)."""
    spec = TrialSpec("lidar", str(obj), friction, tuple(target), 0, tuple(overrides))
    pair = [float(v) for v in friction.split(",")] if "," in friction else [0.3, 0.35]
    summary = TrialSummary(
        system="lidar", object=str(obj), friction=pair, target=list(target), success=true,
        end_reason=end, min_distance=min_d, min_distance_time=1.5, mean_abs_l=l_true,
        swept_angle_norm=0.02, sim_time=2.0, wall_time=1.0, real_time_factor=2.0,
        l_rmse=abs(l_hat - l_true), presence_accuracy=0.9, type_accuracy=kind,
        success_estimated=paper, min_estimated_distance=0.04,
        l_rmse_centre=abs(l_hat - l_centre) if centre_in_summary else NAN)
    store.add(spec, TrialResult(summary, make_series(l_true, l_centre, l_hat, min_d=min_d)))
    return spec


def write_manifest(folder, objects=FAMILY):
    folder.mkdir(parents=True, exist_ok=True)
    entries = [{"name": name, "shape_class": name.split("_", 2)[2], "file": f"{name}.sdf",
                "friction": {"object_ground": g, "object_robot": r}} for name, (g, r) in objects]
    (folder / "family.json").write_text(json.dumps({"seed": 0, "objects": entries}))


def write_info(folder, condition, campaign, model_dir, digest):
    (folder / "evaluation.json").write_text(json.dumps({
        "condition": condition, "system": "lidar", "campaign": campaign,
        "model": {"model_dir": model_dir, "sha256": {"cpm.pt": digest}}}))


def skin_folder(folder, objects, system, overrides=(), info=True):
    """`folder` holding one delivered skin push by `system` (no CPM model) of OBJECTS'
    obj_0000_t_shape, with an evaluation.json of family-novel if `info`."""
    spec = TrialSpec(system, str(objects / "obj_0000_t_shape.sdf"), "0.3,0.4", (1.5, 0.5), 0,
                     tuple(overrides))
    summary = TrialSummary(system, spec.object, [0.3, 0.4], [1.5, 0.5], True, "success",
                           0.02, 3.0, 0.1, 0.02, 4.0, 1.0, 4.0, success_estimated=True)
    series = make_series(0.1, 0.1, 0.1)
    del series["estimated_contact"]
    TrialStore(folder).add(spec, TrialResult(summary, series))
    if info:
        (folder / "evaluation.json").write_text(json.dumps({
            "condition": "contact sensor family novel", "system": system,
            "campaign": "family-novel"}))
    return folder


@pytest.fixture(scope="module")
def campaigns(tmp_path_factory):
    """family-test for two models (objects in OUT/objects/test with family.json) and paper-tt
    (box μ1, two TT targets) for the same two models."""
    root = tmp_path_factory.mktemp("campaigns")
    folders = {}
    for model, digest, failing in (("lidar_paper", "aa" * 32, {1, 2}),
                                   ("lidar_family", "bb" * 32, {2})):
        folder = root / f"family_test_{model}"
        objects = folder / "objects" / "test"
        write_manifest(objects)
        store = TrialStore(folder)
        for i, (name, (g, r)) in enumerate(FAMILY):
            ok = i not in failing
            add(store, objects / f"{name}.sdf", f"{g},{r}", (1.0 + 0.1 * i, -0.5),
                paper=ok, true=ok and i != 0, end="stopped" if ok else "timeout",
                min_d=0.06 if i == 0 else (0.03 if ok else 0.30),
                l_hat=0.07 if model == "lidar_paper" else 0.09, centre_in_summary=i != 5)
        # the first box once more on the paper's μ1: its own cell, still not the paper's box
        add(store, objects / "obj_0000_box.sdf", "0.3,0.35", (2.0, 1.0),
            l_hat=0.07 if model == "lidar_paper" else 0.09)
        write_info(folder, "LiDAR family test", "family-test", f"models/{model}", digest)
        folders[("family-test", model)] = folder
        paper = root / f"paper_tt_{model}"
        store = TrialStore(paper)
        for target in ((1.0, 0.0), (2.0, 0.0)):
            add(store, "box", "mu1", target, l_hat=0.07 if model == "lidar_paper" else 0.09)
        write_info(paper, "LiDAR TT", "paper-tt", f"models/{model}", digest)
        folders[("paper-tt", model)] = paper
    return folders


def test_family_objects_count_in_their_shape_class(campaigns, tmp_path):
    folder = campaigns[("family-test", "lidar_paper")] / "objects" / "test"
    box = str(folder / "obj_0000_box.sdf")
    assert trial_cell(TrialSpec("lidar", box, "0.31,0.42", (1, 0))) == ("box (family)",
                                                                         "sampled")
    # another object's pair, or a paper set, is that friction: not the object's own
    assert trial_cell(TrialSpec("lidar", box, "0.22,0.51", (1, 0))) == ("box (family)",
                                                                         "0.22,0.51")
    assert trial_cell(TrialSpec("lidar", box, "0.3,0.35", (1, 0))) == ("box (family)", "mu1")
    # no manifest (a moved campaign): the class from the family's file name
    moved = str(tmp_path / "obj_0042_hexagonal_prism.sdf")
    assert shape_class(moved) == "hexagonal_prism"
    assert trial_cell(TrialSpec("lidar", moved, "0.5,0.6", (1, 0))) == (
        "hexagonal_prism (family)", "sampled")
    # catalogue objects keep their stems, also those with an underscore-number name
    assert trial_cell(TrialSpec("lidar", "box", "mu2", (1, 0))) == ("box", "mu2")
    assert trial_cell(TrialSpec("lidar", "objects/lbox.sdf", "0.4,0.5", (1, 0))) == (
        "lbox", "0.4,0.5")
    assert shape_class("obj_12_sphere.sdf") is None


def test_family_success_table_has_a_column_per_class(campaigns):
    family = load_evaluations([campaigns[("family-test", "lidar_paper")]])
    header, rows = success_table_rows(family, "paper")
    assert header == ["condition", "box (family) μ1", "box (family) sampled μ",
                      "cylinder (family) sampled μ", "l_shape (family) sampled μ", "total"]
    # paper-verdict failures: objects 1 (cylinder) and 2 (l_shape); no paper value anywhere
    assert rows == [["LiDAR family test", "1/1", "2/2", "1/2", "1/2", "5/7 = 71.43 %"]]
    _, true_rows = success_table_rows(family, "true")
    # by the true contact object 0 (box, 6 cm short) fails too
    assert true_rows[0][2] == "1/2" and true_rows[0][5] == "4/7 = 57.14 %"
    pairs = [(t.spec, t.summary) for t in family[0].trials]
    lines = object_friction_table(pairs, "true")
    # the campaign summary's table: a row per class, a column per friction, first seen first
    assert lines[0] == "| object | mu1 | sampled | total |"
    assert "| l_shape (family) |  | 1/2 | 1/2 |" in lines


def test_cell_rows_and_the_continuous_truth(campaigns):
    family = load_evaluations([campaigns[("family-test", "lidar_paper")]])[0]
    header, rows = cell_rows(family)
    assert header[:5] == ["object, friction", "trials", "paper verdict", "true verdict",
                          "true < 7.5 cm"]
    by_cell = {row[0]: row for row in rows}
    box = by_cell["box (family) sampled μ"]
    # two boxes: both stopped on their estimate, one 6 cm short by the true contact (within
    # 7.5 cm); l̂ 0.07 against the label 0.10 (3 cm) and the centre 0.12 (5 cm)
    assert box[1:] == ["2", "2/2 = 100.00 %", "1/2 = 50.00 %", "2/2 = 100.00 %", "3.0", "5.0",
                       "90.0"]
    assert by_cell["cylinder (family) sampled μ"][4] == "1/2 = 50.00 %"  # 0.30 m short
    assert by_cell["total"][1] == "7"
    # the l_shape of index 5 has no l_rmse_centre in its summary: computed from its series
    trial = next(t for t in family.trials if "obj_0005" in t.spec.object)
    assert math.isnan(trial.summary.l_rmse_centre)
    assert trial_centre_rmse(trial) == pytest.approx(0.05)


def test_centre_rmse_by_hand():
    contact = [[0, 0.0], [1, 0.10], [2, 0.20], [1, 0.05], [1, 0.0]]
    centre = [NAN, 0.12, 0.16, NAN, 0.02]
    estimate = [[1, 0.3], [1, 0.15], [0, 0.0], [1, 0.05], [3, 0.06]]
    # samples 1 and 4 qualify (0: no true contact, 2: no estimate, 3: no centre)
    assert centre_rmse(contact, centre, estimate) == pytest.approx(
        math.sqrt((0.03 ** 2 + 0.04 ** 2) / 2))
    assert math.isnan(centre_rmse(contact, [NAN] * 5, estimate))
    with pytest.raises(ValueError, match="contact_centre has 2 samples.*5"):
        centre_rmse(contact, [0.1, 0.2], estimate)


def test_two_models_of_one_condition_side_by_side(campaigns):
    evaluations = load_evaluations(campaigns.values())
    names = [e.condition for e in evaluations]
    assert names == ["LiDAR TT (lidar_family)", "LiDAR TT (lidar_paper)",
                     "LiDAR family test (lidar_family)", "LiDAR family test (lidar_paper)"]
    header, rows = success_table_rows(evaluations[:2], "paper")
    # both are the paper's LiDAR TT: the paper's box μ1 figure beside each
    assert header == ["condition", "Box μ1", "total"]
    assert [row[1] for row in rows] == ["2/2 (24/24)", "2/2 (24/24)"]
    groups = grouped(evaluations, "campaign")
    assert [(g, [e.model for e in es]) for g, es in groups] == [
        ("paper-tt", ["lidar_family", "lidar_paper"]),
        ("family-test", ["lidar_family", "lidar_paper"])]
    assert [g for g, _ in grouped(evaluations, "model")] == ["lidar_family", "lidar_paper"]
    overview = overview_rows(evaluations)[1]
    assert overview[2][:4] == ["LiDAR family test (lidar_family)", "family-test",
                               "lidar_family", "7"]
    # l̂ 0.09 against the label 0.10 and the centre 0.12 in every trial
    assert overview[2][-3:] == ["1.0", "3.0", "90.0"]
    tests = {t["label"]: t for t in wilcoxon_tests(evaluations)}
    assert "LiDAR family test (lidar_family) vs LiDAR family test (lidar_paper): " \
           "mean |l| true (m)" in tests


def test_same_condition_and_model_is_still_an_error(campaigns, tmp_path):
    twin = tmp_path / "twin"
    add(TrialStore(twin), "box", "mu1", (1.0, 0.0))
    write_info(twin, "LiDAR TT", "paper-tt", "elsewhere/lidar_paper", "aa" * 32)
    with pytest.raises(ValueError, match="both the condition 'LiDAR TT'"):
        load_evaluations([campaigns[("paper-tt", "lidar_paper")], twin])
    # the same folder name but other files: told apart by the files' digest
    write_info(twin, "LiDAR TT", "paper-tt", "elsewhere/lidar_paper", "cc" * 32)
    names = {e.condition for e in load_evaluations(
        [campaigns[("paper-tt", "lidar_paper")], twin])}
    assert len(names) == 2 and all(n.startswith("LiDAR TT (lidar_paper ") for n in names)
    # the same files with another σ_l calibration (evaluation.json's model.uncertainty)
    info = json.loads((twin / "evaluation.json").read_text())
    for scale, folder in ((0.75, twin), (0.6, tmp_path / "recalibrated")):
        if folder != twin:
            add(TrialStore(folder), "box", "mu1", (1.0, 0.0))
        info["model"]["uncertainty"] = {"method": "heteroscedastic", "sigma_scale": scale}
        (folder / "evaluation.json").write_text(json.dumps(info))
    names = {e.condition for e in load_evaluations([twin, tmp_path / "recalibrated"])}
    assert len(names) == 2 and all(n.startswith("LiDAR TT (lidar_paper ") for n in names)


def test_grouped_report_through_the_cli(campaigns, tmp_path):
    out = tmp_path / "report"
    with contextlib.redirect_stdout(io.StringIO()):
        code = main(["report", *map(str, campaigns.values()), "--out", str(out),
                     "--group-by", "campaign"])
    assert code == 0
    text = (out / "report.md").read_text()
    assert "### campaign paper-tt" in text and "### campaign family-test" in text
    family_table = text.split("### campaign family-test")[1]
    assert ("| condition | box (family) μ1 | box (family) sampled μ | cylinder (family) "
            "sampled μ | l_shape (family) sampled μ | total |") in family_table
    assert "| LiDAR family test (lidar_paper) | 1/1 | 2/2 | 1/2 | 1/2 | 5/7 = 71.43 % |" \
        in family_table
    assert "l̂ RMSE centre (cm)" in text and "(23/24)" not in text
    assert (out / "min_distance_lidar_family_test_lidar_paper.png").read_bytes()[:4] \
        == b"\x89PNG"
    with pytest.raises(ValueError, match="group_by must be one of"):
        write_report([campaigns[("paper-tt", "lidar_paper")]], out, group_by="object")


def test_a_family_folder_without_evaluation_json_names_its_split(tmp_path):
    objects = tmp_path / "skin" / "objects" / "novel"
    write_manifest(objects, [("obj_0000_t_shape", (0.3, 0.4))])
    (evaluation,) = load_evaluations([skin_folder(tmp_path / "skin", objects, "tactile",
                                                  info=False)])
    # not the paper's "contact sensor" baseline (TT), whose published figures it would get
    assert (evaluation.condition, evaluation.campaign) == ("contact sensor family novel",
                                                           "family-novel")
    assert success_table_rows([evaluation])[1] == [
        ["contact sensor family novel", "1/1", "1/1 = 100.00 %"]]


def test_a_model_folder_named_model_is_named_with_its_parent(tmp_path):
    rounds = {}
    for round_name, digest in (("round_1", "dd" * 32), ("round_2", "ee" * 32)):
        folder = tmp_path / round_name
        add(TrialStore(folder), "box", "mu1", (1.0, 0.0))
        write_info(folder, "LiDAR TT", "paper-tt", f"runs/dagger/{round_name}/model", digest)
        rounds[round_name] = folder
    evaluations = load_evaluations(rounds.values())
    assert [e.model for e in evaluations] == ["round_1/model", "round_2/model"]
    assert sorted(e.condition for e in evaluations) == ["LiDAR TT (round_1/model)",
                                                       "LiDAR TT (round_2/model)"]


def test_same_model_told_apart_by_overrides(campaigns, tmp_path):
    # one model run again with a controller override (and its folder given by --model, which
    # is the model's name, not an override's): "(lidar_paper [rps.heading_lookahead=0.2])"
    twin = tmp_path / "lookahead"
    add(TrialStore(twin), "box", "mu1", (1.0, 0.0),
        overrides=[("cpm.model_dir", "elsewhere/lidar_paper"), ("rps.heading_lookahead", 0.2)])
    write_info(twin, "LiDAR TT", "paper-tt", "elsewhere/lidar_paper", "aa" * 32)
    names = [e.condition for e in load_evaluations(
        [campaigns[("paper-tt", "lidar_paper")], twin])]
    assert sorted(names) == ["LiDAR TT (lidar_paper [rps.heading_lookahead=0.2])",
                             "LiDAR TT (lidar_paper)"]   # the trials' "[path=value]" form


def test_two_skin_systems_on_one_campaign_are_named_by_system(tmp_path):
    # no model tells the skin's folders apart: the systems do, then system and overrides
    objects = tmp_path / "objects" / "novel"
    write_manifest(objects, [("obj_0000_t_shape", (0.3, 0.4))])
    paper = skin_folder(tmp_path / "paper_law", objects, "tactile")
    family = skin_folder(tmp_path / "family_law", objects, "tactile_family")
    names = [e.condition for e in load_evaluations([family, paper])]
    assert names == ["contact sensor family novel (tactile)",
                     "contact sensor family novel (tactile_family)"]
    slower = skin_folder(tmp_path / "slower", objects, "tactile", [("rps.k_v", 0.2)])
    names = sorted(e.condition for e in load_evaluations([family, paper, slower]))
    assert names == ["contact sensor family novel (tactile [rps.k_v=0.2])",
                     "contact sensor family novel (tactile)",
                     "contact sensor family novel (tactile_family)"]
    twin = skin_folder(tmp_path / "twin", objects, "tactile")
    with pytest.raises(ValueError, match=r"paper_law.*twin.*same system, model and overrides"):
        load_evaluations([paper, family, twin])
