"""Model checkpoints: a directory with ``config.yml`` and ``model.pkl`` (the paper's layout).

``config.yml`` holds ``input_size`` (n), ``model_type`` and optionally ``resolution`` (metres
per cell of the maps the model was trained on, default 0.05), plus any training keys, which
are kept as they are. ``model.pkl`` is a torch state dict saved with ``torch.save`` and is
read with ``torch.load(weights_only=True)``: no code in a checkpoint ever runs. The paper's
published checkpoint (``input_size``, ``model_type``, training keys, no ``resolution``; a
state dict of exactly conv1..fc3) loads unchanged; ``model_type`` spellings are resolved by
:func:`~navstack.learning.models.canonical_model_type`. Every problem is a CheckpointError
naming the file and, for tensors, the tensor.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import io
import math
import os
import pickle
import re
import shutil
import tempfile
import threading
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from navstack.errors import CheckpointError, ConfigError
from navstack.fileio import atomic_write, make_dir
from navstack.learning import CONFIG_FILE, WEIGHTS_FILE, checkpoint_config_path
from navstack.learning.calibration import Calibration
from navstack.learning.modelnames import MODEL_TYPES, canonical_model_type, check_input_size
from navstack.limits import MAX_WEIGHTS_BYTES, MAX_YAML_BYTES, quote
from navstack.schema import YamlProblem, load_yaml, read_text_file

if TYPE_CHECKING:  # torch and the networks are imported by the functions that need them
    import torch

    from navstack.learning.models import CollisionNet

DEFAULT_RESOLUTION = 0.05
#: Metres per cell a model may claim: 1 mm to 10 m.
RESOLUTION_RANGE = (1e-3, 10.0)

_REQUIRED = ("input_size", "model_type")
_KNOWN = (*_REQUIRED, "resolution", "calibration")


@dataclass(frozen=True)
class ModelConfig:
    """What ``config.yml`` says about the network.

    input_size: receptive field n in cells; model_type: canonical name (models.MODEL_TYPES);
    resolution: metres per cell the model expects; calibration: the map from the network's
    output to a calibrated collision probability (None: use the output as it is); extra:
    every other key of config.yml (training settings, metrics), kept verbatim.
    """

    input_size: int
    model_type: str
    resolution: float = DEFAULT_RESOLUTION
    extra: Mapping[str, Any] = field(default_factory=dict)
    calibration: Calibration | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "input_size", check_input_size(self.input_size))
        object.__setattr__(self, "model_type", canonical_model_type(self.model_type))
        r = self.resolution
        lo, hi = RESOLUTION_RANGE
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not math.isfinite(r) or r <= 0:
            raise ConfigError(f"resolution must be a positive number of metres, got {quote(r)}")
        if not lo <= r <= hi:
            raise ConfigError(f"resolution must be in [{lo:g}, {hi:g}] metres, got {quote(r)}")
        object.__setattr__(self, "resolution", float(r))
        object.__setattr__(self, "extra", dict(self.extra))

    @classmethod
    def of_model(
        cls,
        model: CollisionNet,
        *,
        resolution: float = DEFAULT_RESOLUTION,
        calibration: Calibration | None = None,
        **extra: Any,
    ) -> ModelConfig:
        """The config describing ``model``."""
        return cls(model.input_size, model.model_type, resolution, extra, calibration)

    def to_yaml_dict(self) -> dict[str, Any]:
        """The content of config.yml (known keys first, then ``extra`` as plain YAML data)."""
        doc: dict[str, Any] = {
            "input_size": self.input_size,
            "model_type": self.model_type,
            "resolution": self.resolution,
        }
        if self.calibration is not None:
            doc["calibration"] = self.calibration.to_dict()
        for k, v in self.extra.items():
            if k not in doc:
                doc[str(k)] = _plain(v)
        return doc


def _plain(value: Any) -> Any:
    """``value`` with tuples as lists, numpy scalars/arrays and paths as YAML-safe data."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return _plain(value.tolist())  # numpy scalars and arrays, tensors
    return value


def _err(path: Path, what: str) -> CheckpointError:
    return CheckpointError(f"{path}: {what}")


#: Parsed configs by (path, text): every navigator of a benchmark loads the same checkpoint,
#: and parsing its YAML is most of the load. Each caller gets its own copy of ``extra``.
_CONFIGS: dict[tuple[str, str], ModelConfig] = {}
_CONFIGS_LOCK = threading.Lock()


