"""Campaigns: specs, presets, executors, the store, resuming after kills, the CLI."""

import argparse
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from strict_json import strict_loads

from drake_push.cli import main as campaign_main
from drake_push.cli.campaign import register as register_campaign_commands
from drake_push.cli.campaign import specs_from_args
from drake_push.experiments.campaign import (
    CampaignFile,
    load_campaign_file,
    run_campaign,
    summary_markdown,
)
from drake_push.allocator import ALLOCATOR_VARIABLE, preload_library
from drake_push.experiments.executors import (
    ProcessExecutor,
    RayExecutor,
    SerialExecutor,
    run_spec,
    run_spec_safely,
)
from drake_push.experiments.paper import (
    NEAR_VAL_TARGETS,
    NT_TARGETS,
    PRESETS,
    RECORD_SYSTEM,
    TT_TARGETS,
    VAL_TARGETS,
    preset_specs,
)
from drake_push.experiments.spec import TrialSpec, grid_specs
from drake_push.station.overrides import apply_overrides
from drake_push.experiments.store import (
    TrialStore,
    load_campaign,
    load_trial,
    read_manifest,
    read_trial,
)
from drake_push.station.config import load_system_config
from drake_push.experiments.summary import TrialSummary, summary_from_dict

FAST = (("trial.max_time", 3.0),)


def fast_spec(obj="box", friction="mu1", target=(2.0, 2.0), seed=0, overrides=FAST):
    return TrialSpec("tactile", obj, friction, target, seed, overrides)


def cli_args(out, *extra, max_time="3", targets="2,2;-2,0;0,2", objects="box,cylinder"):
    return ["campaign", "--system", "tactile", "--objects", objects, "--frictions", "mu1,mu2",
            "--targets", targets, "--max-time", max_time, "--out", str(out), "--no-progress",
            *extra]


def expected_keys(out, **kwargs):
    """The keys of the campaign `cli_args(out, **kwargs)` describes."""
    parser = argparse.ArgumentParser()
    register_campaign_commands(parser.add_subparsers(dest="command"))
    return {s.key for s in specs_from_args(parser.parse_args(cli_args(out, **kwargs)))}


def assert_each_trial_once(out, keys):
    files = sorted(p.stem for p in (Path(out) / "trials").iterdir())
    assert files == sorted(keys), "every trial exactly one file, no temporaries"
    manifest = [entry["key"] for entry in read_manifest(out)]
    assert sorted(manifest) == sorted(keys), "every trial exactly one manifest line"
    lines = (Path(out) / "manifest.jsonl").read_text().splitlines()
    assert len(lines) == len(keys)
    # strict JSON: the skin's missing estimate figures are null, read back as NaN
    assert all(strict_loads(line)["summary"]["l_rmse"] is None for line in lines)
    assert all(math.isnan(s.l_rmse) for _, s in load_campaign(out))
    assert sorted(spec.key for spec, _ in load_campaign(out)) == sorted(keys)


# ---------------------------------------------------------------- specs

def test_summaries_are_strict_json_and_nulls_read_back_as_nan():
    nan, inf = float("nan"), float("inf")
    summary = TrialSummary("tactile", "box", [0.3, nan], [1.0, 0.0], False, "timeout", nan,
                           nan, 0.1, 0.0, 3.0, 1.0, inf, l_rmse=nan)
    data = strict_loads(summary.to_json())  # would raise on NaN or Infinity
    assert data["min_distance"] is None and data["real_time_factor"] is None
    assert data["friction"] == [0.3, None] and data["success_estimated"] is None
    back = summary_from_dict(data)
    assert math.isnan(back.min_distance) and math.isnan(back.friction[1])
    assert math.isnan(back.real_time_factor) and math.isnan(back.l_rmse)
    assert back.mean_abs_l == 0.1 and back.success_estimated is None
    # records written before (Python's NaN) still read
    old = json.loads(json.dumps(dataclasses.asdict(summary), allow_nan=True))
    assert math.isnan(summary_from_dict(old).min_distance)




