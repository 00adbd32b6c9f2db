"""Bad input at every boundary (issue 7): each case is one ValueError (or the CLI's one line and
exit code 2) naming the bad value or field, or a documented degraded result. Cases already
covered elsewhere (grep tests/ for pytest.raises) are not repeated here."""

import json
import math

import numpy as np
import pytest

from drake_push.cli import main
from drake_push.experiments.campaign import load_campaign_file
from drake_push.experiments.executors import error_result
from drake_push.experiments.spec import TrialSpec
from drake_push.experiments.store import TrialStore, read_manifest, read_trial, write_trial
from drake_push.station.builder import build_system
from drake_push.station.config import SystemConfig, load_system_config
from drake_push.experiments.trial import run_trial
from drake_push.perception.checkpoint import CheckpointError, load_cpm, save_cpm
from drake_push.perception.cpm_system import ContactPerceptionModule
from drake_push.perception.dataset import build_windows, load_dataset
from drake_push.perception.models import (
    ContactLocationEstimator,
    ContactTypeEstimator,
    CpmModel,
    DescriptorSpec,
    MinMaxScaler,
    predict_windows,
)
from drake_push.sensing.descriptor import (
    DescriptorConfig,
    edge_descriptor,
    proximity_descriptor,
    roi_filter,
    voxel_occupancy,
)

import torch  # noqa: E402  (after pydrake)


def cli_error(capsys, *arguments) -> str:
    """Runs the drake-push CLI in this process; asserts exit code 2 with one error line and no
    traceback, and returns that line."""
    with pytest.raises(SystemExit) as info:
        main(list(arguments))
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert lines[-1].startswith("drake-push") and "error:" in lines[-1]
    return lines[-1]


# ---------------------------------------------------------------- system YAML files

SYSTEM_YAML = [
    ("max_time_string", 'trial: {max_time: "abc"}', r"trial\.max_time must be a number, got 'abc'"),
    ("max_time_list", "trial: {max_time: [1, 2]}",
     r"trial\.max_time must be a number, got \[1, 2\]"),
    ("max_time_bool", "trial: {max_time: true}", r"trial\.max_time must be a number, got True"),
    ("max_time_nan", "trial: {max_time: .nan}",
     r"trial\.max_time must be a positive number, got nan"),
    ("section_scalar", "trial: 5",
     r"trial must be a mapping of TrialLimits fields \(max_time, .*\), got 5"),
    ("root_list", "- 1\n- 2", r"expected a mapping of SystemConfig fields .*, got \[1, 2\]"),
    ("empty_file", "# nothing\n",
     r"expected a mapping of SystemConfig fields .*, got an empty file"),
    ("bool_string", "record_sensors: yes please",
     r"record_sensors must be true or false, got 'yes please'"),
    ("time_step_negative", "world: {plant: {time_step: -0.01}}",
     r"plant\.time_step must be in \(0, 0\.05\] s \(a discrete plant\), got -0\.01"),
    ("time_step_string", "world: {plant: {time_step: fast}}",
     r"world\.plant\.time_step must be a number, got 'fast'"),
    ("plant_unknown_key", "world: {plant: {time_stepp: 0.01}}",
     r"unknown key world\.plant\.time_stepp \(known in MultibodyPlantConfig: time_step"),
    ("contact_model", "world: {plant: {contact_model: magic}}",
     r"plant\.contact_model must be one of \(.*\), got 'magic'"),
    # Drake's point contact model ran, with a skin that never saw a contact (nan results).
    ("point_contact_model", "world: {plant: {contact_model: point}}",
     r"plant\.contact_model must be one of \('hydroelastic_with_fallback', 'hydroelastic'\) "
     r"\(the tactile skin reads hydroelastic contact surfaces\), got 'point'"),
    ("contact_surface", "world: {plant: {contact_surface_representation: magic}}",
     r"plant\.contact_surface_representation must be one of \(.*\), got 'magic'"),
    ("penetration_allowance", "world: {plant: {penetration_allowance: 0.0}}",
     r"plant\.penetration_allowance must be > 0, got 0\.0"),
    ("stiction_tolerance", "world: {plant: {stiction_tolerance: -1.0}}",
     r"plant\.stiction_tolerance must be > 0, got -1\.0"),
    ("sap_threshold", "world: {plant: {sap_near_rigid_threshold: -1.0}}",
     r"plant\.sap_near_rigid_threshold must be >= 0, got -1\.0"),
    ("tactile_period_negative", "tactile: {period: -0.1}",
     r"tactile\.period must be a positive number, got -0\.1"),
    ("control_period_negative", "rps: {control_period: -0.1}",
     r"RpsParams\.control_period = -0\.1: expected > 0"),
    ("lidar_period_negative", "record_sensors: true\nsensors: {lidar: {period: -0.1}}",
     r"lidar\.period must be > 0 s, got -0\.1"),
    ("inverted_roi", "record_sensors: true\nsensors: {descriptor: {x_min: 0.7}}",
     r"DescriptorConfig\.x_min must be < x_max, got x_min=0\.7 and x_max=0\.62"),
    ("unknown_object", "world: {object: nope}", r"unknown object 'nope': expected one of"),
    ("missing_model", "world: {object: missing.urdf}",
     r"object model file 'missing\.urdf' does not exist"),
]


