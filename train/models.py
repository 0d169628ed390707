"""Saved models of ``youbot train``: the SB3 classes, the ``model.json`` sidecar, loading, JSON files.

The sidecar beside a model zip names what ``youbot eval`` needs to rebuild the model's env:
``algo``, ``wrapper`` (``"ResidualPI"``), ``env_id``, ``env_kwargs``, and the residual
arguments ``residual_scale``, ``space``, ``reward``, ``task_weight``.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

from .config import ALGOS, algo_class, positive_int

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
    """The ``model.json`` of a saved model: next to the zip, or one or two folders up (checkpoints).

    A checkpoint's model is ``out/checkpoint/model.zip`` or ``out/checkpoints/<steps>/model.zip``
    and its sidecar ``out/model.json``.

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
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise ValueError(f"{folder / SIDECAR}: not a JSON mapping ({exc})") from None
            if not isinstance(doc, dict):
                raise ValueError(f"{folder / SIDECAR}: not a JSON mapping (a {type(doc).__name__})")
            return doc
    raise FileNotFoundError(f"no {SIDECAR} next to {model_path} (written by youbot train)")


def write_json(path: Path, doc: Any) -> None:
    """Write ``doc`` as indented JSON, atomically (a temporary file renamed over ``path``)."""
    from youbot_env.core.atomic import atomic_write_text

    atomic_write_text(path, json.dumps(doc, indent=2) + "\n")


def residual_of(meta: dict[str, Any]) -> dict[str, Any]:
    """The ``ResidualPI`` arguments a model's sidecar names (``reward`` "env" for older sidecars)."""
    return {
        "residual_scale": float(meta["residual_scale"]),
        "space": str(meta["space"]),
        "reward": str(meta.get("reward", "env")),
        "task_weight": meta.get("task_weight"),
    }


def _model_sidecar(spec: str) -> tuple[Path, dict[str, Any], str]:
    """(path, sidecar, algo) of a model zip written by ``youbot train``; the algo must be known."""
    path = Path(spec)
    meta = read_sidecar(path)
    algo = meta.get("algo")
    if algo not in ALGOS:
        raise ValueError(f"{path}: {SIDECAR} names algo {algo!r}, expected one of {ALGOS}")
    return path, meta, algo


def load_policy(spec: str) -> tuple[Any, dict[str, Any] | None]:
    """(SB3 model, sidecar) of a model zip written by ``youbot train``; (None, None) for ``"pi"``.

    Raises:
        FileNotFoundError: no model file or sidecar.
        ValueError: a sidecar naming an unknown algo.
    """
    if spec == "pi":
        return None, None
    require_rl()
    path, meta, algo = _model_sidecar(spec)
    return algo_class(algo).load(str(path), device="cpu"), meta


class _NoOptimizer:
    """Stands in for the policy's optimizer when only ``predict`` is needed (see ``load_predictor``)."""

    def __init__(self, params: Any, **kwargs: Any) -> None:
        del params, kwargs


def load_predictor(spec: str) -> tuple[Any, dict[str, Any] | None]:
    """(SB3 policy, sidecar) of a model zip, for ``predict`` only; (None, None) for ``"pi"``.

    The policy is built as the algorithm's ``_setup_model`` builds it (same class, spaces and
    ``policy_kwargs``, PPO's ``use_sde``) and given the zip's ``policy`` weights, so its
    ``predict`` is the loaded model's ``predict`` bit for bit (tests/test_evaluate.py). It has
    no optimizer: building torch's optimizers imports ``torch._dynamo`` (about 2 s), and an
    evaluation never steps them.

    Raises:
        FileNotFoundError: no model file or sidecar.
        ValueError: a sidecar naming an unknown algo.
    """
    if spec == "pi":
        return None, None
    require_rl()
    from stable_baselines3.common.save_util import load_from_zip_file

    path, meta, algo = _model_sidecar(spec)
    data, params, _ = load_from_zip_file(path, device="cpu")
    kwargs = {**data["policy_kwargs"], "optimizer_class": _NoOptimizer}
    if algo == "ppo":
        kwargs["use_sde"] = data["use_sde"]
    policy = data["policy_class"](data["observation_space"], data["action_space"], lambda _: 0.0, **kwargs)
    policy.load_state_dict(params["policy"])
    policy.set_training_mode(False)
    return policy, meta


__all__ = [
    "SIDECAR",
    "load_policy",
    "load_predictor",
    "read_sidecar",
    "require_rl",
    "residual_of",
    "write_json",
]