def test_spec_hash_json_round_trip_and_stable_key():
    spec = fast_spec(target=(2, -1), overrides=(("trial.max_time", 3),
                                                 ("world.placement.lateral", 0.05)))
    assert spec.target == (2.0, -1.0) and spec.overrides[0] == ("trial.max_time", 3.0)
    same = fast_spec(target=[2.0, -1.0], overrides=[["trial.max_time", 3.0],
                                                      ["world.placement.lateral", 0.05]])
    assert spec == same and hash(spec) == hash(same) and len({spec, same}) == 1
    assert spec.key == same.key and len(spec.key) == 16 and int(spec.key, 16) >= 0
    assert TrialSpec.from_json(spec.to_json()) == spec
    assert TrialSpec.from_dict(json.loads(json.dumps(spec.to_dict()))).key == spec.key
    # the key is part of the on-disk format: it must not change between versions
    assert TrialSpec("tactile", "box", "mu1", (2.0, 2.0)).key == "3ffbd0f1716d1816"
    assert spec.key != fast_spec(target=(2, -1), seed=1).key
    assert spec.name == ("tactile box mu1 (2, -1) [trial.max_time=3.0, "
                         "world.placement.lateral=0.05]")


@pytest.mark.parametrize("overrides, message", [
    ((("trial.max_tme", 3.0),), "invalid override path 'trial.max_tme': SystemConfig.trial has "
                                "no field 'max_tme'"),
    ((("world.plant.time_stepp", 0.01),), "'world.plant.time_stepp'"),
    ((("world.friction", 0.3),), "'world.friction' is a section"),
    ((("trial.max_time.x", 1.0),), "SystemConfig.trial.max_time is a value"),
    ((("trial.max_time", "long"),), "override trial.max_time='long': expected a number"),
    ((("rps.adaptive", 1),), "override rps.adaptive=1: expected true or false"),
    ((("", 1.0),), "override path must be a dotted field name"),
    ((("trial.max_time",),), "each override must be a (dotted.path, value) pair"),
])
def test_bad_overrides_name_the_path(overrides, message):
    with pytest.raises(ValueError, match=None) as info:
        fast_spec(overrides=overrides)
    assert message in str(info.value)


@pytest.mark.parametrize("field, value", [("system", ""), ("target", (1.0,)),
                                          ("target", (math.nan, 0.0)), ("seed", 1.5)])
def test_bad_spec_fields(field, value):
    data = fast_spec().to_dict() | {field: value}
    with pytest.raises(ValueError, match=f"TrialSpec.{field}"):
        TrialSpec.from_dict(data)


def test_apply_overrides_copies_and_converts():
    config = load_system_config("tactile")
    changed = apply_overrides(config, [("trial.max_time", 60), ("world.plant.time_step", 0.005),
                                       ("world.placement.lateral", 0.05), ("rps.adaptive", False)])
    assert changed.trial.max_time == 60.0 and isinstance(changed.trial.max_time, float)
    assert changed.world.plant.time_step == 0.005 and changed.world.placement.lateral == 0.05
    assert changed.rps.adaptive is False
    assert config.trial.max_time == 300.0 and config.world.plant.time_step == 0.01


# ---------------------------------------------------------------- presets