@pytest.mark.parametrize("text, message", [case[1:] for case in SYSTEM_YAML],
                         ids=[case[0] for case in SYSTEM_YAML])
def test_bad_system_yaml(tmp_path, text, message):
    """Before: wrong types named no field, `trial: 5` was an AssertionError, a bad
    contact_model a RuntimeError from Drake, a non-positive stiction_tolerance or a negative
    sap_near_rigid_threshold aborted the process inside Drake."""
    path = tmp_path / "system.yaml"
    path.write_text(text + "\n")
    with pytest.raises(ValueError, match=message):
        load_system_config(path)


# ---------------------------------------------------------------- campaign YAML files

CAMPAIGN_YAML = [
    ("objects_string", "objects: box", r"objects must be a list, got 'box'"),
    ("frictions_string", "frictions: mu1", r"frictions must be a list, got 'mu1'"),
    ("target_flat", "targets: [1, 2]", r"each target must be \[x, y\] \(two numbers, m\), got 1"),
    ("target_string", "targets: [[1, a]]", r"each target must be \[x, y\] .*got \[1, 'a'\]"),
    ("target_three", "targets: [[1, 2, 3]]", r"each target must be \[x, y\] .*got \[1, 2, 3\]"),
    ("target_nan", "targets: [[.nan, 1]]", r"TrialSpec\.target must be two finite numbers .*nan"),
    ("seed_float", "targets: [[1, 2]]\nseeds: [0.5]", r"seeds must be integers, got 0\.5"),
    ("override_list", "targets: [[1, 2]]\noverrides: {trial.max_time: [1]}",
     r"override trial\.max_time must be a number, true/false or a string, got \[1\]"),
]


@pytest.mark.parametrize("text, message", [case[1:] for case in CAMPAIGN_YAML],
                         ids=[case[0] for case in CAMPAIGN_YAML])
def test_bad_campaign_yaml(tmp_path, text, message):
    """Before: `objects: box` silently became the objects 'b', 'o', 'x'; the others named no
    field."""
    path = tmp_path / "campaign.yaml"
    path.write_text("system: tactile\n" + text + "\n")
    with pytest.raises(ValueError, match=message):
        load_campaign_file(path)


@pytest.mark.parametrize("text", ["- 1\n", ""], ids=["root_list", "empty_file"])
def test_campaign_yaml_that_is_not_a_mapping(tmp_path, text):
    path = tmp_path / "campaign.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"invalid campaign file .*campaign\.yaml: expected a "
                                         r"mapping of CampaignFile fields \(system, objects"):
        load_campaign_file(path)


# ---------------------------------------------------------------- object model files

