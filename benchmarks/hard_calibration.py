"""The hard id's calibration: the hand baselines and the privileged oracle on held-out seeds.

Every hand baseline of ``train.baselines.BASELINES`` runs ``youbot eval``'s episodes (episode i
with seed ``--seed + i``, 1000-1199 by default: no training run or gain sweep uses them) of
``--env`` (``YoubotPickAndPlaceHard-v0`` by default). The best hand baseline is the non-
privileged policy other than PI with the most successes; every other row is paired with it
episode by episode (the table of ``hand_baseline.py``). The issue-18 targets: PI <= 50 %, each
hand baseline with a memory of the frames (``camera_memory``, and ``camera_identify``, which also
identifies the episode's latency) <= 75 %, oracle >= 95 % (the task is solvable; what the
baselines miss is information). On the hard id camera_identify misses its target (~95 %): it is
the strongest non-learning baseline, the one a learned agent must beat.

Usage: ``python benchmarks/hard_calibration.py [--env ID] [--episodes 200] [--seed 1000]
[--set NAME=VALUE ...] [--markdown]``. ``--set`` calibrates a candidate retune without editing
``perturb.HARD``: each an ``EnvConfig`` field over the id's, its value read as YAML (``--seed 0
--set camera_half_angle=0.35 camera_range=[0.1,0.8]``; choose magnitudes on training seeds, as
the gains are). ``--markdown`` writes the id's own table into its section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import yaml
from hand_baseline import HEADER, table_rows
from report import machine, update_section

from train.baselines import BASELINES
from train.envs import check_env_kwargs

HARD = "YoubotPickAndPlaceHard-v0"
TARGETS = {
    "pi": (None, 0.50),
    "camera_memory": (None, 0.75),
    "camera_identify": (None, 0.75),
    "oracle": (0.95, None),
}
"""(lowest, highest) success rate each row should have on a hard id (issue 18, point 3): the best
hand baseline, the camera policy with any hand-written memory of the frames, at most 75 %."""
TITLE = "Hard id calibration (held-out seeds)"


def meets(rate: float, target: tuple[float | None, float | None]) -> str:
    """``"yes"`` / ``"no"`` for a success rate against a (lowest, highest) target."""
    lo, hi = target
    return "yes" if (lo is None or rate >= lo) and (hi is None or rate <= hi) else "no"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default=HARD, help=f"env id (default {HARD})")
    p.add_argument("--episodes", type=int, default=200, help="episodes per policy (default 200)")
    p.add_argument("--seed", type=int, default=1000, help="seed of the first episode (default 1000)")
    p.add_argument(
        "--set", nargs="+", default=[], metavar="NAME=VALUE", help="EnvConfig fields over the id's"
    )
    p.add_argument("--markdown", action="store_true", help="write the section of docs/benchmarks.md")
    a = p.parse_args()
    overrides = parse_overrides(p, a.set)
    if a.markdown and overrides:
        p.error("--markdown writes the id's own calibration: not with --set")
    try:
        check_env_kwargs(a.env, overrides, "--set")
    except (TypeError, ValueError) as exc:  # an unknown field or a bad value
        p.error(str(exc))
    start = time.perf_counter()

    def target(name: str, rate: float) -> str:
        t = TARGETS.get(name)
        return "-" if t is None else f"{_text(t)}: {meets(rate, t)}"

    lines = [HEADER + " target |", "|" + "---|" * HEADER.count("|")]
    lines += table_rows(a.env, list(BASELINES), a.episodes, a.seed, target, overrides or None)
    command = " ".join(["python benchmarks/hard_calibration.py", *sys.argv[1:]])
    body = "\n\n".join(
        [
            f"`{command}` ({machine()}; {time.perf_counter() - start:.0f} s).",
            f"{a.env}, seeds {a.seed}-{a.seed + a.episodes - 1} "
            f"({'held out' if a.seed >= 1000 else 'TRAINING seeds, not the held-out 1000+'})"
            + (f", with {overrides}. " if overrides else ". ")
            + "The hand baselines of `train.baselines.BASELINES` with their default gains (chosen on "
            "training seeds by `benchmarks/camera_gains.py`); the oracle is the camera policy on "
            "`Engine.camera_truth()` (no latency, dropout or occlusion), privileged.",
            "\n".join(lines),
        ]
    )
    print(body)
    if a.markdown:
        print(f"wrote {update_section(TITLE, body)}")


def parse_overrides(parser: argparse.ArgumentParser, items: list[str]) -> dict[str, Any]:
    """``{name: value}`` of ``--set NAME=VALUE`` items, each value read as YAML (a number, a list...)."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            parser.error(f"--set takes NAME=VALUE items, e.g. camera_half_angle=0.35, got {item!r}")
        out[name] = yaml.safe_load(value)
    return out


def _text(target: tuple[float | None, float | None]) -> str:
    lo, hi = target
    return f">= {100 * lo:.0f} %" if lo is not None else f"<= {100 * (hi or 0):.0f} %"


if __name__ == "__main__":
    main()