def test_presets_counts_targets_and_systems():
    counts = {"paper-train": 156, "paper-val": 36, "paper-tt": 144, "paper-nt": 72,
              "paper-near-val": 48}
    family = {"family-train", "family-val", "family-test", "family-novel"}
    assert set(PRESETS) == set(counts) | family  # the family's: tests/test_family_presets.py
    for name, count in counts.items():
        specs = preset_specs(name, system="lidar")
        assert len(specs) == count and len({s.key for s in specs}) == count
        assert {s.system for s in specs} == {"lidar"}
        assert {s.object for s in specs} == {"box", "cylinder", "nonuniform_box"}
        assert {s.friction for s in specs} == {"mu1", "mu2"}
    assert {s.system for s in preset_specs("paper-train")} == {RECORD_SYSTEM}
    assert {s.system for s in preset_specs("paper-val")} == {RECORD_SYSTEM}
    for name in ("paper-tt", "paper-nt", "paper-near-val"):
        with pytest.raises(ValueError, match="needs a system"):
            preset_specs(name)

    grid = {(x, y) for x in range(-2, 3) for y in range(-2, 3)} - {(0, 0)}
    assert set(TT_TARGETS) == grid and len(TT_TARGETS) == 24
    assert set(VAL_TARGETS) == {(3, 3), (3, -3), (-3, 3), (-3, -3), (0, 3), (0, -3)}
    assert len(set(NT_TARGETS)) == 12
    assert not set(NT_TARGETS) & (set(TT_TARGETS) | set(VAL_TARGETS))
    assert np.allclose(np.hypot(*np.array(NT_TARGETS).T), 2.5, atol=1e-3)
    near = np.array(NEAR_VAL_TARGETS)
    assert len(set(NEAR_VAL_TARGETS)) == 8
    assert not set(NEAR_VAL_TARGETS) & (set(TT_TARGETS) | set(VAL_TARGETS) | set(NT_TARGETS))
    assert np.allclose(np.hypot(*near.T), 1.25, atol=1e-3)
    # 22.5° off the axes and diagonals: between the TT grid's near targets, one per octant
    angles = np.sort(np.degrees(np.arctan2(near[:, 1], near[:, 0])) % 360)
    assert np.allclose(angles, 22.5 + 45 * np.arange(8), atol=0.1)

    train = preset_specs("paper-train")
    contact = [s for s in train if not s.overrides]
    assert len(contact) == 144 and {s.target for s in contact} == set(TT_TARGETS)
    away = [s for s in train if s.overrides]
    assert len(away) == 12
    laterals = sorted(dict(s.overrides)["world.placement.lateral"] for s in away)
    assert laterals == [-1.0] * 6 + [1.0] * 6
    assert {s.target for s in away} == {(-2.0, 0.0)}
    assert {s.target for s in preset_specs("paper-val")} == set(VAL_TARGETS)
    assert {s.target for s in preset_specs("paper-tt", "x")} == set(TT_TARGETS)
    assert {s.target for s in preset_specs("paper-nt", "x")} == set(NT_TARGETS)
    assert {s.target for s in preset_specs("paper-near-val", "x")} == set(NEAR_VAL_TARGETS)


def test_no_contact_trial_never_touches_the_object():
    spec = preset_specs("paper-train", system="tactile")[-1]
    spec = TrialSpec(spec.system, "cylinder", "mu2", spec.target, 0,
                     spec.overrides + (("trial.max_time", 60.0),))
    result = run_spec(spec)
    assert result.summary.end_reason == "timeout"
    assert np.all(result.series["contact"][:, 0] == 0)
    assert result.series["base_pose"][-1, 0] == pytest.approx(0.6, abs=0.02)