def urdf(mass="3", geometry='<box size="0.4 0.4 0.4"/>',
         inertia='ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"') -> str:
    return (f'<?xml version="1.0"?><robot name="thing"><link name="thing"><inertial>'
            f'<mass value="{mass}"/><inertia {inertia}/></inertial><collision><geometry>'
            f'{geometry}</geometry></collision></link></robot>')


def sdf(mass="3", size="0.4 0.4 0.4") -> str:
    return (f'<?xml version="1.0"?><sdf version="1.7"><model name="thing"><link name="thing">'
            f'<inertial><mass>{mass}</mass><inertia><ixx>0.1</ixx><iyy>0.1</iyy><izz>0.1</izz>'
            f'</inertia></inertial><collision name="c"><geometry><box><size>{size}</size></box>'
            f'</geometry></collision></link></model></sdf>')


MODELS = [
    ("negative_mass", "urdf", urdf(mass="-3"), r"link 'thing' has mass -3\.0; expected a positive"),
    ("zero_mass", "urdf", urdf(mass="0"), r"link 'thing' has mass 0\.0; expected a positive"),
    ("nan_mass", "urdf", urdf(mass="nan"), r"link 'thing' has mass nan; expected a positive"),
    ("zero_size", "urdf", urdf(geometry='<box size="0 0.4 0.4"/>'),
     r"link 'thing' has a box with size 0\.0 0\.4 0\.4; expected positive numbers"),
    ("negative_size", "urdf", urdf(geometry='<box size="-0.4 0.4 0.4"/>'),
     r"has a box with size -0\.4 0\.4 0\.4"),
    ("negative_radius", "urdf", urdf(geometry='<cylinder radius="-0.2" length="0.5"/>'),
     r"has a cylinder with radius -0\.2"),
    ("impossible_inertia", "urdf",
     urdf(inertia='ixx="-1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"'),
     r"has an impossible inertia: principal moments \[-1\.0, 0\.1, 0\.1\]"),
    ("sdf_negative_mass", "sdf", sdf(mass="-2"), r"link 'thing' has mass -2\.0"),
    ("sdf_zero_size", "sdf", sdf(size="0.4 0 0.4"), r"has a box with size 0\.4 0\.0 0\.4"),
    ("malformed", "urdf", "<robot name='x'><link name='x'>\n",
     r"cannot load object model .*malformed\.urdf: .*Failed to parse XML"),
]


@pytest.mark.parametrize("suffix, text, message", [case[1:] for case in MODELS],
                         ids=[case[0] for case in MODELS])
def test_bad_object_model(tmp_path, suffix, text, message, request):
    """Before: Drake's parser only warned about a non-positive mass or an impossible inertia
    and silently pushed a 1 kg object, and a shape of non-positive size ended the process
    (SystemExit from inside pydrake)."""
    path = tmp_path / f"{request.node.callspec.id}.{suffix}"
    path.write_text(text)
    config = SystemConfig()
    config.world.object = str(path)
    with pytest.raises(ValueError, match=message):
        build_system(config, [1.0, 1.0])


def test_a_parser_exit_from_drake_is_one_clear_error(tmp_path, monkeypatch):
    """A failed check inside Drake's parser that check_model_file does not know (simulated by
    switching it off) is a ValueError, not the SystemExit pydrake raises."""
    import drake_push.sim.world as world

    monkeypatch.setattr(world, "check_model_file", lambda path: None)
    path = tmp_path / "flat.urdf"
    path.write_text(urdf(geometry='<box size="0 0.4 0.4"/>'))
    config = SystemConfig()
    config.world.object = str(path)
    with pytest.raises(ValueError, match=r"cannot load object model .*flat\.urdf: .*Box\(\).*"
                                         r"width = 0"):
        build_system(config, [1.0, 1.0])


# ---------------------------------------------------------------- targets

@pytest.mark.parametrize("target, shown", [("ab", "'ab'"), ({"x": 1}, r"\{'x': 1\}"),
                                           (None, "None"), (["a", 0], r"\['a', 0\]")])
