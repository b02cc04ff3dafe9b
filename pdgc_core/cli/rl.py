"""``pdgc train`` and ``pdgc smooth``, rows of :data:`pdgc_core.cli.COMMANDS`.

Importing this module needs no torch (the presets are plain data); the commands import
the training code when they run."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path
from typing import Any

from pdgc_core.cli.common import (
    FOLDER,
    Output,
    add_model_arguments,
    add_runner_options,
    check_paths,
    format_kind,
    model_from_args,
    positive_int,
    runner_from_args,
    seed_int,
)
from pdgc_core.cli.flags import add_field_flag, add_settings_flags, settings_from_args
from pdgc_core.rl.presets import FLAG_FIELDS, Preset

__all__ = [
    "add_preset_flags",
    "cmd_smooth",
    "cmd_train",
    "seed_list",
    "setup_smooth",
    "setup_train",
    "train_settings_from_args",
    "tune_settings_from_args",
]


def _command_line() -> str:
    return "pdgc " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def _run_seed_tasks(args: argparse.Namespace, tasks: list[Any], what: str) -> int:
    """Run per-seed tasks on the runner; one line per seed, one error line per failure."""
    from pdgc_core.study.seed_tasks import forget_unfinished

    runner = runner_from_args(args, progress=not args.quiet and sys.stderr.isatty())
    rows_dir = Path(args.out) / "tasks"
    forget_unfinished(tasks, rows_dir)
    report = runner.run(tasks, rows_dir)
    for task in tasks:
        path = rows_dir / f"{task.key}.json"
        if path.is_file():
            print(what.format(**json.loads(path.read_text())))
    for key, message in report.failed.items():
        sys.stderr.write(f"pdgc: error: {key}: {message}\n")
    print(f"{len(tasks)} seeds: {report}")
    return 0 if report.ok else 1


def add_preset_flags(p: argparse.ArgumentParser) -> None:
    """One flag per field of :class:`~pdgc_core.rl.presets.Preset` (``--n-envs 64``,
    ``--normalize-obs``/``--no-normalize-obs``), each overriding the chosen preset."""
    group = p.add_argument_group("hyperparameters (each overrides the one of --preset)")
    for f in FLAG_FIELDS:
        add_field_flag(group, f, "--" + f.name.replace("_", "-"), argparse.SUPPRESS, show_default=False)


# the algorithms of pdgc_core.rl.algorithms, named here so that the parser needs no torch
ALGORITHM_NAMES = ("ppo", "sac", "td3", "tqc", "recurrent-ppo")


def _other_fields() -> tuple[Any, ...]:
    """The fields of the other algorithms' presets that PPO's preset lacks (their own flags)."""
    from dataclasses import fields

    from pdgc_core.rl.algos.registry import OffPolicyPreset, RecurrentPreset

    ppo = {f.name for f in fields(Preset)}
    seen: dict[str, Any] = {}
    for cls in (OffPolicyPreset, RecurrentPreset):
        for f in fields(cls):
            if f.name not in ppo and f.name not in seen:
                seen[f.name] = f
    return tuple(seen.values())


_ALGO_FIELDS: tuple[Any, ...] = ()


def _add_algo_flags(p: argparse.ArgumentParser) -> None:
    """Flags of the fields only SAC, TD3, TQC or RecurrentPPO have (``--buffer-size`` ...)."""
    global _ALGO_FIELDS
    _ALGO_FIELDS = _other_fields()
    group = p.add_argument_group("settings of the other algorithms (--algo sac|td3|tqc|recurrent-ppo)")
    for f in _ALGO_FIELDS:
        add_field_flag(group, f, "--" + f.name.replace("_", "-"), argparse.SUPPRESS, show_default=False)


def _announce_rounding(settings: Any, quiet: bool) -> None:
    """PPO learns in whole rollouts: say what ``--steps`` becomes when it is not a multiple."""
    rollout, steps = settings.preset.rollout_size, settings.steps
    if steps % rollout and not quiet:
        total = -(-steps // rollout) * rollout
        print(
            f"note: PPO learns in whole rollouts of {rollout} steps (preset {settings.preset.name}); "
            f"--steps {steps} trains {total} steps",
            file=sys.stderr,
        )


def train_settings_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~pdgc_core.rl.algos.settings.TrainSettings` of ``pdgc train``'s flags: its own
    (a flag not given: the field's default), its preset with the hyperparameter flags given;
    flags of another algorithm's preset are refused by name."""
    from dataclasses import fields, replace

    from pdgc_core.rl.algos.registry import algorithm_preset
    from pdgc_core.rl.algos.settings import TrainSettings

    named = settings_from_args(args, TrainSettings)
    overrides = _algo_overrides(args, named.algo, fields(type(named.preset)))
    return replace(named, preset=algorithm_preset(named.algo, named.preset, **overrides))


