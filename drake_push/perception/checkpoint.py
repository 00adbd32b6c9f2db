"""The CPM checkpoint: a folder with `cle.pt`, `cte.pt` and the `model.json` sidecar.

    MODEL_DIR/
      cle.pt      torch state_dict of the Contact Location Estimator
      cte.pt      torch state_dict of the Contact Type Estimator
      model.json  format, architecture, the sha256 of both .pt files, class names, scalers,
                  descriptor (DescriptorConfig fields, S, window, kind), data (file, sha256,
                  counts), training settings and history, validation metrics

Every file is written atomically, the two state_dicts first and model.json last, so a folder
with a model.json is complete. `load_cpm` reads the state_dicts with
`torch.load(..., weights_only=True)`, checks their sha256 against model.json and, when given the
system's descriptor, refuses a model whose descriptor differs (`DescriptorMismatchError`, a
ValueError, naming the field and both values). Any missing, truncated or corrupt file is one
`CheckpointError` (a ValueError) naming the file.
"""

import hashlib
import json
import math
import zipfile
from pathlib import Path

import numpy as np

from drake_push.io import atomic_path, write_text_atomic
from drake_push.perception.models import (
    CLASS_NAMES,
    ContactLocationEstimator,
    ContactTypeEstimator,
    CpmModel,
    DescriptorMismatchError,
    DescriptorSpec,
    MinMaxScaler,
    descriptor_mismatch,
)

import torch  # noqa: E402  (after pydrake, which drake_push imports)

FORMAT = "drake-push cpm v1"
MODEL_JSON = "model.json"
CLE_FILE = "cle.pt"
CTE_FILE = "cte.pt"


class CheckpointError(ValueError):
    """A CPM folder that cannot be loaded; the message names the file and the problem."""


def sha256_file(path) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _json_safe(value):
    """`value` with NaN / inf floats replaced by None and numpy scalars by Python ones."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _save_state(net, path: Path) -> str:
    with atomic_path(path) as tmp:
        torch.save(net.state_dict(), tmp)
        digest = sha256_file(tmp)
    return digest


def save_cpm(model: CpmModel, model_dir) -> Path:
    """Writes `model` into the folder `model_dir` (created if needed); returns model.json's path."""
    model_dir = Path(model_dir)
    model_dir.mkdir(parents=True, exist_ok=True)
    cle_sha = _save_state(model.cle, model_dir / CLE_FILE)
    cte_sha = _save_state(model.cte, model_dir / CTE_FILE)
    lstm = model.cle.lstm
    sidecar = {
        "format": FORMAT,
        "files": {"cle": {"path": CLE_FILE, "sha256": cle_sha},
                  "cte": {"path": CTE_FILE, "sha256": cte_sha}},
        "architecture": {"cell": "LSTM", "input_size": lstm.input_size,
                         "hidden_size": lstm.hidden_size, "num_layers": lstm.num_layers,
                         "readout": "last step -> Linear", "cle_outputs": 1,
                         "cte_outputs": len(model.class_names)},
        "class_names": list(model.class_names),
        "descriptor": model.descriptor.to_dict(),
        "scalers": {"input": model.input_scaler.to_dict(), "l": model.l_scaler.to_dict()},
        **{key: model.metadata.get(key, {}) for key in ("data", "training", "metrics")},
    }
    path = model_dir / MODEL_JSON
    write_text_atomic(path, json.dumps(_json_safe(sidecar), indent=1, sort_keys=True,
                                       allow_nan=False) + "\n")
    return path


def _field(sidecar: dict, path: Path, *keys):
    value = sidecar
    for i, key in enumerate(keys):
        if not isinstance(value, dict) or key not in value:
            raise CheckpointError(f"{path}: missing field {'.'.join(keys[:i + 1])!r}")
        value = value[key]
    return value


def read_sidecar(model_dir) -> dict:
    """The parsed model.json of a CPM folder (CheckpointError naming the file if unusable)."""
    model_dir = Path(model_dir)
    if not model_dir.is_dir():
        raise CheckpointError(f"CPM model folder {str(model_dir)!r} does not exist")
    path = model_dir / MODEL_JSON
    if not path.is_file():
        raise CheckpointError(f"{path} is missing: {model_dir} is not a CPM model folder "
                              f"(expected {MODEL_JSON}, {CLE_FILE} and {CTE_FILE}; write one "
                              f"with `drake-push train`)")
    try:
        sidecar = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointError(f"{path} is corrupt or truncated: not valid JSON ({error})") \
            from None
    if not isinstance(sidecar, dict):
        raise CheckpointError(f"{path} is corrupt: expected a JSON object, got "
                              f"{type(sidecar).__name__}")
    if sidecar.get("format") != FORMAT:
        raise CheckpointError(f"{path}: format is {sidecar.get('format')!r}, expected "
                              f"{FORMAT!r}")
    return sidecar