def test_non_numeric_target(target, shown):
    """Before: numpy's "could not convert string to float" or a TypeError, naming no target."""
    with pytest.raises(ValueError, match=f"target must be two finite numbers .*, got {shown}"):
        build_system(SystemConfig(), target)


def test_run_trial_refuses_a_nan_target_before_simulating():
    with pytest.raises(ValueError, match=r"target must be two finite numbers .*got \[nan, 0\.0\]"):
        run_trial(SystemConfig(), [math.nan, 0.0])


# ---------------------------------------------------------------- the command line

def test_cli_run_bad_inputs(tmp_path, capsys):
    """`drake-push run`: each a one-line error and exit code 2 (before: a malformed system
    section, a bad contact_model and a zero-size object gave a traceback or exit code 1, a
    negative-mass object ran as 1 kg)."""
    (tmp_path / "neg.urdf").write_text(urdf(mass="-3"))
    (tmp_path / "flat.urdf").write_text(urdf(geometry='<box size="0 0.4 0.4"/>'))
    (tmp_path / "broken.urdf").write_text("<robot name='x'><link name='x'>\n")
    (tmp_path / "section.yaml").write_text("trial: 5\n")
    (tmp_path / "model.yaml").write_text("world: {plant: {contact_model: magic}}\n")
    (tmp_path / "abc.yaml").write_text('trial: {max_time: "abc"}\n')
    cases = [
        (["--object", str(tmp_path / "missing.urdf")], "missing.urdf' does not exist"),
        (["--object", str(tmp_path / "broken.urdf")], "cannot load object model"),
        (["--object", str(tmp_path / "neg.urdf")], "link 'thing' has mass -3.0"),
        (["--object", str(tmp_path / "flat.urdf")], "has a box with size 0.0 0.4 0.4"),
        (["--target", "inf", "0"], "argument --target: expected a finite number, got 'inf'"),
        (["--system", str(tmp_path / "section.yaml")], "trial must be a mapping of TrialLimits"),
        (["--system", str(tmp_path / "model.yaml")], "plant.contact_model must be one of"),
        (["--system", str(tmp_path / "abc.yaml")], "trial.max_time must be a number, got 'abc'"),
    ]
    for arguments, message in cases:
        assert message in cli_error(capsys, "run", *arguments), arguments


def test_cli_campaign_bad_inputs(tmp_path, capsys):
    """`drake-push campaign`: a bad object, friction set or override value is one error before
    anything runs (before: every trial was recorded as an error and the exit code was 1)."""
    (tmp_path / "objects.yaml").write_text("system: tactile\nobjects: box\ntargets: [[1, 1]]\n")
    grid = ["campaign", "--system", "tactile", "--targets", "1,1", "--executor", "serial",
            "--no-progress", "--out", str(tmp_path / "out")]
    cases = [
        (["--objects", "nope", "--frictions", "mu1"],
         "trial tactile nope mu1 (1, 1): unknown object 'nope'"),
        (["--objects", "box", "--frictions", "mu7"], "unknown friction set 'mu7'"),
        (["--objects", "box", "--frictions", "mu1", "--override", "trial.max_time=-5"],
         "[trial.max_time=-5.0]: trial.max_time must be a positive number, got -5.0"),
        (["--objects", "box", "--frictions", "mu1", "--override", "world.plant.time_step=0"],
         "plant.time_step must be in (0, 0.05] s (a discrete plant), got 0.0"),
    ]
    for arguments, message in cases:
        assert message in cli_error(capsys, *grid, *arguments), arguments
    line = cli_error(capsys, "campaign", "--campaign", str(tmp_path / "objects.yaml"),
                     "--out", str(tmp_path / "out"))
    assert "objects must be a list, got 'box'" in line
    assert not (tmp_path / "out" / "trials").exists()


