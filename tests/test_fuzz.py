"""Every file reader, fuzzed: each generated input is read or refused with the project's one-line error.

The inputs and readers are ``benchmarks/fuzz_readers.py``'s (which runs 10,000 per reader); here
a few hundred per reader, so the suite catches a reader that raises anything else, hangs or
writes a file.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytest.importorskip("hypothesis")
pytest.importorskip("stable_baselines3")

_spec = importlib.util.spec_from_file_location(
    "fuzz_readers", Path(__file__).parents[1] / "benchmarks" / "fuzz_readers.py"
)
fuzz_readers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fuzz_readers)

EXAMPLES = 300


@pytest.mark.parametrize("name", list(fuzz_readers.readers()))
def test_reader_reads_or_refuses_every_input(name: str) -> None:
    if name == "sweep spec":
        pytest.importorskip("ray")
    counts, bad = fuzz_readers.fuzz(name, EXAMPLES, seed=1)
    assert bad == []
    assert counts["other"] == counts["hang"] == counts["wrote"] == 0
    assert counts["read"] + counts["refused"] == EXAMPLES
    assert counts["read"] > 0 and counts["refused"] > 0  # both kinds of input are generated


def test_the_fuzz_counts_what_is_not_a_refusal(tmp_path: Path) -> None:
    """The tally can fail: a reader raising KeyError, or writing a file, is counted as such."""

    def raises(work: Path, example: object) -> None:
        raise KeyError(example)

    def writes(work: Path, example: object) -> None:
        (work / "out.txt").write_text("x")

    assert fuzz_readers.outcome(raises, 1, tmp_path)[0] == "other"
    assert fuzz_readers.outcome(writes, 1, tmp_path)[0] == "wrote"
    assert fuzz_readers.outcome(lambda w, e: int("x"), 1, tmp_path) == (
        "refused",
        "invalid literal for int() with base 10: 'x'",
    )


@pytest.mark.parametrize(
    ("name", "raw", "message"),
    [
        ("config.yml", b"[" * 3000 + b"]" * 3000, "over 1000000 characters or 64 levels of [ and {"),
        ("config.json", b'{"a": ' + b"[" * 100_000 + b"]" * 100_000 + b"}", "levels of [ and {"),
        ("config.yml", b"default: {n_envs: 2}\nYoubotPickAndPlacePerturbed-v0: 817454\n",
         "YoubotPickAndPlacePerturbed-v0 must be a mapping of hyperparameters, not int"),
        ("config.yml", b"default: {n_envs: 2}\nYoubotPickAndPlacePerturbed-v0: [1]\n", "not list"),
    ],
)  # fmt: skip
def test_fuzz_findings_in_train_configs_are_one_line(
    tmp_path: Path, name: str, raw: bytes, message: str
) -> None:
    """Inputs the fuzz found raising RecursionError or AttributeError (or taking seconds) before."""
    from train.config import load_hyperparams

    (tmp_path / name).write_bytes(raw)
    with pytest.raises(ValueError) as info:
        load_hyperparams("sac", "YoubotPickAndPlacePerturbed-v0", tmp_path / name)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_fuzz_finding_in_check_sidecars_is_one_line(tmp_path: Path) -> None:
    from youbot_env.capstone.check_csv import read_input

    row = ",".join(["1", "0", "0", "0", "1", "0", "0", "0", "1", "0", "0", "0", "0"])
    (tmp_path / "a.csv").write_text(f"{row}\n{row}\n")
    (tmp_path / "a.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match=r"a\.json: expected JSON with 'cube_initial' and 'cube_goal'"):
        read_input(tmp_path / "a.csv")