def test_campaign_file_yaml(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("system: tactile\nobjects: [box]\nfrictions: [mu1, '0.3,0.4']\n"
                    "targets: [[2, 2], [-2, 0]]\nseeds: [0, 1]\n"
                    "overrides: {trial.max_time: 60, world.placement.lateral: 0.05}\n")
    specs = load_campaign_file(path)
    assert len(specs) == 1 * 2 * 2 * 2
    assert specs[0] == TrialSpec("tactile", "box", "mu1", (2.0, 2.0), 0,
                                 (("trial.max_time", 60.0), ("world.placement.lateral", 0.05)))
    assert {s.system for s in load_campaign_file(path, system="lidar")} == {"lidar"}
    assert CampaignFile().objects == ["box", "cylinder", "nonuniform_box"]
    bad = tmp_path / "bad.yaml"
    bad.write_text("system: tactile\ntargetz: [[1, 2]]\n")
    with pytest.raises(ValueError, match="invalid campaign file .*targetz"):
        load_campaign_file(bad)
    bad.write_text("system: tactile\ntargets: [[1, 2]]\noverrides: {trial.max_tme: 3}\n")
    with pytest.raises(ValueError, match="trial.max_tme"):
        load_campaign_file(bad)


@pytest.mark.parametrize("arguments, message", [
    (["campaign", "--system", "tactile", "--campaign", "paper-xx"], "unknown campaign 'paper-xx'"),
    (["campaign", "--campaign", "paper-tt"], "campaign 'paper-tt' needs a system"),
    (["campaign", "--system", "tactile"], "a custom grid needs --targets"),
    (["campaign", "--targets", "2,2"], "a custom grid needs --system"),
    (["campaign", "--system", "tactile", "--targets", "2;1,1"], "invalid target '2'"),
    (["campaign", "--system", "tactile", "--targets", "2,2", "--frictions", "mu1,0.3"],
     "numbers must come in pairs"),
    (["campaign", "--system", "tactile", "--targets", "2,2", "--override", "trial.max_tme=3"],
     "'trial.max_tme'"),
    (["campaign", "--system", "tactile", "--targets", "2,2", "--override", "max_time"],
     "override must be PATH=VALUE"),
    (["collect", "--campaign", "paper-train", "--targets", "2,2"], "unrecognized arguments"),
    (["campaign", "--system", "tactile", "--campaign", "paper-val", "--targets", "2,2"],
     "cannot be combined with --campaign"),
    (["campaign", "--system", "tactile", "--targets", "2,2", "--executor", "serial",
      "--address", "x:1"], "--address is for the ray executor"),
    (["collect", "--campaign", "paper-val", "--system", "tactile_nonexistent"],
     "unknown system 'tactile_nonexistent'"),
])
def test_cli_bad_input_gives_one_clear_error(arguments, message, capsys, tmp_path):
    with pytest.raises(SystemExit) as info:
        campaign_main(arguments + ["--out", str(tmp_path / "out")])
    assert info.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert message in error[-1]
    assert not (tmp_path / "out" / "trials").exists()


# ---------------------------------------------------------------- running and storing


def test_failing_trials_are_recorded_and_the_others_finish(tmp_path, capsys):
    good = [fast_spec(), fast_spec("cylinder", "mu2", (-2.0, 0.0))]
    missing = fast_spec(obj=str(tmp_path / "no_such_object.urdf"))
    raising = fast_spec(overrides=(("trial.max_time", -1.0),))
    report = run_campaign([good[0], missing, raising, good[1]], tmp_path, SerialExecutor(),
                          progress=False)
    assert (report.total, report.ran, report.finished, report.errors) == (4, 4, 4, 2)
    records = TrialStore(tmp_path).records()
    assert "ValueError: object model file" in records[missing.key].summary.error
    assert "trial.max_time must be a positive number" in records[raising.key].summary.error
    for spec in (missing, raising):
        result = load_trial(records[spec.key].path)
        assert result.summary.end_reason == "error" and not result.summary.success
        assert result.series == {}
    for spec in good:
        assert records[spec.key].summary.end_reason == "timeout"
        assert len(load_trial(records[spec.key].path).series["time"]) == 31
    summary = (tmp_path / "summary.md").read_text()
    assert "## Errors" in summary and missing.key in summary
    assert "| no_such_object | 0/1 |" in summary

    again = run_campaign([good[0], missing, raising, good[1]], tmp_path, SerialExecutor(),
                         progress=False)
    assert (again.skipped, again.ran) == (4, 0)
    retried = run_campaign([good[0], missing, raising, good[1]], tmp_path, SerialExecutor(),
                           progress=False, retry_errors=True)
    assert (retried.skipped, retried.ran, retried.errors) == (2, 2, 2)
    assert_each_trial_once(tmp_path, {s.key for s in good + [missing, raising]})


def test_run_spec_safely_turns_a_bad_system_into_an_error():
    result = run_spec_safely(TrialSpec("tactile_nonexistent", "box", "mu7", (1.0, 1.0)))
    assert result.summary.end_reason == "error"
    assert result.summary.error.startswith("ValueError: unknown system 'tactile_nonexistent'")
    assert all(math.isnan(v) for v in result.summary.friction)


def test_serial_and_process_executors_give_the_same_series(tmp_path):
    specs = [fast_spec(target=(2.0, -1.0)), fast_spec("nonuniform_box", "mu2", (-1.0, 2.0))]
    results = {}
    for executor in (SerialExecutor(), ProcessExecutor(workers=2)):
        out = tmp_path / executor.name
        run_campaign(specs, out, executor, progress=False)
        results[executor.name] = {spec.key: load_trial(TrialStore(out).trial_path(spec.key))
                                  for spec in specs}
    direct = run_spec(specs[0])
    for spec in specs:
        serial, process = results["serial"][spec.key], results["process"][spec.key]
        assert set(serial.series) == set(process.series) and "taxels" in serial.series
        for name in serial.series:
            assert np.array_equal(serial.series[name], process.series[name], equal_nan=True)
    for name, values in direct.series.items():
        assert np.array_equal(values, results["serial"][specs[0].key].series[name],
                              equal_nan=True)
    assert results["serial"][specs[0].key].summary.min_distance == direct.summary.min_distance


def _crash_on_seed_7(spec):
    """Kills its own worker process for seed 7 (a trial that crashes the simulator)."""
    if spec.seed == 7:
        os.kill(os.getpid(), signal.SIGKILL)
    return run_spec_safely(spec)


def _runs_on_tcmalloc(spec):
    """Whether this worker process has tcmalloc mapped."""
    return "tcmalloc" in Path("/proc/self/maps").read_text()


def test_workers_run_on_tcmalloc_unless_told_otherwise(monkeypatch):
    """make setup installs Debian's libtcmalloc-minimal4; the pool preloads it into its workers
    (the parent process is untouched) unless DRAKE_PUSH_ALLOCATOR=system or LD_PRELOAD is set."""
    monkeypatch.delenv("LD_PRELOAD", raising=False)
    monkeypatch.delenv(ALLOCATOR_VARIABLE, raising=False)
    assert preload_library() is not None, "libtcmalloc-minimal4 is missing: run make setup"
    for choice, expected in ((None, True), ("system", False), ("tcmalloc", True)):
        if choice is not None:
            monkeypatch.setenv(ALLOCATOR_VARIABLE, choice)
        results = []
        ProcessExecutor(workers=1, function=_runs_on_tcmalloc).run(
            [fast_spec()], lambda spec, result: results.append(result))
        assert results == [expected], choice
        assert "LD_PRELOAD" not in os.environ
    monkeypatch.setenv(ALLOCATOR_VARIABLE, "jemalloc")
    with pytest.raises(ValueError, match="DRAKE_PUSH_ALLOCATOR must be one of"):
        preload_library()


def test_a_trial_that_kills_its_worker_is_recorded_and_the_others_finish(tmp_path):
    specs = [fast_spec(seed=s) for s in (0, 7, 1, 2)]
    executor = ProcessExecutor(workers=2, max_crashes=2, function=_crash_on_seed_7)
    report = run_campaign(specs, tmp_path, executor, progress=False)
    assert (report.finished, report.errors) == (4, 1)
    records = TrialStore(tmp_path).records()
    assert records[specs[1].key].summary.error.startswith("WorkerDied: the worker process died")
    assert all(records[s.key].summary.end_reason == "timeout" for s in specs if s.seed != 7)
    assert_each_trial_once(tmp_path, {s.key for s in specs})


_POOL_SCRIPT = """
import sys
from drake_push.experiments.executors import ProcessExecutor, WorkerStartError

def run():
    results = []
    try:
        ProcessExecutor(workers=2, function=str.upper).run(
            ["a", "b", "c"], lambda spec, result: results.append(result))
    except WorkerStartError as error:
        print("WorkerStartError:", error)
        sys.exit(3)
    print(sorted(results))
"""


@pytest.mark.parametrize("script_kind", ["guarded", "unguarded", "stdin"])
def test_a_script_that_cannot_start_its_pool_gets_the_reason_not_dead_trials(tmp_path,
                                                                             script_kind):
    """Spawned workers import the script that started them. Unguarded, each worker starts the
    pool again; from standard input, there is no script to import. Either way every worker dies
    before it is ready: the pool raises at once and says what to do, rather than recording every
    trial as 'WorkerDied'."""
    guarded = 'if __name__ == "__main__":\n    run()\n'
    source = _POOL_SCRIPT + (guarded if script_kind != "unguarded" else "run()\n")
    script = tmp_path / "campaign_script.py"
    script.write_text(source)
    command = [sys.executable, "-" if script_kind == "stdin" else str(script)]
    process = subprocess.run(command, capture_output=True, text=True, timeout=120, cwd=tmp_path,
                             input=source if script_kind == "stdin" else None)
    if script_kind == "guarded":
        assert process.returncode == 0, process.stderr
        assert process.stdout.strip() == "['A', 'B', 'C']"
        return
    assert process.returncode == 3, process.stderr
    assert "die as they start (exit code 1)" in process.stdout
    assert 'if __name__ == "__main__":' in process.stdout
    assert "standard input cannot be imported" in process.stdout
    workers_error = {"unguarded": "bootstrapping phase", "stdin": "<stdin>"}[script_kind]
    assert workers_error in process.stderr  # the workers' own error


def test_store_tolerates_a_truncated_manifest_and_stale_temporaries(tmp_path):
    specs = [fast_spec(), fast_spec(target=(0.0, 2.0))]
    run_campaign(specs, tmp_path, SerialExecutor(), progress=False)
    manifest = tmp_path / "manifest.jsonl"
    full = manifest.read_text()
    manifest.write_text(full + full.splitlines()[0][:57])  # a kill mid-append
    (tmp_path / "trials" / ".deadbeef.tmp123.npz").write_bytes(b"PK\x03\x04partial")
    assert [e["key"] for e in read_manifest(tmp_path)] == [e["key"] for e in
                                                           map(json.loads, full.splitlines())]
    assert len(load_campaign(tmp_path)) == 2
    (tmp_path / "trials" / f"{specs[1].key}.npz").unlink()  # the index must follow the files
    report = run_campaign(specs, tmp_path, SerialExecutor(), progress=False)
    assert report.ran == 1 and any("rebuilt manifest.jsonl" in r for r in report.repairs)
    assert any("removed the partial file" in r for r in report.repairs)
    assert_each_trial_once(tmp_path, {s.key for s in specs})
    spec, result = read_trial(TrialStore(tmp_path).trial_path(specs[0].key))
    assert spec == specs[0] and result.summary.target == [2.0, 2.0]
    # killed between the trial file and its manifest line: indexed again, not run again
    manifest.write_text(manifest.read_text().splitlines(keepends=True)[0])
    report = run_campaign(specs, tmp_path, SerialExecutor(), progress=False)
    assert report.ran == 0 and any("rebuilt manifest.jsonl" in r for r in report.repairs)
    assert_each_trial_once(tmp_path, {s.key for s in specs})
    with pytest.raises(ValueError, match="not a readable trial file"):
        (tmp_path / "junk.npz").write_bytes(b"junk")
        load_trial(tmp_path / "junk.npz")


def test_one_writer_per_folder(tmp_path):
    with TrialStore(tmp_path).lock():
        with pytest.raises(ValueError, match="another campaign is writing to"):
            run_campaign([fast_spec()], tmp_path, SerialExecutor(), progress=False)


def test_cli_prints_and_saves_the_summary(tmp_path, capsys):
    assert campaign_main(cli_args(tmp_path, "--executor", "serial", objects="box",
                                  targets="2,2;0,2")) == 0
    out = capsys.readouterr().out
    assert "| object | mu1 | mu2 | total |" in out and "| box | 0/2 | 0/2 | 0/4 |" in out
    assert "4 trials run, 0 already in" in out
    assert (tmp_path / "summary.md").read_text().strip() in out
    assert campaign_main(cli_args(tmp_path, "--executor", "serial", objects="box",
                                  targets="2,2;0,2")) == 0
    assert "0 trials run, 4 already in" in capsys.readouterr().out


# ---------------------------------------------------------------- kills


def _children(pid: int) -> dict[int, str]:
    """pid → command line of the live child processes of `pid`."""
    children = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmdline = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, IndexError):
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            children[int(stat.parent.name)] = cmdline
    return children