def test_cli_train_on_a_random_file(tmp_path, capsys):
    """Before: numpy's "contains pickled (object) data ... allow_pickle", naming no file."""
    data = tmp_path / "data.npz"
    data.write_bytes(np.random.default_rng(0).bytes(2000))
    line = cli_error(capsys, "train", "--data", str(data), "--out", str(tmp_path / "model"))
    assert f"{data} is not a drake-push dataset: not an .npz (zip) archive" in line


# ---------------------------------------------------------------- point clouds

@pytest.mark.parametrize("fn", [roi_filter, proximity_descriptor, edge_descriptor,
                                voxel_occupancy])
@pytest.mark.parametrize("points", [[[0.4, 0.0, 0.0], [0.4, 0.0]], [["a", "b", "c"]]],
                         ids=["ragged", "strings"])
def test_non_numeric_cloud(fn, points):
    """Before: numpy's own conversion errors, naming no argument. (NaN / inf rows, empty
    clouds and wrong shapes: tests/test_descriptor.py.)"""
    with pytest.raises(ValueError, match=r"points must have shape \(N, 3\) and hold numbers, "
                                         r"got a list"):
        fn(points, DescriptorConfig())


# ---------------------------------------------------------------- the CPM

def tiny_model() -> CpmModel:
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    return CpmModel(ContactLocationEstimator(12), ContactTypeEstimator(12),
                    MinMaxScaler.fit(rng.uniform(0.0, 0.31, (10, 20, 12))),
                    MinMaxScaler.fit(rng.uniform(-0.3, 0.3, 10)),
                    DescriptorSpec.from_config(DescriptorConfig()))


def _windows(value=None, at=(0, 3, 4), shape=(3, 20, 12)):
    windows = np.random.default_rng(1).uniform(0.0, 0.31, shape)
    if value is not None:
        windows[at] = value
    return windows


@pytest.mark.parametrize("windows, message", [
    (_windows(shape=(3, 10, 12)), r"windows must have shape \(N, T, 12\) or \(T, 12\) with "
                                  r"T = 20 .*got \(3, 10, 12\)"),
    (_windows(shape=(3, 0, 12)), r"got \(3, 0, 12\)"),
    (_windows(math.nan), r"windows must be finite, got nan at \(window, step, column\) "
                         r"\(0, 3, 4\)"),
    (_windows(math.inf), r"windows must be finite, got inf at"),
    (_windows(math.nan, at=(5, 1), shape=(20, 12)), r"got nan at .* \(5, 1\)"),
    ([[0.1] * 12, [0.1] * 11], r"windows must be a numeric array of shape \(N, T, 12\)"),
], ids=["short_window", "empty_window", "nan", "inf", "nan_single", "ragged"])
def test_predict_windows_refuses_bad_windows(windows, message):
    """Before: a window of another length ran silently (an extrapolation), an empty one was a
    torch RuntimeError, and NaN read as "no contact". (Wrong S: tests/test_models.py.)"""
    with pytest.raises(ValueError, match=message):
        predict_windows(tiny_model(), windows)


def test_cpm_input_port_size_is_checked_by_drake():
    """Documented: Drake refuses a descriptor of the wrong length at the input port itself,
    with its own RuntimeError naming both sizes."""
    cpm = ContactPerceptionModule(tiny_model())
    context = cpm.CreateDefaultContext()
    with pytest.raises(RuntimeError, match=r"size=12 for input port 'descriptor'.*size=5"):
        cpm.get_descriptor_input_port().FixValue(context, np.zeros(5))


def test_cpm_refuses_a_nan_descriptor():
    """Before: a NaN descriptor was pushed into the window and read as "no contact"."""
    cpm = ContactPerceptionModule(tiny_model())
    context = cpm.CreateDefaultContext()
    cpm.get_descriptor_input_port().FixValue(context, np.full(12, math.nan))
    with pytest.raises(ValueError, match=r"descriptor must be finite \(m\), got \[nan"):
        cpm.EvalUniquePeriodicDiscreteUpdate(context)


# ---------------------------------------------------------------- training windows