def _load_state(net, model_dir: Path, sidecar: dict, name: str, json_path: Path):
    file_name = _field(sidecar, json_path, "files", name, "path")
    expected = _field(sidecar, json_path, "files", name, "sha256")
    path = model_dir / file_name
    if not path.is_file():
        raise CheckpointError(f"{path} is missing (model.json lists it as the {name.upper()} "
                              f"weights)")
    actual = sha256_file(path)
    if actual != expected:
        raise CheckpointError(f"{path} is corrupt, truncated or from another model: its sha256 "
                              f"{actual[:12]}… differs from {expected[:12]}… in {MODEL_JSON}")
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"{path} cannot be read as a torch state_dict: it is not a torch "
                              f"checkpoint (zip archive); the file is corrupt")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises several unrelated types for a bad file
        text = str(error).strip()
        if "Weights only load failed" in text:
            reason = ("it holds objects other than tensors, which torch.load(weights_only=True) "
                      "refuses to unpickle")
        else:
            reason = text.splitlines()[0] if text else type(error).__name__
        raise CheckpointError(f"{path} cannot be read as a torch state_dict: {reason}") from None
    if not isinstance(state, dict):
        raise CheckpointError(f"{path} does not hold a state_dict (got {type(state).__name__})")
    try:
        net.load_state_dict(state)
    except (RuntimeError, KeyError, TypeError) as error:
        first = str(error).strip().splitlines()[0]
        raise CheckpointError(f"{path} does not fit the architecture in {MODEL_JSON}: "
                              f"{first}") from None


def load_cpm(model_dir, descriptor_config=None, descriptor_kind: str | None = None,
             window: int | None = None) -> CpmModel:
    """Loads the CPM of `model_dir`.

    With `descriptor_config` (the system's `DescriptorConfig`), `descriptor_kind` ('lidar' /
    'rgbd') or `window`, a model trained on a different descriptor is refused with a ValueError
    naming the first differing field and both values. The kind is only checked when given: the
    paper runs its LiDAR-trained CPM on the RGB-D descriptor without retraining.
    """
    model_dir = Path(model_dir)
    sidecar = read_sidecar(model_dir)
    json_path = model_dir / MODEL_JSON
    try:
        d = _field(sidecar, json_path, "descriptor")
        descriptor = DescriptorSpec(config=dict(_field(sidecar, json_path, "descriptor", "config")),
                                    S=int(d["S"]), window=int(d["window"]),
                                    kind=str(d["kind"])).validate()
        input_scaler = MinMaxScaler.from_dict(_field(sidecar, json_path, "scalers", "input"))
        l_scaler = MinMaxScaler.from_dict(_field(sidecar, json_path, "scalers", "l"))
        arch = _field(sidecar, json_path, "architecture")
        class_names = tuple(_field(sidecar, json_path, "class_names"))
        sizes = {key: int(arch[key]) for key in ("input_size", "hidden_size", "num_layers")}
    except CheckpointError:
        raise
    except (KeyError, TypeError, ValueError) as error:
        raise CheckpointError(f"{json_path} is corrupt: {error}") from None
    if class_names != CLASS_NAMES:
        raise CheckpointError(f"{json_path}: class_names are {list(class_names)}, expected "
                              f"{list(CLASS_NAMES)}")
    problem = descriptor_mismatch(descriptor, descriptor_config, descriptor_kind, window)
    if problem is not None:
        raise DescriptorMismatchError(f"the CPM in {model_dir} does not fit this system: "
                                      f"{problem}")
    try:
        cle = ContactLocationEstimator(**sizes)
        cte = ContactTypeEstimator(**sizes)
    except ValueError as error:
        raise CheckpointError(f"{json_path}: bad architecture: {error}") from None
    _load_state(cle, model_dir, sidecar, "cle", json_path)
    _load_state(cte, model_dir, sidecar, "cte", json_path)
    metadata = {key: sidecar.get(key, {}) for key in ("data", "training", "metrics")}
    try:
        return CpmModel(cle=cle, cte=cte, input_scaler=input_scaler, l_scaler=l_scaler,
                        descriptor=descriptor, class_names=class_names, metadata=metadata)
    except ValueError as error:
        raise CheckpointError(f"{json_path} is inconsistent: {error}") from None