def cmd_train(args: argparse.Namespace) -> int:
    from pdgc_core.rl.algos.registry import ALGORITHMS
    from pdgc_core.rl.filenames import AGENT_FORMAT
    from pdgc_core.rl.train import ResumeError, check_memory, train
    from pdgc_core.utils.files import check_output_folder

    settings = train_settings_from_args(args)
    algo = settings.algo
    logs = [Output("--tensorboard", args.tensorboard, FOLDER)]  # None: not given, not checked
    kind = format_kind(AGENT_FORMAT)
    check_paths(_outputs(args.out, args.seeds, kind) + logs)
    spec = model_from_args(args)
    check_output_folder(args.out, "--out")
    if args.tensorboard is not None:
        check_output_folder(args.tensorboard, "--tensorboard")
    check_memory(spec, settings.preset, settings.stack, settings.time_feature, settings.eval_episodes, algo)
    if algo in ("ppo", "recurrent-ppo"):
        _announce_rounding(settings, args.quiet)
    if args.seeds is not None:
        return _train_seeds(args, spec, settings)
    try:
        result = train(
            spec, settings, args.out, resume=args.resume, progress=not args.quiet and sys.stderr.isatty(),
            command=_command_line(), tensorboard=args.tensorboard,
        )  # fmt: skip
    except ResumeError as err:
        raise ValueError(err.cli) from None
    what = spec.name if algo == "ppo" else f"{spec.name} ({ALGORITHMS[algo].summary})"
    if settings.converge:
        what += " (converged)" if result.converged else " (not converged: the cap --steps was reached)"
    print(
        f"{what}: {result.steps} steps in {result.seconds:.0f} s; best held-out honest reward "
        f"{result.best_eval_reward:.3f} at {result.best_steps} steps; "
        f"{'policy' if algo == 'ppo' else 'agent'} in {result.out_dir}"
    )
    return 0


def _train_seeds(args: argparse.Namespace, spec: Any, settings: Any) -> int:
    """``pdgc train --seeds``: one resumable task per seed on the runner."""
    from pdgc_core.study.seed_tasks import train_tasks

    if args.resume:
        raise ValueError("--seeds resumes each unfinished seed by itself; drop --resume")
    tasks = train_tasks(spec, settings, args.seeds, args.out, tensorboard=args.tensorboard)
    line = "seed {seed}: best held-out honest reward {best_eval_reward:.3f}; policy in {out}"
    return _run_seed_tasks(args, tasks, line)


def _algo_overrides(args: argparse.Namespace, algo: str, fields_of: Any) -> dict[str, Any]:
    given = {f.name for f in (*FLAG_FIELDS, *_ALGO_FIELDS) if hasattr(args, f.name)}
    known = {f.name for f in fields_of}
    wrong = sorted(given - known)
    if wrong:
        flags = ", ".join("--" + w.replace("_", "-") for w in wrong)
        raise ValueError(f"--algo {algo} takes no {flags}")
    return {name: getattr(args, name) for name in sorted(given)}


def _outputs(out: str, seeds: list[int] | None, kind: str) -> list[Output]:
    """``--out``: the saved folder, or with ``--seeds`` a plain folder of ``seed<S>`` ones."""
    from pdgc_core.study.seed_tasks import seed_dir

    if seeds is None:
        return [Output("--out", out, kind)]
    return [Output("--out", out, FOLDER), *(Output("--out", seed_dir(out, s), kind) for s in seeds)]