def _series(n=30, descriptor=None, contact=None):
    return {"lidar_descriptor": np.full((n, 12), 0.2) if descriptor is None else descriptor,
            "contact": np.zeros((n, 2)) if contact is None else contact}


@pytest.mark.parametrize("series, names, message", [
    ([_series(descriptor=np.full((30, 12), math.nan))], None,
     r"trial series\[0\]: 'lidar_descriptor' row 0 is not finite"),
    ([_series(contact=np.full((30, 2), 7.0))], None,
     r"trial series\[0\]: 'contact' row 0 is \[7\.0, 7\.0\]; expected \[type, l\] with type 0, "
     r"1 or 2"),
    ([_series(contact=np.column_stack([np.ones(30), np.full(30, math.nan)]))], None,
     r"'contact' row 0 is \[1\.0, nan\]; .*a finite l"),
    ([_series(descriptor="abc")], None,
     r"trial series\[0\]: 'lidar_descriptor' and 'contact' must be numeric arrays"),
    ([_series(), _series()], ["only one"], r"names must name each of the 2 series, got 1 names"),
], ids=["nan_descriptor", "contact_type_7", "nan_l", "not_numeric", "names_short"])
def test_build_windows_refuses_bad_series(series, names, message):
    """Before: NaN descriptors were windowed, a NaN type became -2**63, type 7 was kept, and
    a short `names` silently dropped series."""
    with pytest.raises(ValueError, match=message):
        build_windows(series, "lidar_descriptor", names=names)


# ---------------------------------------------------------------- dataset files

def _dataset(path, l_train=5, metadata=None):
    arrays = {"lidar_descriptor/X_train": np.zeros((5, 20, 12), np.float32),
              "lidar_descriptor/l_train": np.zeros(l_train, np.float32),
              "lidar_descriptor/type_train": np.zeros(5, np.int64)}
    if metadata is not False:
        arrays["metadata"] = np.array(json.dumps({"window": 20}) if metadata is None
                                      else metadata)
    np.savez_compressed(path, **arrays)
    return path