def _start_campaign(out):
    command = [sys.executable, "-m", "drake_push.cli",
               *cli_args(out, "--workers", "2", max_time="10")]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    deadline = time.monotonic() + 60
    while not list((Path(out) / "trials").glob("[!.]*.npz")):
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "no trial finished within 60 s"
        time.sleep(0.02)
    return process, command


def _wait_gone(pids, timeout=10.0):
    deadline = time.monotonic() + timeout
    while any(Path(f"/proc/{pid}").exists() and "Z" not in _state(pid) for pid in pids):
        assert time.monotonic() < deadline, f"processes {pids} still alive"
        time.sleep(0.05)


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_resume_after_sigkill_of_the_campaign(tmp_path):
    process, command = _start_campaign(tmp_path)
    workers = [p for p, cmd in _children(process.pid).items() if "spawn_main" in cmd]
    assert len(workers) == 2
    process.kill()
    process.wait()
    _wait_gone(workers)  # orphaned workers stop on their own
    keys = expected_keys(tmp_path, max_time="10")
    stored = list((tmp_path / "trials").glob("[!.]*.npz"))
    assert 1 <= len(stored) < len(keys), "the kill must land mid-campaign"
    assert len(load_campaign(tmp_path)) == len(stored)

    rerun = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{len(keys) - len(stored)} trials run, {len(stored)} already in" in rerun.stdout
    assert_each_trial_once(tmp_path, keys)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