def _read_config(path: Path) -> ModelConfig:
    text = read_text_file(path, "checkpoint config", CheckpointError, MAX_YAML_BYTES)
    key = (str(path), text)
    with _CONFIGS_LOCK:
        config = _CONFIGS.get(key)
    if config is None:
        config = _parse_config(path, text)
        with _CONFIGS_LOCK:
            while len(_CONFIGS) >= 16:
                _CONFIGS.pop(next(iter(_CONFIGS)))
            _CONFIGS[key] = config
    return dataclasses.replace(config, extra=copy.deepcopy(dict(config.extra)))


def _parse_config(path: Path, text: str) -> ModelConfig:
    try:
        doc = load_yaml(text)  # duplicate keys, alias bombs and deep nesting refused
    except YamlProblem as e:
        where = f" at line {e.line}, column {e.column}" if e.line is not None else ""
        raise _err(path, f"not valid YAML{where} ({e.problem})") from None
    if not isinstance(doc, Mapping):
        keys = ", ".join(_REQUIRED)
        raise _err(path, f"expected a mapping with {keys}, got {type(doc).__name__}")
    for key in _REQUIRED:
        if key not in doc:
            close = difflib.get_close_matches(key, [str(k) for k in doc], n=1)
            hint = f" (did you mean {key}, not {close[0]}?)" if close else ""
            raise _err(path, f"'{key}': missing key{hint}")
    extra = {str(k): v for k, v in doc.items() if k not in _KNOWN}
    for key in extra:  # a training key may be anything, but not a misspelt optional key
        close = difflib.get_close_matches(key, [k for k in _KNOWN if k not in doc], 1, 0.8)
        if close:
            raise _err(path, f"'{key}': unknown key (did you mean {close[0]}?)")
    resolution = doc.get("resolution", DEFAULT_RESOLUTION)
    if resolution is None:
        resolution = DEFAULT_RESOLUTION
    try:
        check_input_size(doc["input_size"])
    except ConfigError as e:
        raise _err(path, f"'input_size': {str(e).removeprefix('input_size ')}") from None
    try:
        canonical_model_type(doc["model_type"])
    except ConfigError as e:
        raise _err(path, f"'model_type': {str(e).removeprefix('model_type: ')}") from None
    calibration = None
    if doc.get("calibration") is not None:
        try:
            calibration = Calibration.from_dict(doc["calibration"])
        except (ConfigError, TypeError, ValueError, KeyError, AttributeError, IndexError) as e:
            raise _err(path, f"'calibration': {str(e).removeprefix('calibration: ')}") from None
    try:
        return ModelConfig(doc["input_size"], doc["model_type"], resolution, extra, calibration)
    except ConfigError as e:
        raise _err(path, f"'resolution': {e}") from None


def check_weights_file(path: Path) -> None:
    """CheckpointError naming ``path`` unless it is a file within :data:`MAX_WEIGHTS_BYTES`
    that, when a zip archive (torch's format), unpacks to no more."""
    try:
        size = path.stat().st_size
    except OSError as e:
        raise _err(path, f"cannot read ({e.strerror or e})") from None
    if size > MAX_WEIGHTS_BYTES:
        raise _err(path, f"{size} bytes, over the limit of {MAX_WEIGHTS_BYTES} for a model")
    if zipfile.is_zipfile(path):  # torch's format; its entries must not unpack to more
        try:
            with zipfile.ZipFile(path) as z:
                unpacked = sum(i.file_size for i in z.infolist())
        except (zipfile.BadZipFile, OSError, ValueError) as e:
            raise _err(path, f"corrupt or not a torch file ({e})") from None
        if unpacked > MAX_WEIGHTS_BYTES:
            raise _err(path, f"unpacks to {unpacked} bytes, over the limit of {MAX_WEIGHTS_BYTES}")


