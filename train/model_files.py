"""Model zips read without running code from them.

An SB3 model zip holds ``data`` (JSON: plain settings, and ``":serialized:"`` entries that are
cloudpickles of spaces, schedules and classes), ``policy.pth`` (the policy's torch state dict)
and the optimizers' ``*.pth``. SB3's own ``load`` unpickles every ``":serialized:"`` entry, so a
crafted zip runs code the moment it is loaded. ``read_policy`` reads none of them: it rebuilds
the policy from what the project writes itself:

- the class and spaces: ``SB3_POLICIES[algo]`` on the spaces of the env the ``model.json``
  sidecar names (``ResidualPI`` on ``env_id`` with ``env_kwargs``);
- the plain JSON values ``policy_kwargs`` (only the keys of ``POLICY_KWARGS``, each checked) and
  ``use_sde`` of ``data``;
- the weights: ``policy.pth`` through ``torch.load(weights_only=True)``, which builds tensors and
  containers only, then ``load_state_dict`` (strict: every tensor's name and shape must match).

Anything else is refused with one ``ValueError`` line naming the file. ``trust_pickle`` (the
``--trust-pickle`` flag) loads with SB3's own ``load`` instead, which runs code from the file:
for zips the project did not write.
"""

from __future__ import annotations

import functools
import importlib
import io
import itertools
import json
import math
import warnings
import zipfile
import zlib
from pathlib import Path
from typing import Any

from .envs import DEFAULT_ID, check_env_id, check_env_kwargs, make_env

MAX_ENTRY_BYTES: int = 256 << 20
"""The largest ``data`` or ``policy.pth`` read from a zip (uncompressed), bytes."""
SB3_POLICIES: dict[str, tuple[str, str]] = {
    "ppo": ("stable_baselines3.common.policies", "ActorCriticPolicy"),
    "sac": ("stable_baselines3.sac.policies", "SACPolicy"),
    "td3": ("stable_baselines3.td3.policies", "TD3Policy"),
}
"""(module, class) of each algo's ``MlpPolicy``; the module is also how a foreign zip's
``data["policy_class"]["__module__"]`` names its algo (``foreign_sidecar``)."""
POLICY_KWARGS: dict[str, str] = {
    "net_arch": "layers",
    "log_std_init": "number",
    "clip_mean": "number",
    "n_critics": "count",
    "use_sde": "bool",
    "optimizer_kwargs": "scalars",
    "use_expln": "bool",
    "squash_output": "bool",
    "full_std": "bool",
    "ortho_init": "bool",
    "share_features_extractor": "bool",
    "normalize_images": "bool",
}
"""The ``policy_kwargs`` keys read from a zip's ``data``, and the kind of value each takes
(``optimizer_kwargs`` go to the stand-in optimizer, which ignores them)."""
TRUST_HELP = (
    "load a model zip with SB3's own load, which unpickles its data and so runs any code the file "
    "holds: only for a file you trust (a zip without model.json gets ResidualPI's default settings)"
)
"""The ``--trust-pickle`` flag's help text."""
_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, RuntimeError)
_ZIP_ERRORS += (NotImplementedError, ValueError, zlib.error, KeyError)


def residual_of(meta: dict[str, Any]) -> dict[str, Any]:
    """The ``ResidualPI`` arguments a model's sidecar names (older ones: ``reward`` "env", no ``base``)."""
    return {
        "residual_scale": float(meta["residual_scale"]),
        "space": str(meta["space"]),
        "reward": str(meta.get("reward", "env")),
        "task_weight": meta.get("task_weight"),
        "task_features": meta.get("task_features", True),
        "base": meta.get("base"),
    }


def zip_entry(path: Path, name: str) -> bytes:
    """The bytes of entry ``name`` of the zip ``path``.

    Raises:
        ValueError: not a zip, no such entry, an entry over ``MAX_ENTRY_BYTES``, a corrupt entry.
    """
    try:
        with zipfile.ZipFile(path) as z:
            info = z.getinfo(name)
            if info.file_size > MAX_ENTRY_BYTES:
                raise ValueError(f"its {name} is {info.file_size} bytes, over {MAX_ENTRY_BYTES}")
            return z.read(info)
    except _ZIP_ERRORS as exc:
        raise ValueError(f"{path}: not a readable model zip ({_short(exc)})") from None