def test_sigkill_of_a_worker_is_survived(tmp_path):
    process, command = _start_campaign(tmp_path)
    workers = [p for p, cmd in _children(process.pid).items() if "spawn_main" in cmd]
    os.kill(workers[0], signal.SIGKILL)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 0, stderr
    keys = expected_keys(tmp_path, max_time="10")
    assert_each_trial_once(tmp_path, keys)
    assert all(s.end_reason != "error" for _, s in load_campaign(tmp_path))
    rerun = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0 and f"0 trials run, {len(keys)} already in" in rerun.stdout
    assert_each_trial_once(tmp_path, keys)


# ---------------------------------------------------------------- ray


def test_ray_executor_on_a_local_instance(tmp_path):
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'drake-push[ray]')")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             _node_ip_address="127.0.0.1")
    try:
        specs = [fast_spec(target=(2.0, -1.0)), fast_spec("cylinder", "mu2"),
                 fast_spec(obj=str(tmp_path / "missing.urdf"))]
        report = run_campaign(specs, tmp_path / "ray", RayExecutor(), progress=False)
    finally:
        ray.shutdown()
    assert (report.finished, report.errors) == (3, 1)
    assert_each_trial_once(tmp_path / "ray", {s.key for s in specs})
    serial = run_spec(specs[0])
    stored = load_trial(TrialStore(tmp_path / "ray").trial_path(specs[0].key))
    for name, values in serial.series.items():
        assert np.array_equal(values, stored.series[name], equal_nan=True)


