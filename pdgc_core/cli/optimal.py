"""``pdgc optimal MODEL [--grid ...] --out DIR``: solve, check by simulation, save (a row of
:data:`pdgc_core.cli.COMMANDS`; numba's kernels load only when the command runs)."""

from __future__ import annotations

import argparse
import shlex
import sys
from typing import Any

from pdgc_core.cli.common import add_model_arguments, model_from_args, positive_int, seed_int
from pdgc_core.utils.checks import int_at_least

__all__ = ["MAX_CPU_SECONDS", "cmd_optimal", "parse_grid", "setup_optimal"]

# a solve estimated to take longer than this (CPU seconds) needs --yes
MAX_CPU_SECONDS = 1800.0
CERTAINTY_EQUIVALENT = (
    "certainty-equivalent: solved without measurement error, the policy acts on the estimate"
)


def parse_grid(text: str) -> tuple[int, ...]:
    """``"41,41,33"`` -> ``(41, 41, 33)``; each axis needs at least 8 points."""
    try:
        sizes = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"grid must be comma-separated integers, got {text!r}") from None
    if not sizes or min(sizes) < 8:
        raise argparse.ArgumentTypeError(f"every grid axis needs at least 8 points, got {text!r}")
    return sizes


def cmd_optimal(args: argparse.Namespace) -> int:
    from pdgc_core.cli.common import Output, check_paths, format_kind, print_json
    from pdgc_core.core.memory import check_fits, simulate_bytes
    from pdgc_core.optimal.policy import FORMAT, OptimalPolicy
    from pdgc_core.strategies.evaluate import SIMULATE_CHUNK
    from pdgc_core.utils.files import check_output_folder

    check_paths([Output("--out", args.out, format_kind(FORMAT))])
    spec = model_from_args(args)
    check_output_folder(args.out, "--out")  # a folder: optimal.npz and optimal.json go in it
    if args.episodes:  # the check's episodes must fit before the solve is spent
        check_fits(
            simulate_bytes(spec, args.episodes, chunk=SIMULATE_CHUNK), f"{args.episodes} check episodes"
        )
    policy = OptimalPolicy(_solve(args, spec))
    result = _validation(args, spec, policy)
    command = "pdgc " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    policy.save(args.out, command=command, validation=result, **_noise_note(spec))
    if args.json:
        print_json(result)
    else:
        print(_summary(args, spec, policy, result))
    return 0


def _solve(args: argparse.Namespace, spec: Any) -> Any:
    """The solve, its estimate said on stderr, refused past :data:`MAX_CPU_SECONDS` without --yes."""
    from pdgc_core.optimal.solve import TooSlow, solve
    from pdgc_core.utils.progress import progress_bar

    def say_estimate(cpu: float) -> None:
        if not args.quiet:
            print(f"{spec.name}: about {cpu:.0f} CPU-s estimated for the solve", file=sys.stderr)

    bound = None if args.yes else MAX_CPU_SECONDS
    try:
        with progress_bar(
            spec.max_steps, f"{spec.name} DP steps", enabled=not args.quiet, unit="step"
        ) as bar:
            return solve(
                spec,
                args.grid,
                args.nodes,
                threads=args.threads,
                progress=bar.update,
                max_seconds=bound,
                estimate=say_estimate,
            )
    except TooSlow as err:
        raise ValueError(f"{err}; add --yes to run it anyway") from None


def _validation(args: argparse.Namespace, spec: Any, policy: Any) -> dict[str, Any]:
    """The solve's numbers and, with --episodes, the policy's simulated mean."""
    from pdgc_core.optimal.validate import start_value
    from pdgc_core.strategies.evaluate import evaluate

    sol = policy.solution
    result: dict[str, Any] = {
        "model": spec.key,
        "grid": list(sol.grid_shape),
        "nodes": sol.nodes,
        "solve_seconds": round(sol.seconds, 2),
        "memory_mb": round(sol.nbytes / 1e6, 1),
        "dp_value": start_value(sol, args.episodes, args.seed),
    }
    if spec.obs_noise > 0:
        # the DP's value is that of the problem without measurement error; the simulated mean
        # below is the certainty-equivalent policy's under it
        result.update(
            dp_value_without_measurement_error=result.pop("dp_value"), measurement_error=CERTAINTY_EQUIVALENT
        )
    if args.episodes:
        row = evaluate(spec, {policy.label: policy}, args.episodes, args.seed).summary.iloc[0]
        result.update(
            episodes=args.episodes,
            simulated_mean_reward=float(row["mean_reward"]),
            ci_low=float(row["ci_low"]),
            ci_high=float(row["ci_high"]),
            survival=float(row["survival"]),
        )
    return result


def _summary(args: argparse.Namespace, spec: Any, policy: Any, result: dict[str, Any]) -> str:
    from pdgc_core.optimal.solve import quadrature_text

    sol = policy.solution
    sim = (
        f"; simulated {result['simulated_mean_reward']:.3f} "
        f"[{result['ci_low']:.3f}, {result['ci_high']:.3f}] on {args.episodes} episodes"
        if args.episodes
        else ""
    )
    value = (
        f"DP value {result['dp_value']:.3f}"
        if "dp_value" in result
        else f"DP value without measurement error {result['dp_value_without_measurement_error']:.3f} "
        f"({CERTAINTY_EQUIVALENT})"
    )
    return (
        f"{spec.name}: grid {'x'.join(map(str, sol.grid_shape))}, {quadrature_text(sol.nodes)}, "
        f"{sol.seconds:.1f} s, {result['memory_mb']} MB; {value}{sim}; policy in {args.out}"
    )


def _noise_note(spec: Any) -> dict[str, str]:
    return {"measurement_error": CERTAINTY_EQUIVALENT} if spec.obs_noise > 0 else {}


def setup_optimal(p: argparse.ArgumentParser) -> None:
    """The arguments of ``pdgc optimal``."""
    add_model_arguments(p)
    p.add_argument(
        "--grid",
        type=parse_grid,
        metavar="N[,N,N]",
        help="points per species axis (default: Model 1 801; Models 2-4 41,41,61)",
    )
    p.add_argument(
        "--nodes",
        type=lambda text: int_at_least(text, 0, "nodes"),
        metavar="Q",
        help="Gauss-Hermite nodes per shock; 0: the exact expectation (default: Model 1 24; Models 2-4 0)",
    )
    p.add_argument("--threads", type=positive_int, default=2, metavar="N", help="numba threads (at most 2)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for optimal.npz and optimal.json")
    p.add_argument(
        "--episodes",
        type=lambda text: int_at_least(text, 0, "episodes"),
        default=1000,
        metavar="N",
        help="episodes to check by simulation (0: none)",
    )
    p.add_argument("--seed", type=seed_int, default=0, metavar="S", help="seed of the check's episodes")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument(
        "--yes",
        action="store_true",
        help=f"solve even when the estimate exceeds {MAX_CPU_SECONDS / 60:.0f} CPU-minutes",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_optimal)