def _check_new_gp_folder(out: Path) -> None:
    """Like ``train``: refuse a folder that already holds a saved policy, before any work."""
    from pdgc_core.utils.files import check_output_folder

    check_output_folder(out, "--out")
    if any((out / name).exists() for name in ("gp.json", "gp.npz", "manifest.json")):
        raise ValueError(f"--out {out} already holds a saved GP policy; choose a new folder")


def cmd_smooth(args: argparse.Namespace) -> int:
    from pdgc_core.rl.algos.agent import load_agent
    from pdgc_core.rl.gp import FIT_PHASES, GP_FORMAT, fit_gp
    from pdgc_core.utils.progress import progress_bar

    check_paths(_outputs(args.out, args.seeds, format_kind(GP_FORMAT)), [("--ppo", args.ppo)])
    spec = model_from_args(args)
    out = Path(args.out)
    if args.seeds is not None:
        from pdgc_core.study.seed_tasks import smooth_tasks

        tasks = smooth_tasks(spec, args.seeds, args.ppo, args.out, episodes=args.episodes)
        return _run_seed_tasks(args, tasks, "seed {seed}: PPO+GP policy in {out}")
    _check_new_gp_folder(out)
    ppo = load_agent(args.ppo)  # any algorithm's agent
    if (ppo.spec.key, ppo.spec.variant) != (spec.key, spec.variant):
        raise ValueError(
            f"--ppo {args.ppo} was trained on {ppo.spec.name}, not {spec.name}: "
            f"smooth it with 'pdgc smooth {ppo.spec.key}{_variant_flag(ppo.spec)} ...'"
        )
    with progress_bar(len(FIT_PHASES), "smooth", enabled=not args.quiet, ticking=True) as bar:
        gp, scatter = fit_gp(spec, ppo, seed=args.seed, n_episodes=args.episodes, progress=bar.update)
    gp.save(out, scatter=scatter, command=_command_line())
    print(f"{spec.name}: GP fitted on {len(scatter)} grid points; policy in {args.out}")
    return 0


def _variant_flag(spec: Any) -> str:
    return f" --variant {spec.variant}" if spec.variant else ""


def seed_list(text: str) -> list[int]:
    """``--seeds`` values: ``0-4``, ``0,2,7``."""
    from pdgc_core.study.across_seeds import parse_seeds

    try:
        return parse_seeds(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _add_seed_options(p: Any, seed_help: str, seeds_help: str) -> None:
    group = p.add_mutually_exclusive_group()
    group.add_argument("--seed", type=seed_int, default=0, metavar="S", help=seed_help)
    group.add_argument("--seeds", type=seed_list, metavar="LIST", help=seeds_help)
    add_runner_options(p)  # where the seeds of --seeds run


def setup_train(p: argparse.ArgumentParser) -> None:
    """``pdgc train``: the flags of :class:`~pdgc_core.rl.algos.settings.TrainSettings` (made from its
    fields), the preset's and the other algorithms' hyperparameters, and the run's own options."""
    from pdgc_core.rl.algos.settings import TrainSettings

    add_model_arguments(p)
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument(
        "--seeds", type=seed_list, metavar="LIST",
        help="train one agent per seed (e.g. 0-4 or 0,2,7) into DIR/seed<S>, resumable per seed",
    )  # fmt: skip
    add_settings_flags(p, TrainSettings, "what is trained", place={"seed": seeds})
    p.add_argument("--out", required=True, metavar="DIR", help="folder for policy, curve, checkpoints")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--tensorboard", metavar="DIR", default=None,
        help="write SB3's TensorBoard logs to DIR (view: tensorboard --logdir DIR; default off)",
    )  # fmt: skip
    add_runner_options(p)  # where the seeds of --seeds run
    add_preset_flags(p)
    _add_algo_flags(p)
    p.set_defaults(func=cmd_train)


