"""Loading a model runs no code from it: a crafted zip given to every entry point that reads models.

The crafted zip is the issue's: a copy of the shipped PPO model whose ``data`` has the
``lr_schedule`` ``":serialized:"`` entry replaced by a pickle whose ``__reduce__`` calls
``os.system`` to create a marker file. SB3's own ``load`` runs it (the first test shows the
payload is live); every project entry point must leave the marker absent.
"""

from __future__ import annotations

import base64
import json
import os
import pickle
import shlex
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from train.evaluate import check_policy, evaluate
from train.models import load_policy, load_predictor
from youbot_env.capstone.cli import main

MODELS = Path(__file__).parents[1] / "agents" / "models"
SHORT = {"reward_weights": {"joint_limit": 1.0}, "max_episode_steps": 5}
"""The crafted model's env kwargs: the shipped model's, episodes cut to 5 steps (quick entry points)."""


class Payload:
    """Unpickles as ``os.system("touch MARKER")``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[object, tuple[str]]:
        return os.system, (f"touch {shlex.quote(str(self.marker))}",)


def craft(folder: Path, marker: Path, sidecar: bool = True, name: str = "model.zip") -> Path:
    """The shipped PPO zip with the payload as its ``lr_schedule`` (and its sidecar, unless not)."""
    folder.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(MODELS / "ppo_perturbed" / "model.zip") as z:
        entries = {info.filename: z.read(info) for info in z.infolist()}
    data = json.loads(entries["data"])
    data["lr_schedule"][":serialized:"] = base64.b64encode(pickle.dumps(Payload(marker))).decode()
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(folder / name, "w") as z:
        for entry, raw in entries.items():
            z.writestr(entry, raw)
    if sidecar:
        meta = json.loads((MODELS / "ppo_perturbed" / "model.json").read_text())
        (folder / "model.json").write_text(json.dumps({**meta, "env_kwargs": SHORT}))
    return folder / name


@pytest.fixture
def marker(tmp_path: Path) -> Path:
    return tmp_path / "payload-ran"


def test_the_crafted_zip_runs_its_payload_under_sb3s_own_load(tmp_path: Path, marker: Path) -> None:
    zip_path = craft(tmp_path / "m", marker)
    load_policy(str(zip_path), trust_pickle=True)
    assert marker.exists()


def test_an_env_id_in_model_json_imports_no_module_it_names(
    tmp_path: Path, marker: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``"module:id"`` in a given sidecar would import ``module`` (gym.make's form): refused first."""
    (tmp_path / "evilmod.py").write_text(f"import pathlib\npathlib.Path({str(marker)!r}).touch()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    zip_path = craft(tmp_path / "m", tmp_path / "unused")
    meta = json.loads((zip_path.parent / "model.json").read_text())
    meta["env_id"] = "evilmod:YoubotPickAndPlacePerturbed-v0"
    (zip_path.parent / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="a 'module:' prefix other than youbot_env is refused"):
        load_predictor(str(zip_path))
    assert main(["eval", "--policy", str(zip_path), "--episodes", "1"]) == 2
    assert "a 'module:' prefix other than youbot_env is refused" in capsys.readouterr().err
    assert not marker.exists()


def test_python_loaders_run_nothing(tmp_path: Path, marker: Path) -> None:
    zip_path = str(craft(tmp_path / "m", marker))
    assert check_policy(zip_path)["algo"] == "ppo"
    policy, meta = load_predictor(zip_path)
    assert meta["env_kwargs"] == SHORT and type(policy).__name__ == "ActorCriticPolicy"
    with pytest.raises(ValueError, match="SB3's load runs code from the file; pass trust_pickle=True"):
        load_policy(zip_path)
    doc, stats = evaluate(zip_path, "YoubotPickAndPlacePerturbed-v0", 2, 0)
    assert stats.length.tolist() == [5, 5] and doc["episodes"] == 2
    assert not marker.exists()


def test_youbot_eval_and_collect_run_nothing(tmp_path: Path, marker: Path, capsys) -> None:
    zip_path = str(craft(tmp_path / "m", marker))
    assert main(["eval", "--policy", zip_path, "--episodes", "1"]) == 0
    argv = ["collect", "--policy", zip_path, "--episodes", "2", "--dataset-id", "youbot/crafted-v0"]
    pytest.importorskip("minari")
    assert main([*argv, "--out", str(tmp_path / "datasets")]) == 0
    assert "youbot/crafted-v0: 2 episodes, 10 steps" in capsys.readouterr().out
    assert not marker.exists()


@pytest.mark.parametrize("command", ["eval --episodes 1", "collect --dataset-id youbot/x-v0 --episodes 1"])
def test_a_zip_without_sidecar_is_refused_in_one_line(tmp_path: Path, marker: Path, capsys, command) -> None:
    zip_path = str(craft(tmp_path / "m", marker, sidecar=False))
    assert main([*command.split(), "--policy", zip_path, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1, err
    assert f"--policy {zip_path}: no model.json beside it, so youbot train did not write it" in err
    assert "(--trust-pickle loads it anyway)" in err
    assert not marker.exists()


def test_trust_pickle_loads_a_foreign_zip_and_its_help_says_it_runs_code(tmp_path, marker, capsys) -> None:
    zip_path = str(craft(tmp_path / "m", marker, sidecar=False))
    meta = check_policy(zip_path, trust_pickle=True)
    assert (meta["algo"], meta["space"], meta["residual_scale"]) == ("ppo", "twist", 0.2)
    assert meta["task_features"] is True  # its observation is 86 + 6 + 12 wide
    assert not marker.exists()  # checking reads the plain JSON only
    load_predictor(zip_path, trust_pickle=True)
    assert marker.exists()
    with pytest.raises(SystemExit):
        main(["eval", "--help"])
    assert "unpickles its data and so runs any code the file holds" in " ".join(
        capsys.readouterr().out.split()
    )


def test_sweep_evaluations_run_nothing(tmp_path: Path, marker: Path) -> None:
    pytest.importorskip("ray")
    from train import sweep as sw
    from train.sweep_spec import parse_spec

    out = tmp_path / "trial"
    craft(out, marker, name="best_model.zip")
    doc = {"algo": "ppo", "env": "YoubotPickAndPlacePerturbed-v0", "timesteps": 100, "seeds": [0]}
    spec = parse_spec({**doc, "eval": {"episodes": 2, "seed": 1000}})
    row = sw.nominal_metrics(spec, out)
    assert set(row) == {"nominal_success", "nominal_contacts_per_1k_steps"}
    assert json.loads((out / "nominal.json").read_text())["episodes"] == 2
    assert not marker.exists()


def test_resume_reads_checkpoints_of_the_runs_own_folder_only(tmp_path: Path, marker: Path, capsys) -> None:
    """A checkpoint whose model.zip links out of ``--out`` is not resumed: nothing is unpickled."""
    from train.checkpoints import CHECKPOINTS, save_checkpoint

    out = tmp_path / "run"
    out.mkdir()
    (out / "model.json").write_text((MODELS / "ppo_perturbed" / "model.json").read_text())
    model, _ = load_policy(str(MODELS / "ppo_perturbed" / "model.zip"), trust_pickle=True)
    folder = save_checkpoint(model, out, "ppo")
    crafted = craft(tmp_path / "elsewhere", marker)
    (folder / "model.zip").unlink()
    (folder / "model.zip").symlink_to(crafted)
    argv = [
        "train",
        "--algo",
        "ppo",
        "--out",
        str(out),
        "--resume",
        "--timesteps",
        str(model.num_timesteps + 1),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"{out / CHECKPOINTS}" in err and "not a file of the run's own folder" in err, err
    assert not marker.exists()


@pytest.mark.parametrize("name", ["ppo_perturbed", "sac_perturbed", "ppo_hard"])
def test_shipped_models_predict_as_sb3_loads_them_bit_for_bit(name: str) -> None:
    import torch

    path = str(MODELS / name / "model.zip")
    predictor, meta = load_predictor(path)
    model, _ = load_policy(path, trust_pickle=True)  # the shipped files are trusted
    assert meta is not None and meta["space"] == "twist"
    obs = np.random.default_rng(1).uniform(-3, 3, (50, *model.observation_space.shape)).astype(np.float32)
    np.testing.assert_array_equal(
        predictor.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )
    torch.manual_seed(0)
    sampled = model.predict(obs, deterministic=False)[0]
    torch.manual_seed(0)
    np.testing.assert_array_equal(predictor.predict(obs, deterministic=False)[0], sampled)
    assert predictor.observation_space == model.observation_space
    assert predictor.action_space == model.action_space


def test_refusals_name_the_file_and_the_reason(tmp_path: Path) -> None:
    from train.model_files import read_policy

    meta = json.loads((MODELS / "ppo_perturbed" / "model.json").read_text())
    src = MODELS / "ppo_perturbed" / "model.zip"
    with zipfile.ZipFile(src) as z:
        entries = {info.filename: z.read(info) for info in z.infolist()}

    def variant(**changes: bytes) -> Path:
        path = tmp_path / f"v{len(list(tmp_path.iterdir()))}.zip"
        with zipfile.ZipFile(path, "w") as z:
            for entry, raw in {**entries, **changes}.items():
                z.writestr(entry, raw)
        return path

    data = json.loads(entries["data"])
    relu = {":type:": "<class 'abc.ABCMeta'>", ":serialized:": "gASV"}
    cases = [
        (variant(**{"policy.pth": b"\x80\x04K\x01."}), "its policy.pth is not a torch tensor file"),
        (variant(data=b"[1, 2]"), "its data is not a JSON mapping (a list)"),
        (variant(data=b"[" * 100000), "its data is not JSON"),
        (variant(data=json.dumps({**data, "policy_kwargs": {"activation_fn": relu}}).encode()),
         "policy_kwargs key 'activation_fn' is not read without unpickling"),
        (variant(data=json.dumps({**data, "policy_kwargs": {"net_arch": [10**9]}}).encode()),
         "its policy_kwargs ask for at least 1000000000 weights, its policy.pth holds"),
        (variant(data=json.dumps({**data, "policy_kwargs": {"squash_output": True}}).encode()),
         "its policy_kwargs are not ones ActorCriticPolicy takes: squash_output=True is only available"),
        (variant(data=json.dumps({**data, "policy_kwargs": {"net_arch": [32]}}).encode()),
         "its policy.pth does not fit the ActorCriticPolicy of model.json"),
    ]  # fmt: skip
    for path, message in cases:
        with pytest.raises(ValueError, match=None) as info:
            read_policy(path, meta)
        assert str(info.value).startswith(f"{path}: ") and message in str(info.value), info.value
        assert "\n" not in str(info.value)


def test_shipped_zip_copied_is_still_read(tmp_path: Path) -> None:
    """The reader needs no path of its own: a copy with its sidecar loads (tmp_path, no agents/ folder)."""
    shutil.copytree(MODELS / "sac_perturbed", tmp_path / "sac")
    policy, meta = load_predictor(str(tmp_path / "sac" / "model.zip"))
    assert meta["algo"] == "sac" and type(policy).__name__ == "SACPolicy"