def zip_settings(path: Path) -> dict[str, Any]:
    """The plain JSON values of a zip's ``data`` (``":serialized:"`` entries stay undecoded strings).

    Raises:
        ValueError: no ``data``, or ``data`` is not a JSON mapping.
    """
    raw = zip_entry(path, "data")
    try:
        doc = json.loads(raw)
    except (ValueError, RecursionError) as exc:
        raise ValueError(f"{path}: its data is not JSON ({_short(exc)})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: its data is not a JSON mapping (a {type(doc).__name__})")
    return doc


def policy_kwargs_of(doc: dict[str, Any], where: str) -> dict[str, Any]:
    """``doc["policy_kwargs"]`` after checking each key against ``POLICY_KWARGS``.

    Raises:
        ValueError: not a mapping, a key not in ``POLICY_KWARGS`` (a serialized object, such as
            an activation class, included), or a value of the wrong kind.
    """
    kwargs = doc.get("policy_kwargs") or {}
    if not isinstance(kwargs, dict):
        raise ValueError(f"{where}: policy_kwargs must be a JSON mapping, got a {type(kwargs).__name__}")
    for key, value in kwargs.items():
        kind = POLICY_KWARGS.get(key)
        if kind is None:
            raise ValueError(
                f"{where}: policy_kwargs key {_short(key)} is not read without unpickling; "
                f"allowed: {sorted(POLICY_KWARGS)} (--trust-pickle loads it with SB3, running its code)"
            )
        if not _is_kind(value, kind):
            raise ValueError(f"{where}: policy_kwargs {key} must be {_KINDS[kind]}, got {_short(value)}")
    return kwargs


_KINDS = {
    "bool": "true or false",
    "number": "a finite number",
    "count": "an integer in [1, 16]",
    "scalars": "a mapping of names to numbers, strings, booleans or null",
    "layers": "a list of integers >= 1, or a mapping of pi/vf/qf to one",
}


def _is_kind(value: Any, kind: str) -> bool:
    if kind == "bool":
        return isinstance(value, bool)
    if kind == "number":
        return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if kind == "count":
        return type(value) is int and 1 <= value <= 16
    if kind == "scalars":
        return isinstance(value, dict) and all(
            isinstance(v, bool | int | float | str | None) for v in value.values()
        )
    if isinstance(value, dict):
        return set(value) <= {"pi", "vf", "qf"} and all(_is_kind(v, "layers") for v in value.values())
    return isinstance(value, list) and all(type(u) is int and u >= 1 for u in value)


def read_weights(path: Path) -> dict[str, Any]:
    """The policy's state dict of ``policy.pth``, through ``torch.load(weights_only=True)``.

    Raises:
        ValueError: no ``policy.pth``, or one that is not a mapping of names to tensors.
    """
    import torch

    raw = zip_entry(path, "policy.pth")
    try:  # torch raises many kinds on a bad file; weights_only means none of them ran code
        with warnings.catch_warnings():  # SB3 writes protocol 4, which weights_only reads but warns of
            warnings.simplefilter("ignore", UserWarning)
            weights = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ValueError(f"{path}: its policy.pth is not a torch tensor file ({_short(exc)})") from None
    if not isinstance(weights, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in weights.items()
    ):
        raise ValueError(f"{path}: its policy.pth is not a mapping of names to tensors")
    return weights


@functools.lru_cache(maxsize=8)
def _agent_spaces(key: str) -> tuple[Any, Any]:
    """(observation, action) spaces of ``ResidualPI`` on the env of ``key`` (JSON of id, kwargs, residual)."""
    env_id, env_kwargs, residual = json.loads(key)
    env = make_env(env_id, env_kwargs, residual)
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


def agent_spaces(meta: dict[str, Any]) -> tuple[Any, Any]:
    """The agent's (observation, action) spaces: ``ResidualPI``'s on the env the sidecar names.

    Raises:
        ValueError: the sidecar names no youbot env id, or arguments the env or wrapper refuse.
    """
    env_id = meta.get("env_id", DEFAULT_ID)
    check_env_id(env_id, "model.json env_id")
    check_env_kwargs(env_id, meta.get("env_kwargs") or {}, "model.json env_kwargs")
    key = json.dumps([env_id, meta.get("env_kwargs") or {}, residual_of(meta)], sort_keys=True)
    return _agent_spaces(key)