def setup_smooth(p: argparse.ArgumentParser) -> None:
    add_model_arguments(p)
    p.add_argument(
        "--ppo", required=True, metavar="DIR", help="an agent folder written by 'pdgc train' (any --algo)"
    )
    p.add_argument(
        "--out", required=True, metavar="DIR", help="new folder for the GP policy (not overwritten)"
    )
    seeds_help = "smooth DIR/seed<S> into OUT/seed<S> for each seed S (windows from episodes of seed S)"
    _add_seed_options(p, "seed of the episodes for windows", seeds_help)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--episodes", type=positive_int, default=100, metavar="N",
        help="PPO episodes that fix the popular windows (default %(default)s)",
    )  # fmt: skip
    p.set_defaults(func=cmd_smooth)


# -- pdgc tune-agent ----------------------------------------------------------------------------
def _fix_value(text: str) -> Any:
    """A ``--fix`` value: an integer, a number, layer sizes ``64,64``, or a word."""
    if "," in text:
        return [int(v) for v in text.split(",") if v.strip()]
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            continue
    return text


def tune_settings_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~pdgc_core.rl.algos.tune.TuneSettings` of ``pdgc tune-agent``'s flags (a
    flag not given: the field's default), its MODEL and its ``--fix`` items."""
    from pdgc_core.rl.algos.tune import TuneSettings

    spec = model_from_args(args)
    if spec.variant or args.param:
        raise ValueError("tune-agent tunes the models as they are: drop --variant and --param")
    fixed = {}
    for item in args.fix:
        name, sep, text = item.partition("=")
        if not sep or not name.strip() or not text.strip():
            raise ValueError(f"--fix needs NAME=VALUE (e.g. n_envs=64), got {item!r}")
        fixed[name.strip()] = _fix_value(text.strip())
    return settings_from_args(args, TuneSettings, model=spec.key, fixed=fixed)


def cmd_tune_agent(args: argparse.Namespace) -> int:
    from pdgc_core.cli.common import print_json
    from pdgc_core.rl.algos.tune import tune_agent

    settings = tune_settings_from_args(args)
    runner = runner_from_args(args, progress=not args.quiet and sys.stderr.isatty())
    result = tune_agent(
        settings, args.trials, args.storage, args.out, workers=runner.workers, backend=runner.backend,
        address=runner.address, progress=runner.progress,
    )  # fmt: skip
    if args.json:
        print_json(result)
    else:
        print(
            f"{result['study']}: {result['trials']} trials ({result['complete']} complete, "
            f"{result['pruned']} pruned, {result['fail']} failed; {result['cpu_s']:.0f} CPU-s); best trial "
            f"{result['best_trial']}: held-out honest mean {result['best_value']}, "
            f"agent in {result['best_agent']}"
        )
    for key, message in result["failures"].items():
        sys.stderr.write(f"pdgc: error: {key}: {message}\n")
    return 0 if not result["failures"] else 1


def setup_tune_agent(p: argparse.ArgumentParser) -> None:
    """``pdgc tune-agent``: the flags of :class:`~pdgc_core.rl.algos.tune.TuneSettings` (made
    from its fields), the study's own options and the runner's."""
    from pdgc_core.rl.algos.tune import TuneSettings

    add_model_arguments(p)
    p.add_argument("--trials", type=positive_int, required=True, metavar="N", help="trials in all")
    p.add_argument(
        "--storage", required=True, metavar="FILE",
        help="SQLite file of the study (created, or resumed: the same command continues it)",
    )  # fmt: skip
    p.add_argument("--out", metavar="DIR", help="trials' agents and rows (default: FILE's stem + _trials)")
    add_settings_flags(p, TuneSettings, "what defines the study (recorded; a resume must match)")
    p.add_argument(
        "--fix", action="append", default=[], metavar="NAME=VALUE",
        help="a preset setting held fixed, not searched (e.g. n_envs=64, net_arch=64,64)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_runner_options(p, "trials at once (a round of asked trials)", default_workers=1)
    p.set_defaults(func=cmd_tune_agent)
