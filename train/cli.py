"""``youbot train``, ``eval`` and ``collect``: the argparse wiring of the ``train`` package's modules.

``youbot_env.capstone.cli`` calls ``add_subcommands`` to add them (and ``youbot sweep``) to the
``youbot`` parser; each parser's description says what its command does. Each command checks its
whole command line first (``youbot_env.capstone.arguments``), before torch is imported or anything
is written, simulated or compiled.
"""

from __future__ import annotations

import argparse
import importlib.util
import time
from pathlib import Path
from typing import Any

import youbot_env
from youbot_env.capstone.arguments import finite_float, writable_file, writable_folder
from youbot_env.core import validate as checks

from .config import (
    ALGOS,
    DEFAULT_ALGO,
    SEED_MAX,
    TRAIN_FLAGS,
    apply_overrides,
    check_keys,
    load_hyperparams,
    positive_int,
)
from .envs import DEFAULT_ID, check_env_id, check_env_kwargs, is_native
from .evaluate import check_policy, evaluate
from .model_files import TRUST_HELP
from .models import require_rl, write_json
from .run_folder import claim, refuse_previous_run
from .stats import format_table

EVAL_COMPILE_SECONDS: float = 33.0
"""The compile time the first ``youbot eval``'s notice quotes, s: the step and PI kernels on a fresh
numba cache (a 2-core machine, ``NUMBA_CACHE_DIR=$(mktemp -d) youbot eval --policy pi``)."""
HAND_NAMES: str = "pi, camera, camera_memory, camera_identify, oracle (privileged)"
"""The ``agents.HAND_POLICIES`` names the help texts list (agents is imported only when a command runs)."""


def _env_overrides(args: argparse.Namespace) -> dict[str, Any]:
    if args.max_episode_steps is None:
        return {}
    return {"max_episode_steps": positive_int(args.max_episode_steps, "--max-episode-steps")}


def _require_rl(torch_threads: int | None, specs: list[str] | None = None) -> None:
    """``require_rl`` unless ``specs`` are all hand policies; its ImportError as a one-line ValueError."""
    from agents import HAND_POLICIES

    if specs is not None and all(spec in HAND_POLICIES for spec in specs):
        return
    try:
        require_rl(torch_threads)
    except ImportError as exc:
        raise ValueError(str(exc)) from None


def _check_flat(env_id: str) -> None:
    """ValueError unless ``env_id`` has the flat observations a residual agent acts on (``is_native``)."""
    if not is_native(env_id):
        flat = [i for i in youbot_env.ENV_IDS if is_native(i)]
        raise ValueError(f"--env {env_id}: a residual agent acts on the flat observations of {flat}")


def _check_train_args(args: argparse.Namespace, overrides: dict[str, Any]) -> None:
    """Check every ``youbot train`` argument that needs neither SB3 nor an env (before torch loads)."""
    check_env_id(args.env, "--env")
    _check_flat(args.env)
    if checks.integer(args.seed, "--seed", low=0) > SEED_MAX:
        raise ValueError(f"--seed must be an integer in [0, 2**32 - 1], got {args.seed}")
    for flag in ("torch_threads", "timesteps", "n_envs", "eval_freq", "eval_episodes", "checkpoint_freq"):
        if getattr(args, flag) is not None:
            positive_int(getattr(args, flag), "--" + flag.replace("_", "-"))
    if args.residual_scale is not None:
        checks.number(args.residual_scale, "--residual-scale", low=0.0, open_low=True)
    writable_folder(args.out, "--out")
    refuse_previous_run(args.out, args.resume, args.overwrite)
    hp = apply_overrides(load_hyperparams(args.algo, args.env, args.config), overrides)
    check_env_kwargs(args.env, {**dict(hp.get("env_kwargs") or {}), **_env_overrides(args)})


def cmd_train(args: argparse.Namespace) -> int:
    """``youbot train``: check the arguments, plan the run, write its files, train, report."""
    overrides = {key: getattr(args, flag) for flag, key in TRAIN_FLAGS.items()}
    _check_train_args(args, overrides)
    if args.seeds is not None:  # the sweep over seeds only
        from .sweep import require_ray, sweep
        from .sweep_spec import seeds_spec

        require_ray()
        sweep(seeds_spec(args, args.seeds), args.out, None, args.resume, args.overwrite, "seeds")
        return 0
    _require_rl(args.torch_threads)
    from .train import plan_run, train, write_run_files

    env_overrides = _env_overrides(args)
    run = plan_run(
        args.algo, args.env, args.seed, args.out, args.config, overrides, env_overrides, args.resume
    )
    check_keys(run.algo, run.hp)
    with claim(args.out, args.resume, args.overwrite):  # the lock; the previous run checked again under it
        write_run_files(run, {k: v for k, v in vars(args).items() if k != "func"})
        progress = all(importlib.util.find_spec(m) is not None for m in ("tqdm", "rich"))
        result = train(run, progress_bar=progress and not args.no_progress_bar)
    rate = result.new_steps / max(result.wall, 1e-9)
    print(
        f"{run.run_name}: {result.steps} steps ({result.new_steps} this run, {rate:.1f} steps/s); "
        f"model in {run.out / 'model.zip'}"
    )
    return 0