def test_bad_dataset_files(tmp_path):
    """Before: a truncated file was a zipfile.BadZipFile, an empty one an EOFError, random
    bytes numpy's allow_pickle message, a .npy a TypeError, bad metadata a JSONDecodeError, a
    list as metadata and arrays of different lengths were accepted."""
    good = _dataset(tmp_path / "good.npz")
    load_dataset(good)
    data = good.read_bytes()
    (tmp_path / "truncated.npz").write_bytes(data[: len(data) // 2])
    (tmp_path / "random.npz").write_bytes(np.random.default_rng(0).bytes(3000))
    (tmp_path / "empty.npz").write_bytes(b"")
    np.save(tmp_path / "plain.npy", np.zeros(3))
    not_npz = r"is not a drake-push dataset: not an \.npz \(zip\) archive"
    np.savez(tmp_path / "pickled.npz", metadata=np.array("{}"),
             a=np.array([object()], dtype=object))
    cases = [
        ("truncated.npz", not_npz), ("random.npz", not_npz), ("empty.npz", not_npz),
        ("plain.npy", not_npz),
        ("pickled.npz", r"pickled\.npz is not a readable dataset file .*Object arrays cannot"),
        (_dataset(tmp_path / "nometa.npz", metadata=False).name,
         r"nometa\.npz is not a drake-push dataset \(no metadata entry\)"),
        (_dataset(tmp_path / "badmeta.npz", metadata="{not json").name,
         r"badmeta\.npz is not a drake-push dataset: its metadata entry is not a JSON object"),
        (_dataset(tmp_path / "listmeta.npz", metadata="[1, 2]").name,
         r"its metadata entry is not a JSON object \('\[1, 2\]'\)"),
        (_dataset(tmp_path / "lengths.npz", l_train=4).name,
         r"lengths\.npz is inconsistent: lidar_descriptor/l_train has shape \(4,\) but "
         r"lidar_descriptor/X_train has \(5, 20, 12\)"),
    ]
    for name, message in cases:
        with pytest.raises(ValueError, match=message):
            load_dataset(tmp_path / name)


# ---------------------------------------------------------------- checkpoints

@pytest.mark.parametrize("path, value, message", [
    (("architecture", "hidden_size"), 0,
     r"model\.json: bad architecture: ContactLocationEstimator: hidden_size must be a positive"),
    (("descriptor", "window"), 0, r"model\.json is corrupt: descriptor\.window must be a "
                                  r"positive integer, got 0"),
    (("descriptor", "kind"), "sonar", r"descriptor\.kind must be one of \('lidar', 'rgbd'\), "
                                      r"got 'sonar'"),
    (("descriptor", "S"), 5, r"descriptor\.S = 5 but its config has S = 12"),
    (("descriptor", "config", "x_min"), 0.9, r"DescriptorConfig\.x_min must be < x_max, got "
                                             r"x_min=0\.9"),
    (("descriptor", "config", "bogus"), 1, r"descriptor\.config must hold DescriptorConfig "
                                           r"fields"),
], ids=["hidden_size", "window", "kind", "S", "inverted_roi", "unknown_field"])
def test_bad_checkpoint_sidecar(tmp_path, path, value, message):
    """Before: a bad architecture was a ValueError naming no file; a bad descriptor spec loaded
    silently. (Missing / truncated / corrupt files: tests/test_checkpoint.py.)"""
    save_cpm(tiny_model(), tmp_path / "cpm")
    sidecar_path = tmp_path / "cpm" / "model.json"
    sidecar = json.loads(sidecar_path.read_text())
    section = sidecar
    for key in path[:-1]:
        section = section[key]
    section[path[-1]] = value
    sidecar_path.write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match=message):
        load_cpm(tmp_path / "cpm")


# ---------------------------------------------------------------- trial files and manifests

def test_bad_trial_files(tmp_path):
    """Before: a summary with missing fields was a TypeError, one that is not an object an
    AttributeError (and both crashed `TrialStore.records()`, so a campaign could not resume)."""
    spec = TrialSpec("tactile", "box", "mu1", (1.0, 1.0))
    summary = error_result(spec, "x").summary.to_json()
    np.savez(tmp_path / "partial.npz", _spec=np.array(spec.to_json()),
             _summary=np.array(json.dumps({"system": "tactile"})))
    np.savez(tmp_path / "listed.npz", _spec=np.array(spec.to_json()), _summary=np.array("[1]"))
    np.savez(tmp_path / "number.npz", _spec=np.array("5"), _summary=np.array(summary))
    cases = [("partial.npz", r"incomplete summary: .*missing 12 required"),
             ("listed.npz", r"the summary must be a JSON object, got list"),
             ("number.npz", r"number\.npz is not a readable trial file")]
    for name, message in cases:
        with pytest.raises(ValueError, match=message):
            read_trial(tmp_path / name)
    store = TrialStore(tmp_path / "campaign")
    store.trials_dir.mkdir(parents=True)
    (tmp_path / "partial.npz").rename(store.trial_path(spec.key))
    assert store.records() == {}  # unreadable: not finished, rerun


def test_manifest_line_with_a_non_string_key_is_skipped(tmp_path):
    """Before: such a line was kept and `TrialStore.repair` failed with "unhashable type"."""
    spec = TrialSpec("tactile", "box", "mu1", (1.0, 1.0))
    result = error_result(spec, "x")
    store = TrialStore(tmp_path)
    write_trial(store.trial_path(spec.key), spec, result)
    entry = {"key": spec.key, "spec": spec.to_dict(), "summary": {}}
    store.manifest_path.write_text(json.dumps({**entry, "key": [1]}) + "\n"
                                   + json.dumps(entry) + "\n")
    assert [e["key"] for e in read_manifest(tmp_path)] == [spec.key]
    assert any("rebuilt manifest.jsonl" in line for line in store.repair())
    assert [e["key"] for e in read_manifest(tmp_path)] == [spec.key]