def _load_state(path: Path) -> dict[str, torch.Tensor]:
    import torch

    check_weights_file(path)
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        msg = str(e)
        glob = re.search(r"GLOBAL (\S+)", msg)
        if glob:
            raise _err(
                path,
                "is not a weights-only state dict: torch.load(weights_only=True) refused it; "
                f"it needs {glob.group(1)} (save with torch.save(model.state_dict(), path))",
            ) from None
        why = re.search(r"WeightsUnpickler error:\s*(.*?)\s*(?:\n\n|$)", msg, re.S)
        if why and why.group(1):
            raise _err(
                path, f"corrupt or not a torch file (unpickling failed: {why.group(1).strip()})"
            ) from None
        first = msg.splitlines()[0] if msg else repr(e)
        raise _err(path, f"corrupt or not a torch file ({first})") from None
    except Exception as e:  # torch.load fails in many ways on a damaged file
        text = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise _err(path, f"corrupt or not a torch file ({text})") from None
    # tolerate the common wrappers {'state_dict': ...} and DataParallel's 'module.' prefix
    if isinstance(obj, Mapping) and not any(isinstance(v, torch.Tensor) for v in obj.values()):
        for key in ("state_dict", "model_state_dict", "model"):
            if isinstance(obj.get(key), Mapping):
                obj = obj[key]
                break
    if not isinstance(obj, Mapping):
        raise _err(path, f"expected a state dict (name -> tensor), got {type(obj).__name__}")
    state: dict[str, torch.Tensor] = {}
    for k, v in obj.items():
        if not isinstance(k, str) or not isinstance(v, torch.Tensor):
            raise _err(path, f"entry {quote(k)}: expected a tensor, got {type(v).__name__}")
        state[k.removeprefix("module.")] = v
    return state


def _arch(model_type: str, state: Mapping[str, torch.Tensor]) -> dict[str, Any]:
    from navstack.learning.models import architecture

    return architecture(model_type, {k: tuple(v.shape) for k, v in state.items()})


def _check_state(path: Path, state: Mapping[str, torch.Tensor], config: ModelConfig) -> None:
    import torch

    from navstack.learning.models import expected_shapes

    arch = _arch(config.model_type, state)
    try:
        want = expected_shapes(config.model_type, config.input_size, **arch)
    except ConfigError as e:
        what = f"the tensors do not describe a {config.model_type} network"
        raise _err(path, f"{what} ({e})") from None
    what = f"{config.model_type} with input_size {config.input_size}"
    for name in want:
        if name not in state:
            found = ", ".join(state) or "none"
            raise _err(path, f"tensor '{name}' missing (expected by {what}; found {found})")
    for name in state:
        if name not in want:
            close = difflib.get_close_matches(name, list(want), n=1)
            hint = f" (did you mean {close[0]}?)" if close else ""
            raise _err(path, f"unexpected tensor '{name}'{hint}; {what} has {', '.join(want)}")
    for name, shape in want.items():
        got = tuple(state[name].shape)
        if got != shape:
            other = _matching_type(state, config)
            hint = f"; the tensors fit model_type '{other}'" if other else ""
            raise _err(
                path,
                f"tensor '{name}' has shape {list(got)}, expected {list(shape)} for {what}{hint}",
            )
        t = state[name]
        if not t.is_floating_point():
            raise _err(path, f"tensor '{name}' has dtype {t.dtype}, expected floating point")
        if not bool(torch.isfinite(t).all()):
            raise _err(path, f"tensor '{name}' holds NaN or infinite values")


def _matching_type(state: Mapping[str, torch.Tensor], config: ModelConfig) -> str | None:
    from navstack.learning.models import architecture, expected_shapes

    shapes = {k: tuple(v.shape) for k, v in state.items()}
    for mt in MODEL_TYPES:
        if mt == config.model_type:
            continue
        try:
            if expected_shapes(mt, config.input_size, **architecture(mt, shapes)) == shapes:
                return mt
        except ConfigError:  # a type that has no network of this input size
            continue
    return None


def read_checkpoint(directory: str | os.PathLike[str]) -> tuple[ModelConfig, Path]:
    """A checkpoint directory's config and the path of its weights, checked as far as can be
    without torch (the directory, ``config.yml`` whole, ``model.pkl`` there); CheckpointError
    naming the file otherwise."""
    root = Path(directory)
    if not root.is_dir():
        what = "is not a directory" if root.exists() else "does not exist"
        raise CheckpointError(
            f"{root}: checkpoint directory {what} (expected {CONFIG_FILE} and {WEIGHTS_FILE})"
        )
    cfg_path = checkpoint_config_path(root)
    if not cfg_path.is_file():
        raise _err(cfg_path, "missing (a checkpoint needs it, with input_size and model_type)")
    config = _read_config(cfg_path)
    w_path = root / WEIGHTS_FILE
    if not w_path.is_file():
        raise _err(w_path, "missing (a checkpoint needs model.pkl, a torch state dict)")
    return config, w_path


