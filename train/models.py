"""Saved models of ``youbot train``: the ``model.json`` sidecar, loading, JSON files.

The sidecar beside a model zip names what ``youbot eval`` needs to rebuild the model's env:
``algo``, ``wrapper`` (``"ResidualPI"``), ``env_id``, ``env_kwargs`` and the ``ResidualPI``
arguments (``model_files.residual_of``). ``load_predictor`` rebuilds a model from it without
unpickling the zip (:mod:`train.model_files`); SB3's own ``load`` runs code from the file and
needs ``trust_pickle``.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

from youbot_env.core.atomic import atomic_write_text

from .config import ALGOS, algo_class, positive_int
from .model_files import foreign_sidecar, read_policy

SIDECAR = "model.json"
"""File name of the sidecar, next to the model zip (or in the run's folder, for checkpoints)."""


def require_rl(torch_threads: int | None = None) -> None:
    """ImportError saying what to install unless SB3 and torch are; set torch's thread count.

    Args:
        torch_threads: torch's intra-op threads (None: leave torch's default).
    """
    for mod in ("stable_baselines3", "torch"):
        if importlib.util.find_spec(mod) is None:
            raise ImportError(f"{mod} is not installed: pip install 'youbot-env[rl]'")
    if torch_threads is not None:
        import torch

        # One intra-op thread: with small MLPs on a CPU the env shares, torch's other threads
        # spin-wait against the env and training runs many times slower.
        torch.set_num_threads(positive_int(torch_threads, "--torch-threads"))


def read_sidecar(model_path: Path) -> dict[str, Any]:
    """The ``model.json`` of a saved model: next to the zip, or one or two folders up (a checkpoint's).

    Raises:
        FileNotFoundError: no model file, or no sidecar.
        ValueError: the sidecar is not a JSON mapping.
    """
    if not model_path.is_file():
        raise FileNotFoundError(f"no such model file: {model_path}")
    for folder in (model_path.parent, model_path.parent.parent, model_path.parent.parent.parent):
        if (folder / SIDECAR).is_file():
            try:
                doc = json.loads((folder / SIDECAR).read_text())
            except (ValueError, RecursionError) as exc:  # not JSON, not UTF-8, nested too deeply
                raise ValueError(f"{folder / SIDECAR}: not a JSON mapping ({exc})") from None
            if not isinstance(doc, dict):
                raise ValueError(f"{folder / SIDECAR}: not a JSON mapping (a {type(doc).__name__})")
            return doc
    raise FileNotFoundError(f"no {SIDECAR} next to {model_path} (written by youbot train)")


def write_json(path: Path, doc: Any) -> None:
    """Write ``doc`` as indented JSON, atomically (a temporary file renamed over ``path``)."""
    atomic_write_text(path, json.dumps(doc, indent=2) + "\n")


def model_sidecar(spec: str, trust_pickle: bool = False) -> tuple[Path, dict[str, Any], str]:
    """(path, sidecar, algo) of a model zip; one without a ``model.json`` needs ``trust_pickle``.

    Then its sidecar is ``model_files.foreign_sidecar``'s.

    Raises:
        FileNotFoundError: no model file.
        ValueError: no sidecar (and not ``trust_pickle``), a bad one, or one naming an unknown algo.
    """
    path = Path(spec)
    try:
        meta = read_sidecar(path)
    except FileNotFoundError:
        if not path.is_file():
            raise
        if not trust_pickle:
            raise ValueError(
                f"{path}: no {SIDECAR} beside it, so youbot train did not write it; another SB3 zip is "
                "not loaded, since loading it unpickles its data, which can run code "
                "(--trust-pickle loads it anyway)"
            ) from None
        meta = foreign_sidecar(path)
    algo = meta.get("algo")
    if algo not in ALGOS:
        raise ValueError(f"{path}: {SIDECAR} names algo {algo!r}, expected one of {ALGOS}")
    return path, meta, algo


def load_policy(spec: str, trust_pickle: bool = False) -> tuple[Any, dict[str, Any] | None]:
    """(SB3 model, sidecar) of a model zip by SB3's own ``load``, refused unless ``trust_pickle``.

    SB3's ``load`` unpickles the zip's data, which runs any code a crafted file holds. ``"pi"``:
    (None, None).

    Raises:
        FileNotFoundError: no model file.
        ValueError: ``trust_pickle`` off, or as ``model_sidecar``.
    """
    if spec == "pi":
        return None, None
    if not trust_pickle:
        raise ValueError(
            f"{spec}: SB3's load runs code from the file; pass trust_pickle=True for a file you trust, "
            "or read it with load_predictor"
        )
    require_rl()
    path, meta, algo = model_sidecar(spec, trust_pickle)
    return algo_class(algo).load(str(path), device="cpu"), meta


def load_predictor(spec: str, trust_pickle: bool = False) -> tuple[Any, dict[str, Any] | None]:
    """(SB3 policy, sidecar) of a model zip, for ``predict`` only; (None, None) for ``"pi"``.

    Rebuilt without unpickling anything (``model_files.read_policy``); ``trust_pickle`` takes the
    policy of SB3's ``load`` instead (``load_policy``).

    Raises:
        FileNotFoundError: no model file.
        ValueError: as ``model_sidecar`` and ``model_files.read_policy``.
    """
    if spec == "pi":
        return None, None
    require_rl()
    if trust_pickle:
        model, meta = load_policy(spec, trust_pickle=True)
        model.policy.set_training_mode(False)
        return model.policy, meta
    path, meta, _ = model_sidecar(spec)
    return read_policy(path, meta), meta