def _check_eval_args(args: argparse.Namespace) -> tuple[list[str], int]:
    """(policies, episodes) of ``youbot eval`` after checking every argument (nothing runs before)."""
    episodes = positive_int(args.episodes, "--episodes")
    checks.integer(args.seed, "--seed", low=0)
    check_env_id(args.env, "--env")
    specs = args.compare or ([args.policy] if args.policy else [])
    if not specs:
        raise ValueError("give --policy {pi,camera,PATH.zip} or --compare POLICY [POLICY ...]")
    for spec in specs:
        meta = check_policy(spec, "--compare" if args.compare else "--policy", args.trust_pickle)
        if meta is not None:
            _check_flat(args.env)
        flag = " and --max-episode-steps" if args.max_episode_steps is not None else ""
        where = "--max-episode-steps" if meta is None else f"{spec}: model.json env_kwargs{flag}"
        check_env_kwargs(args.env, {**(meta or {}).get("env_kwargs", {}), **_env_overrides(args)}, where)
    if args.compare and args.out is None:
        raise ValueError("--compare needs --out FILE.png")
    if args.compare and (args.export_csv or args.video):
        raise ValueError("--export-csv and --video record one --policy, not --compare")
    if args.out is not None and not args.compare:
        raise ValueError("--out FILE.png is the plot of --compare; give --json FILE for --policy")
    writable_file(args.json, "--json")
    writable_file(args.out, "--out")
    writable_folder(args.export_csv, "--export-csv")
    writable_folder(args.video, "--video")
    if args.video is not None and importlib.util.find_spec("moviepy") is None:
        raise ValueError("--video needs moviepy: pip install 'youbot-env[video]'")
    return specs, episodes


def cmd_eval(args: argparse.Namespace) -> int:
    """``youbot eval``: score one policy (``--policy``) or compare several (``--compare``).

    Prints the table and the wall time, compiling included and said.
    """
    from youbot_env.core.first_run import compile_timer, mark_compiled, notice_compile

    specs, episodes = _check_eval_args(args)
    _require_rl(1, specs)  # see require_rl
    notice_compile("youbot eval", EVAL_COMPILE_SECONDS)
    start = time.perf_counter()
    record = (None, None) if args.compare else (args.export_csv, args.video)
    with compile_timer() as compiled:
        run = (episodes, args.seed, _env_overrides(args), *record, True, args.trust_pickle)
        results = [evaluate(s, args.env, *run) for s in specs]
    mark_compiled("youbot eval")
    wall = time.perf_counter() - start
    docs = [doc for doc, _ in results]
    print(format_table(docs))
    steps = sum(int(stats.length.sum()) for _, stats in results)
    print(f"wall {wall:.2f} s for {steps} env steps (compiling kernels {compiled.seconds:.1f} s of it)")
    if args.compare:
        from .plots import plot_compare

        plot_compare(args.out, docs, [stats for _, stats in results])
        print(f"wrote {args.out}")
    if args.json:
        write_json(args.json, docs if args.compare else docs[0])
    return 0


def _add_train(sub: Any, fmt: type[argparse.HelpFormatter]) -> None:
    t = sub.add_parser(
        "train",
        help="train a residual RL agent (SB3) on top of the PI controller",
        description="Residual RL: the agent's action, times residual_scale, is added to the PI "
        "action (agents.ResidualPI). Hyperparameters from train/<algo>.yml, then --config, "
        "then the flags. Writes args.json, model.json, TensorBoard logs, checkpoints/ "
        "(checkpoint -> the newest), best_model.zip and model.zip into --out, which it locks "
        "while it runs; an --out that holds a run is refused unless --resume or --overwrite.",
        formatter_class=fmt,
    )
    t.add_argument("--algo", choices=ALGOS, default=DEFAULT_ALGO, help="SB3 algorithm (default %(default)s)")
    t.add_argument("--env", default=DEFAULT_ID, help="Gymnasium env id")
    t.add_argument("--seed", type=int, default=0, help="seed of the model and the training envs")
    t.add_argument("--out", type=Path, required=True, help="output directory")
    t.add_argument("--timesteps", type=int, help="total env steps (default: the yml's n_timesteps)")
    t.add_argument(
        "--config", type=Path, metavar="FILE.yml", help="a mapping, or a table like train/<algo>.yml"
    )
    t.add_argument(
        "--resume",
        action="store_true",
        help="continue from the newest complete checkpoint in --out/checkpoints; checkpoints are "
        "unpickled (SB3's load, the replay buffer), so resume only runs your own youbot train wrote",
    )
    t.add_argument(
        "--overwrite",
        action="store_true",
        help="--out holds a run: remove its files and train anew (without it, or --resume, it is refused)",
    )
    t.add_argument(
        "--n-envs", type=int, help="training envs, lanes of one batched engine (default from the yml)"
    )
    t.add_argument("--eval-freq", type=int, help="env steps between evaluations")
    t.add_argument("--eval-episodes", type=int, help="episodes per evaluation (held-out seeds)")
    t.add_argument("--checkpoint-freq", type=int, help="env steps between checkpoints")
    t.add_argument("--residual-scale", type=finite_float, help="ResidualPI residual_scale")
    t.add_argument("--max-episode-steps", type=int, help="truncate episodes (smoke tests)")
    t.add_argument("--no-progress-bar", action="store_true", help="no SB3 progress bar")
    t.add_argument("--torch-threads", type=int, default=1, help="torch intra-op threads")
    t.add_argument(
        "--seeds", type=int, nargs="+", metavar="SEED", help="one run per seed, as a youbot sweep into --out"
    )
    t.set_defaults(func=cmd_train)


