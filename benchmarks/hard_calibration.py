"""The hard id's calibration: PI, the camera baselines and the privileged oracle on held-out seeds.

Every hand baseline of ``train.baselines.BASELINES`` runs ``youbot eval``'s episodes (episode i with
seed ``--seed + i``, 1000-1199 by default: no training run or gain sweep uses them) of
``--env`` (``YoubotPickAndPlaceHard-v0`` by default). The best hand baseline is the
non-privileged policy other than PI with the most successes (``train.baselines.best_hand``); every
other row is paired with it episode by episode (``train.stats.paired_difference``: difference
in success with its paired-bootstrap 95 % interval, the episodes only it / only the best won,
McNemar's exact p-value). The issue-18 targets: PI <= 50 %, the camera policy with a memory
of the last frame <= 75 %, oracle >= 95 % (the task is solvable; what the baselines miss is
information). ``camera_identify``, which also identifies the episode's latency, has no target:
it is the strongest non-learning baseline a learned agent must beat.

Usage: ``python benchmarks/hard_calibration.py [--env ID] [--episodes 200] [--seed 1000]
[--markdown]`` (``--markdown`` writes its section of docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import sys
import time

from report import machine, update_section

from train.baselines import BASELINES, best_hand
from train.evaluate import evaluate
from train.stats import paired_difference

HARD = "YoubotPickAndPlaceHard-v0"
TARGETS = {"pi": (None, 0.50), "camera_memory": (None, 0.75), "oracle": (0.95, None)}
"""(lowest, highest) success rate each row should have on the hard id (issue 18, point 3): the
issue's best hand baseline is the camera policy plus a memory of the last frame."""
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
    p.add_argument("--markdown", action="store_true", help="write the section of docs/benchmarks.md")
    a = p.parse_args()
    start = time.perf_counter()
    runs = {name: evaluate(name, a.env, a.episodes, a.seed) for name in BASELINES}
    best = best_hand({n: {a.env: doc} for n, (doc, _) in runs.items() if n != "pi"}, a.env)
    lines = [
        "| policy | successes | % | 95 % Wilson | minus best (paired 95 %) | only it / only best "
        "| McNemar p | target |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, (doc, stats) in runs.items():
        lo, hi = doc["success_ci95"]
        rate = doc["successes"] / doc["episodes"]
        label = BASELINES[name] + (" (best)" if name == best else "")
        cells = [label, f"{doc['successes']}/{doc['episodes']}", f"{100 * rate:.1f}", f"[{lo:.3f}, {hi:.3f}]"]
        if name == best:
            cells += ["-", "-", "-"]
        else:
            d = paired_difference(stats.success, runs[best][1].success)
            dl, dh = d["ci95"]
            cells += [f"{d['difference']:+.3f} [{dl:+.3f}, {dh:+.3f}]", f"{d['a_only']} / {d['b_only']}"]
            cells.append(f"{d['mcnemar_p']:.2g}")
        target = TARGETS.get(name)
        cells.append("-" if target is None else f"{_text(target)}: {meets(rate, target)}")
        lines.append("| " + " | ".join(cells) + " |")
    command = " ".join(["python benchmarks/hard_calibration.py", *sys.argv[1:]])
    body = "\n\n".join(
        [
            f"`{command}` ({machine()}; {time.perf_counter() - start:.0f} s).",
            f"{a.env}, seeds {a.seed}-{a.seed + a.episodes - 1} "
            f"({'held out' if a.seed >= 1000 else 'TRAINING seeds, not the held-out 1000+'}). "
            "The hand baselines of `train.baselines.BASELINES` with their default gains (chosen on "
            "training seeds by `benchmarks/camera_gains.py`); the oracle is the camera policy on "
            "`Engine.camera_truth()` (no latency, dropout or occlusion), privileged.",
            "\n".join(lines),
        ]
    )
    print(body)
    if a.markdown:
        print(f"wrote {update_section(TITLE, body)}")


def _text(target: tuple[float | None, float | None]) -> str:
    lo, hi = target
    return f">= {100 * lo:.0f} %" if lo is not None else f"<= {100 * (hi or 0):.0f} %"


if __name__ == "__main__":
    main()
