"""PI, the camera baseline and residual models on the same held-out episodes, each paired with the camera.

Every policy runs ``youbot eval``'s episodes (``train.evaluate.evaluate``: episode i with seed
``--seed + i``) on each id; the last columns compare it with ``camera`` episode by episode
(``train.stats.paired_difference``: the difference in success with its paired-bootstrap 95 %
interval, the episodes only it / only the camera policy won, McNemar's exact p-value).

Usage: ``python benchmarks/hand_baseline.py [--episodes 200] [--seed 1000] [--models A.zip ...]
[--markdown]`` (``--markdown`` writes its section of docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import sys
import time

from report import machine, update_section

from train.evaluate import evaluate
from train.models import require_rl
from train.stats import paired_difference, policy_label

MODELS = ["agents/models/ppo_perturbed/model.zip", "agents/models/sac_perturbed/model.zip"]
ENVS = ["YoubotPickAndPlacePerturbed-v0", "YoubotPickAndPlace-v0"]
TITLE = "Hand baselines beside the residual agents (held-out seeds)"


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
    lines = [
        "| env | policy | successes | 95 % Wilson | contacts / 1k steps | minus camera (paired 95 %) "
        "| only it / only camera | McNemar p |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for env_id in a.env:
        runs = {s: evaluate(s, env_id, a.episodes, a.seed) for s in ["pi", "camera", *a.models]}
        camera = runs["camera"][1].success
        for spec, (doc, stats) in runs.items():
            lo, hi = doc["success_ci95"]
            cells = [
                env_id,
                policy_label(spec),
                f"{doc['successes']}/{doc['episodes']}",
                f"[{lo:.3f}, {hi:.3f}]",
            ]
            cells.append(f"{doc['joint_limit_contacts_per_1k_steps']:.3f}")
            if spec == "camera":
                cells += ["-", "-", "-"]
            else:
                d = paired_difference(stats.success, camera)
                dl, dh = d["ci95"]
                cells += [f"{d['difference']:+.3f} [{dl:+.3f}, {dh:+.3f}]", f"{d['a_only']} / {d['b_only']}"]
                cells.append(f"{d['mcnemar_p']:.2g}")
            lines.append("| " + " | ".join(cells) + " |")
    command = " ".join(["python benchmarks/hand_baseline.py", *sys.argv[1:]])
    body = "\n\n".join(
        [
            f"`{command}` ({machine()}; {time.perf_counter() - start:.0f} s).",
            f"Episodes: seeds {a.seed}-{a.seed + a.episodes - 1} (held out: no training run or gain "
            "sweep uses them). Camera: `agents.CameraPIPolicy` with its default gains.",
            "\n".join(lines),
        ]
    )
    print(body)
    if a.markdown:
        print(f"wrote {update_section(TITLE, body)}")


if __name__ == "__main__":
    main()