def test_grid_specs_needs_every_axis():
    with pytest.raises(ValueError, match="at least one of targets"):
        grid_specs("tactile", ["box"], ["mu1"], [])


def test_summary_gives_both_verdicts_where_a_cpm_drove():
    def summary(obj, friction, success, estimated):
        return TrialSummary(system="lidar", object=obj, friction=[0.3, 0.35], target=[2.5, 0.0],
                            success=success, end_reason="stopped" if estimated else "timeout",
                            min_distance=0.06, min_distance_time=50.0, mean_abs_l=0.05,
                            swept_angle_norm=0.01, sim_time=60.0, wall_time=6.0,
                            real_time_factor=10.0, success_estimated=estimated)

    # box mu1: stopped with the true point in (1) and out of range (2); cylinder mu2: stopped
    # short (3) and timed out (4): 1/4 true successes, 3/4 by the estimate.
    rows = [("box", "mu1", True, True), ("box", "mu1", False, True),
            ("cylinder", "mu2", False, True), ("cylinder", "mu2", False, False)]
    finished = [(TrialSpec("lidar", o, f, (2.5, float(i))), summary(o, f, s, e))
                for i, (o, f, s, e) in enumerate(rows)]
    text = summary_markdown(finished)
    assert text.startswith("# Campaign summary: 4/4 trials finished, 1 successes (25.00 %) by "
                           "the true contact point; 3 (75.00 %) by the estimated one, 0 errors")
    true_table, estimated_table = text.split("Success by the estimated contact point")
    assert "| box | 1/2 |  | 1/2 |" in true_table and "| cylinder |  | 0/2 | 0/2 |" in true_table
    assert "| box | 2/2 |  | 2/2 |" in estimated_table
    assert "| total | 2/2 | 1/2 | 3/4 (75.00 %) |" in estimated_table
    # The skin's own verdicts agree: one table, as before.
    skin = [(spec, dataclasses.replace(s, success_estimated=s.success)) for spec, s in finished]
    assert "estimated" not in summary_markdown(skin)


def test_limit_runs_the_first_trials_of_the_campaign(tmp_path):
    """--limit N keeps the first N specs in the campaign's order (so a larger N extends the
    same folder), and a family preset's first N cycle through its classes."""
    full = [s.key for s in _parsed_specs(cli_args(tmp_path))]
    assert len(full) == 12
    assert [s.key for s in _parsed_specs(cli_args(tmp_path, "--limit", "5"))] == full[:5]
    assert [s.key for s in _parsed_specs(cli_args(tmp_path, "--limit", "50"))] == full
    family = _parsed_specs(["campaign", "--system", "lidar", "--campaign", "family-test",
                            "--out", str(tmp_path), "--limit", "6"])
    assert len(family) == 6
    assert len({Path(s.object).stem.split("_", 2)[2] for s in family}) == 4  # 4 test classes
    with pytest.raises(SystemExit):
        _parsed_specs(cli_args(tmp_path, "--limit", "0"))


def _parsed_specs(argv):
    parser = argparse.ArgumentParser()
    register_campaign_commands(parser.add_subparsers(dest="command"))
    return specs_from_args(parser.parse_args(argv))