def _add_eval(sub: Any, fmt: type[argparse.HelpFormatter]) -> None:
    e = sub.add_parser(
        "eval",
        help="evaluate the PI controller, the camera baseline or a trained residual agent",
        description=f"Roll out --policy ({HAND_NAMES} or a model zip from youbot train) for --episodes "
        "episodes (episode i uses seed --seed + i); print success rate (95 % Wilson interval), "
        "tracking error and joint-limit contacts; or --compare several policies into a PNG.",
        formatter_class=fmt,
    )
    which = e.add_mutually_exclusive_group()
    which.add_argument("--policy", help=f"{HAND_NAMES}, or PATH.zip written by youbot train")
    which.add_argument(
        "--compare", nargs="+", metavar="POLICY", help=f"policies to compare ({HAND_NAMES}, PATH.zip...)"
    )
    e.add_argument("--env", default=DEFAULT_ID, help="Gymnasium env id")
    e.add_argument("--episodes", type=int, default=20, help="number of episodes")
    e.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    e.add_argument("--json", type=Path, metavar="FILE", help="write the statistics as JSON")
    e.add_argument("--export-csv", type=Path, metavar="DIR", help="write each episode's CSVs (RecordRollout)")
    e.add_argument("--video", type=Path, metavar="DIR", help="record the first episodes as MP4 (moviepy)")
    e.add_argument("--out", type=Path, metavar="FILE.png", help="--compare: the plot")
    e.add_argument("--max-episode-steps", type=int, help="truncate episodes")
    e.add_argument("--trust-pickle", action="store_true", help=TRUST_HELP)
    e.set_defaults(func=cmd_eval)


def cmd_collect(args: argparse.Namespace) -> int:
    """``youbot collect``: check the arguments, collect the episodes into a Minari dataset, report."""
    from .collect import check_collect, collect

    settings = (args.policy, args.env, args.episodes, args.seed, args.dataset_id)
    places = {"out": args.out, "env_kwargs": _env_overrides(args), "overwrite": args.overwrite}
    check_collect(*settings, **places, trust_pickle=args.trust_pickle)
    _require_rl(1, [args.policy])  # see require_rl
    start = time.perf_counter()
    ds = collect(*settings, **places, trust_pickle=args.trust_pickle)
    where = Path(ds.storage.data_path).parent
    print(
        f"{args.dataset_id}: {ds.total_episodes} episodes, {ds.total_steps} steps in {where} "
        f"(wall {time.perf_counter() - start:.1f} s)"
    )
    return 0


def _add_collect(sub: Any, fmt: type[argparse.HelpFormatter]) -> None:
    c = sub.add_parser(
        "collect",
        help="collect episodes of PI, the camera baseline or a residual agent into a Minari dataset",
        description="Run --episodes episodes of --policy on the lanes of the batched engine (episode "
        "i uses seed --seed + i) and write them as the Minari dataset --dataset-id: observations, "
        "the env's normalised actions, rewards, terminations, truncations, infos is_success, Xerr "
        "and cube_event, the env spec and each episode's seed (train.collect).",
        formatter_class=fmt,
    )
    c.add_argument("--policy", required=True, help=f"{HAND_NAMES}, or PATH.zip written by youbot train")
    c.add_argument("--env", default=DEFAULT_ID, help="Gymnasium env id")
    c.add_argument("--episodes", type=int, default=100, help="number of episodes")
    c.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    c.add_argument("--dataset-id", required=True, metavar="NAMESPACE/NAME-vN", help="Minari dataset id")
    c.add_argument(
        "--out", type=Path, metavar="DIR", help="datasets folder (default: Minari's, MINARI_DATASETS_PATH)"
    )
    c.add_argument("--max-episode-steps", type=int, help="truncate episodes")
    c.add_argument("--overwrite", action="store_true", help="replace a dataset of that id (else refused)")
    c.add_argument("--trust-pickle", action="store_true", help=TRUST_HELP)
    c.set_defaults(func=cmd_collect)


def add_subcommands(sub: Any, fmt: type[argparse.HelpFormatter]) -> None:
    """Add ``train``, ``eval``, ``collect`` and ``sweep`` to the ``youbot`` parser's subparsers ``sub``."""
    from .sweep import add_sweep_parser

    _add_train(sub, fmt)
    _add_eval(sub, fmt)
    _add_collect(sub, fmt)
    add_sweep_parser(sub, fmt)
