"""The hand baselines and residual models on the same held-out episodes, each paired with the best hand one.

Every policy runs ``youbot eval``'s episodes (``train.evaluate.evaluate``: episode i with seed
``--seed + i``) on each id: the hand baselines of ``train.baselines.BASELINES``, then the models.
The last columns compare each with the best non-privileged hand baseline other than PI on that
id (``train.baselines.best_hand``) episode by episode (``train.stats.paired_difference``: the
difference in success with its paired-bootstrap 95 % interval, the episodes only it / only the
best won, McNemar's exact p-value).

Usage: ``python benchmarks/hand_baseline.py [--env ID ...] [--episodes 200] [--seed 1000]
[--models A.zip ...] [--markdown]`` (``--markdown`` writes its section of docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import Any

from report import machine, update_section

from train.baselines import BASELINES, best_hand
from train.evaluate import evaluate
from train.models import require_rl
from train.stats import paired_difference, policy_label

MODELS = ["agents/models/ppo_perturbed/model.zip", "agents/models/sac_perturbed/model.zip"]
ENVS = ["YoubotPickAndPlacePerturbed-v0", "YoubotPickAndPlace-v0"]
TITLE = "Hand baselines beside the residual agents (held-out seeds)"
HEADER = (
    "| env | policy | successes | % | 95 % Wilson | contacts / 1k steps | minus best (paired 95 %) "
    "| only it / only best | McNemar p |"
)


def table_rows(
    env_id: str,
    specs: list[str],
    episodes: int,
    seed: int,
    extra: Callable[[str, float], str] | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> list[str]:
    """Markdown rows of ``specs`` on ``env_id``, each paired with the best hand baseline among them.

    Args:
        env_id: the env id.
        specs: hand policy names and model zips.
        episodes: episodes per policy, episode i with seed ``seed + i``.
        seed: seed of the first episode.
        extra: an extra last cell of (spec, success rate), e.g. a target; None: no extra column.
        env_kwargs: env arguments over the id's (``EnvConfig`` fields); None: the id's own.
    """
    runs = {s: evaluate(s, env_id, episodes, seed, env_kwargs=env_kwargs) for s in specs}
    hand = {s: {env_id: doc} for s, (doc, _) in runs.items() if s in BASELINES and s != "pi"}
    best = best_hand(hand, env_id)
    rows = []
    for spec, (doc, stats) in runs.items():
        lo, hi = doc["success_ci95"]
        label = BASELINES.get(spec, policy_label(spec)) + (" (best)" if spec == best else "")
        rate = doc["successes"] / doc["episodes"]
        cells = [env_id, label, f"{doc['successes']}/{doc['episodes']}", f"{100 * rate:.1f}"]
        cells += [f"[{lo:.3f}, {hi:.3f}]", f"{doc['joint_limit_contacts_per_1k_steps']:.3f}"]
        if spec == best or best is None:
            cells += ["-", "-", "-"]
        else:
            d = paired_difference(stats.success, runs[best][1].success)
            dl, dh = d["ci95"]
            cells += [f"{d['difference']:+.3f} [{dl:+.3f}, {dh:+.3f}]", f"{d['a_only']} / {d['b_only']}"]
            cells.append(f"{d['mcnemar_p']:.2g}")
        if extra is not None:
            cells.append(extra(spec, rate))
        rows.append("| " + " | ".join(cells) + " |")
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=200, help="episodes per policy and id (default 200)")
    p.add_argument("--seed", type=int, default=1000, help="seed of the first episode (default 1000)")
    p.add_argument("--models", nargs="*", default=MODELS, help="model zips (default: the shipped ones)")
    p.add_argument("--env", nargs="+", default=ENVS, help="env ids (default: perturbed, nominal)")
    p.add_argument("--markdown", action="store_true", help="write the section of docs/benchmarks.md")
    a = p.parse_args()
    if a.models:
        require_rl(torch_threads=1)  # as youbot eval: torch's second thread only spin-waits here
    start = time.perf_counter()
    lines = [HEADER, "|" + "---|" * (HEADER.count("|") - 1)]
    for env_id in a.env:
        lines += table_rows(env_id, [*BASELINES, *a.models], a.episodes, a.seed)
    command = " ".join(["python benchmarks/hand_baseline.py", *sys.argv[1:]])
    body = "\n\n".join(
        [
            f"`{command}` ({machine()}; {time.perf_counter() - start:.0f} s).",
            f"Episodes: seeds {a.seed}-{a.seed + a.episodes - 1} (held out: no training run or gain "
            "sweep uses them). The hand baselines with their default gains.",
            "\n".join(lines),
        ]
    )
    print(body)
    if a.markdown:
        print(f"wrote {update_section(TITLE, body)}")


if __name__ == "__main__":
    main()