def read_policy(path: Path, meta: dict[str, Any]) -> Any:
    """The SB3 policy of a model zip, rebuilt without unpickling anything (module docstring).

    Built as the algorithm's ``_setup_model`` builds it (same class, spaces, ``policy_kwargs``,
    PPO's ``use_sde``) with a stand-in optimizer (torch's import ``torch._dynamo``; ``predict``
    never steps them), so its ``predict`` is the SB3-loaded model's bit for bit.

    Args:
        path: the model zip.
        meta: its checked sidecar (``train.evaluate.check_policy``).

    Raises:
        ValueError: the zip is not one the project wrote, as each reader above says.
    """
    module, name = SB3_POLICIES[meta["algo"]]
    policy_class = getattr(importlib.import_module(module), name)
    doc = zip_settings(path)
    kwargs = {**policy_kwargs_of(doc, str(path)), "optimizer_class": _NoOptimizer}
    if meta["algo"] == "ppo":
        use_sde = doc.get("use_sde", False)
        if not isinstance(use_sde, bool):
            raise ValueError(f"{path}: its data's use_sde must be true or false, got {_short(use_sde)}")
        kwargs["use_sde"] = use_sde
        kwargs["ortho_init"] = False  # every weight is overwritten below; orthogonal init is QR work
    weights = read_weights(path)
    need = _least_weights(kwargs, meta["algo"] != "ppo")
    have = sum(int(t.numel()) for t in weights.values())
    if need > have:
        raise ValueError(
            f"{path}: its policy_kwargs ask for at least {need} weights, its policy.pth holds {have}"
        )
    obs_space, action_space = agent_spaces(meta)
    try:  # SB3 checks some of its arguments with assert
        policy = policy_class(obs_space, action_space, lambda _: 0.0, **kwargs)  # lr: never trained
    except (AssertionError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: its policy_kwargs are not ones {name} takes: {_short(exc)}") from None
    try:
        policy.load_state_dict(weights)
    except RuntimeError as exc:
        what = " ".join(str(exc).split())[:300]
        raise ValueError(f"{path}: its policy.pth does not fit the {name} of model.json: {what}") from None
    policy.set_training_mode(False)
    return policy


def _least_weights(kwargs: dict[str, Any], critics: bool) -> int:
    """A lower bound of the policy's weight count from ``net_arch`` (``n_critics`` qf nets if ``critics``)."""
    arch = kwargs.get("net_arch") or []
    nets = list(arch.values()) if isinstance(arch, dict) else [arch]
    if critics:
        qf = arch.get("qf", []) if isinstance(arch, dict) else arch
        nets += [qf] * (kwargs.get("n_critics", 2) - 1)
    return sum(sum(a * b for a, b in itertools.pairwise(net)) + sum(net) for net in nets)


class _NoOptimizer:
    """Stands in for the policy's optimizer when only ``predict`` is needed."""

    def __init__(self, params: Any, **kwargs: Any) -> None:
        del params, kwargs


def foreign_sidecar(path: Path) -> dict[str, Any]:
    """A sidecar for a zip without ``model.json`` (``trust_pickle`` only): the algo its data names.

    The algo is ``data["policy_class"]["__module__"]``'s (plain JSON), the space the action
    shape's (6: twist, else speeds), the task features the observation width's; the rest defaults.

    Raises:
        ValueError: the data names no policy class of ``SB3_POLICIES``.
    """
    from agents.residual import DEFAULT_RESIDUAL_SCALE
    from youbot_env.sim.observation import OBS_DIM

    doc = zip_settings(path)
    module = _mapping(doc, "policy_class").get("__module__")
    algo = {m: a for a, (m, _) in SB3_POLICIES.items()}.get(module)
    if algo is None:
        raise ValueError(
            f"{path}: its data names no SB3 policy of {sorted(SB3_POLICIES)}, got {_short(module)}"
        )
    space = "twist" if _mapping(doc, "action_space").get("_shape") == [6] else "speeds"
    width = (_mapping(doc, "observation_space").get("_shape") or [0])[0]
    residual = {"residual_scale": DEFAULT_RESIDUAL_SCALE, "space": space, "reward": "task"}
    residual["task_features"] = width != OBS_DIM + (6 if space == "twist" else 9)
    return {"algo": algo, "wrapper": "ResidualPI", "env_kwargs": {}, **residual_of(residual)}


def _mapping(doc: dict[str, Any], key: str) -> dict[str, Any]:
    """``doc[key]`` when it is a mapping, else an empty one."""
    value = doc.get(key)
    return value if isinstance(value, dict) else {}


def _short(x: Any) -> str:
    """``x`` (an exception's message, or a value) on one line, at most 120 characters."""
    text = " ".join(str(x).split()) if isinstance(x, BaseException) else repr(x)
    return text if len(text) <= 120 else text[:117] + "..."