def load_checkpoint(
    directory: str | os.PathLike[str], *, device: str | torch.device = "cpu"
) -> tuple[CollisionNet, ModelConfig]:
    """(model in eval mode on ``device``, its config) of a checkpoint directory (its
    ``config.yml``, or ``config.yaml`` when there is no ``config.yml``, and ``model.pkl``)."""
    from navstack.learning.models import build_model

    config, w_path = read_checkpoint(directory)
    state = _load_state(w_path)
    _check_state(w_path, state, config)
    model = build_model(config.model_type, config.input_size, **_arch(config.model_type, state))
    model.load_state_dict(state, strict=True)
    model.to(device)
    model.eval()
    return model, config


def save_checkpoint(
    directory: str | os.PathLike[str],
    model: CollisionNet,
    config: ModelConfig | None = None,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``model`` (state dict) and ``config`` (+ ``extra`` keys) as a checkpoint directory.

    A new directory is built beside the target and renamed into place, so it appears whole
    or not at all; into an existing directory each file is replaced atomically (model.pkl
    first, then config.yml), other files there are kept. Returns the directory.
    """
    root = Path(directory)
    if config is None:
        config = ModelConfig.of_model(model)
    if (config.model_type, config.input_size) != (model.model_type, model.input_size):
        raise CheckpointError(
            f"{root}: config says {config.model_type} with input_size {config.input_size}, "
            f"the model is {model.model_type} with input_size {model.input_size}"
        )
    doc = config.to_yaml_dict()
    for k, v in (extra or {}).items():
        if k in _KNOWN:
            raise CheckpointError(f"{root}: extra key '{k}' would override the model config")
        doc[str(k)] = _plain(v)
    try:
        cfg_bytes = yaml.safe_dump(doc, sort_keys=False).encode("utf-8")
    except yaml.YAMLError as e:
        raise CheckpointError(
            f"{root / CONFIG_FILE}: extra values must be plain YAML data ({e})"
        ) from None
    import torch

    buf = io.BytesIO()
    torch.save({k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}, buf)
    weights = buf.getvalue()

    if root.is_dir():
        atomic_write(root / WEIGHTS_FILE, weights)
        atomic_write(root / CONFIG_FILE, cfg_bytes)
        return root
    if root.exists():
        raise CheckpointError(f"{root}: exists and is not a directory")
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = make_dir(Path(tempfile.mkdtemp(prefix=f".{root.name}.", suffix=".tmp", dir=root.parent)))
    try:
        atomic_write(tmp / WEIGHTS_FILE, weights)
        atomic_write(tmp / CONFIG_FILE, cfg_bytes)
        os.rename(tmp, root)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return root


def model_state(model: CollisionNet) -> dict[str, Any]:
    """The network as plain data (``model_type``, ``input_size``, ``weights`` as numpy arrays):
    what a learned layer remembers, see :func:`model_from_state`."""
    weights = {k: v.detach().cpu().numpy().copy() for k, v in model.state_dict().items()}
    return {"model_type": model.model_type, "input_size": int(model.input_size), "weights": weights}


def model_from_state(state: Mapping[str, Any], source: str = "<memory>") -> CollisionNet:
    """The network (eval mode) described by :func:`model_state`'s data; CheckpointError naming
    ``source`` and the tensor when it does not fit."""
    import torch

    from navstack.learning.models import build_model

    try:
        config = ModelConfig(state["input_size"], state["model_type"])
        weights = {str(k): torch.from_numpy(np.asarray(v)) for k, v in state["weights"].items()}
    except (KeyError, TypeError, AttributeError, ConfigError) as e:
        raise CheckpointError(
            f"{source}: expected model_type, input_size and weights ({e})"
        ) from None
    _check_state(Path(source), weights, config)
    model = build_model(config.model_type, config.input_size, **_arch(config.model_type, weights))
    model.load_state_dict(weights, strict=True)
    model.eval()
    return model
