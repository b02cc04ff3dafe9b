"""The one list of the study's outputs: every figure, table and data file the notebooks
write, which notebook writes it, what it shows and the paper's figure it reproduces.

:func:`pdgc_core.publish.plotting.save_figure` and :func:`~pdgc_core.publish.plotting.save_table` refuse a
name that is not here; :data:`pdgc_core.publish.reproduce.EXPECTED_OUTPUTS` and the table in
``docs/notebooks.md`` (:func:`docs_table`, checked by the tests) are derived from it.
To add an output: add one :class:`Output` row to :data:`OUTPUTS` and run
``python -c "from pdgc_core.publish.outputs import update_docs; update_docs('docs/notebooks.md')"``.

Where a run's outputs go: only the paper profiles of ``pdgc reproduce`` (``make``, ``make
retrain``) write the committed ``figures/``. Any other run has a folder of its own under
``build/``: ``pdgc reproduce --profile smoke`` writes ``build/smoke/figures``
(``BUILD/smoke/figures`` with ``--build``), and a notebook run by hand (JupyterLab, ``profile
= "quick"``) writes ``build/lab/figures``, so a student's run never touches the committed
results; ``$PDGC_FIGURES`` or an explicit folder overrides both (:func:`notebook_figures`,
:func:`profile_figures`). Pages name folders relative to the project (:func:`shown`).
"""

from __future__ import annotations

import functools
import json
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

from pdgc_core.utils.files import atomic_write
from pdgc_core.utils.paths import repo_root

__all__ = [
    "COMMITTED_PROFILES",
    "EXTENSIONS",
    "LAB",
    "MIN_PRINTED_PT",
    "NOTEBOOKS",
    "OUTPUTS",
    "Output",
    "absolute_paths",
    "check_output",
    "docs_table",
    "expected_outputs",
    "files_of",
    "get_output",
    "notebook_figures",
    "printed_widths",
    "profile_figures",
    "shown",
    "update_docs",
]

# file kind -> the extensions written for it
EXTENSIONS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {"figure": ("png", "pdf"), "table": ("csv", "tex"), "data": ("json",)}
)

# notebook -> the section of the paper it retells
NOTEBOOKS: Mapping[str, str] = MappingProxyType(
    {
        "01_classical_management": "Text Box 1, introduction",
        "02_models": "Sec. 2",
        "03_reinforcement_learning": "Sec. 3",
        "04_methods": "Sec. 4",
        "05_results": "Sec. 5, Apps. A-B",
        "06_stability": "Sec. 4 (stability analysis), Sec. 5.2",
        "07_optimal": "Sec. 7 (beyond the study): the optimum by dynamic programming",
        "08_learning": "Sec. 8 (beyond the study): how close learning gets to the optimum",
        "09_noise": "Sec. 9 (beyond the study): noisy stock estimates and imperfect harvests",
        "10_uncertain": "Sec. 10 (beyond the study): when the model is wrong (robust agents)",
    }
)


@dataclass(frozen=True)
class Output:
    """One output: ``name`` is the file name without extension."""

    name: str
    kind: str  # "figure", "table" or "data" (see EXTENSIONS)
    notebook: str
    what: str
    paper: str = ""  # the paper's figure or table it reproduces, e.g. "Fig. 4 (fig:main)"
    needs_rl: bool = False  # written only where PPO is available

    @property
    def files(self) -> tuple[str, ...]:
        return tuple(f"{self.name}.{ext}" for ext in EXTENSIONS[self.kind])


def _reward_distributions(i: int, paper: str) -> Output:
    return Output(
        f"fig_model{i}_reward_distributions",
        "figure",
        "05_results",
        f"reward of each strategy over the evaluation episodes, Model {i}",
        paper,
    )


def _learning(name: str, kind: str, what: str) -> Output:
    return Output(name, kind, "08_learning", what, needs_rl=True)


def _uncertain(name: str, kind: str, what: str) -> Output:
    return Output(name, kind, "10_uncertain", what, needs_rl=True)


OUTPUTS: tuple[Output, ...] = (
    Output(
        "fig_model1_cmort_cesc_policies_and_trajectories",
        "figure",
        "01_classical_management",
        "CMort and CEsc on Model 1: the two rules and the stocks they leave",
    ),
    Output("table_models", "table", "02_models", "the four models", "Table 1 (tab:models)"),
    Output(
        "fig_model1_fixed_points_vs_predation",
        "figure",
        "02_models",
        "fixed points of unharvested Model 1 against the predation beta H",
        "Fig. 2 (fig:may)",
    ),
    Output("fig_unharvested_trajectories", "figure", "02_models", "each model without fishing"),
    Output(
        "table_mdp", "table", "03_reinforcement_learning", "state, action, reward, start and end of each MDP"
    ),
    Output(
        "fig_ppo_learning_curves",
        "figure",
        "03_reinforcement_learning",
        "PPO's held-out and training rewards against steps, beside tuned CMort and CEsc",
        needs_rl=True,
    ),
    Output(
        "fig_tuning_cmort_cesc_all_models",
        "figure",
        "04_methods",
        "mean reward over the CMort and CEsc grids of every model",
    ),
    Output(
        "fig_model4_cesc_tuning_ridge",
        "figure",
        "04_methods",
        "the CEsc grid of Model 4 with its ridge of near-optimal points",
        "Fig. 3 (fig:tuning)",
    ),
    Output("table_tuned_policies", "table", "04_methods", "tuned CMort and CEsc values with their scores"),
    Output("tuned_policies", "data", "04_methods", "tuned values that later notebooks reuse"),
    _reward_distributions(1, "Fig. 13 (fig:main_11)"),
    _reward_distributions(2, "Fig. 12 (fig:main_31)"),
    _reward_distributions(3, "Fig. 11 (fig:main_32)"),
    _reward_distributions(4, "Fig. 4 (fig:main)"),
    Output(
        "fig_model4_episode_length_reward_histograms",
        "figure",
        "05_results",
        "episode lengths and rewards of each strategy, Model 4",
        "Fig. 5 (fig:ephistograms)",
    ),
    Output(
        "fig_model4_cmort_tradeoff",
        "figure",
        "05_results",
        "survival and reward of CMort at fractions of its tuned mortality, Model 4",
        "Fig. 6 (fig:fracmsy)",
    ),
    Output(
        "table_model4_cmort_tradeoff",
        "table",
        "05_results",
        "the numbers of the CMort trade-off",
        "Fig. 6 (fig:fracmsy)",
    ),
    Output(
        "fig_model4_ppo_gp_policy_projections",
        "figure",
        "05_results",
        "the PPO+GP policy along the paper's axes, CEsc beside it",
        "Fig. 7 (fig:gpp-policy)",
        needs_rl=True,
    ),
    Output(
        "fig_model4_ppo_policy_scatter",
        "figure",
        "05_results",
        "the PPO policy on the grids the GP was fitted on",
        "Fig. 14 (fig:ppo-policy)",
        needs_rl=True,
    ),
    Output(
        "fig_model4_ppo_gp_managed_timeseries",
        "figure",
        "05_results",
        "one Model 4 episode managed by PPO+GP: stocks and mortalities",
        "Fig. 8 (fig:gpp-ep)",
        needs_rl=True,
    ),
    Output(
        "fig_model1_ppo_and_ppo_gp_policies",
        "figure",
        "05_results",
        "PPO and PPO+GP policies of Model 1 against X",
        "Fig. 9 (fig:1sp-pol)",
        needs_rl=True,
    ),
    Output(
        "fig_seed_means_models_strategies",
        "figure",
        "05_results",
        "mean reward of each training seed, with intervals across seeds, every model and strategy",
        needs_rl=True,
    ),
    Output(
        "table_probability_of_improvement",
        "table",
        "05_results",
        "probability that one strategy beats another across seeds and episodes",
        needs_rl=True,
    ),
    Output(
        "fig_summary_models_strategies",
        "figure",
        "05_results",
        "normalised reward and survival of every strategy on every model",
        "Fig. 1 (fig:conceptual-v2)",
    ),
    Output(
        "table_results",
        "table",
        "05_results",
        "every strategy on every model: reward with interval, harvest, penalty, length, survival",
        "Figs. 1, 4, 11-13",
    ),
    Output(
        "fig_model4_stability",
        "figure",
        "06_stability",
        "DRL minus CEsc reward against the strength of parameter perturbations, Model 4",
        "Fig. 10 (fig:stability)",
        needs_rl=True,
    ),
    Output(
        "table_stability",
        "table",
        "06_stability",
        "the numbers of the stability figure",
        "Fig. 10 (fig:stability)",
        needs_rl=True,
    ),
    Output(
        "table_seed_means_best_agents",
        "table",
        "05_results",
        "the study's PPO and the best learned agent of each model across seeds, beside the classical rules",
        needs_rl=True,
    ),
    Output(
        "table_optimal_gap",
        "table",
        "07_optimal",
        "every strategy against the optimal (DP) policy: reward with interval, fraction of the optimum",
    ),
    Output(
        "fig_optimal_gap", "figure", "07_optimal", "each strategy's mean reward as a fraction of the optimum"
    ),
    Output(
        "fig_optimal_escapement_vs_time",
        "figure",
        "07_optimal",
        "the optimal escapement against time (Models 1, 3, 4) beside CEsc",
    ),
    Output(
        "fig_model34_optimal_escapement_vs_z",
        "figure",
        "07_optimal",
        "the optimal escapement of X and Y against the predator Z (Models 3, 4) beside CEsc",
    ),
    _learning(
        "table_screen",
        "table",
        "each algorithm's best held-out mean within equal CPU budgets, as a fraction of the DP value",
    ),
    _learning("fig_screen", "figure", "held-out curves of every algorithm against CPU seconds"),
    _learning("table_learners", "table", "PPO to convergence, each time input or tuned, across seeds"),
    _learning(
        "fig_learners",
        "figure",
        "each time input's across-seed mean as a fraction of the DP value, alone and with its end game",
    ),
    _learning("fig_learner_curves", "figure", "held-out curves of the converged agents against steps"),
    _learning("table_tuning", "table", "the Optuna study of each model and its best trial"),
    _learning("fig_tuning", "figure", "each trial's held-out score and the best so far, per model"),
    _learning(
        "table_best_agents",
        "table",
        "the best learned agent of each model, alone and with its end game, beside the study's PPO",
    ),
    _learning("table_smoothing", "table", "PPO and its GP smoothing, converged agents and the study's"),
    _learning(
        "table_gap_by_year",
        "table",
        "each strategy's gap to the optimum and the share of it lost in the final year",
    ),
    _learning("fig_gap_by_year", "figure", "each strategy's loss against the optimum summed over the years"),
    _learning(
        "fig_best_agent_vs_optimal",
        "figure",
        "the best agent's escapement against time beside the optimal policy's",
    ),
    Output(
        "table_noise",
        "table",
        "09_noise",
        "each strategy's mean reward and survival under measurement or implementation error",
    ),
    Output(
        "fig_noise",
        "figure",
        "09_noise",
        "mean reward against measurement error and against implementation error, per strategy and model",
    ),
    _uncertain(
        "fig_model4_robust",
        "figure",
        "every strategy (nominal, robust, per set) on the perturbed Model 4 sets, against the strength",
    ),
    _uncertain(
        "table_robust", "table", "the numbers of the robust figure, the robust agent against the nominal ones"
    ),
    _uncertain(
        "fig_model4_robust_converged",
        "figure",
        "the converged robust agents, with and without curriculum, against the converged nominal PPO",
    ),
    _uncertain(
        "table_robust_converged", "table", "the numbers of the converged robust figure, with convergence"
    ),
)

_BY_NAME = {o.name: o for o in OUTPUTS}


def get_output(name: str) -> Output:
    """The registered output called ``name``; a name not in :data:`OUTPUTS` is an error."""
    if name not in _BY_NAME:
        raise ValueError(
            f"{name!r} is not a registered output; add it to pdgc_core.publish.outputs.OUTPUTS "
            f"(known: {', '.join(_BY_NAME)})"
        )
    return _BY_NAME[name]


def check_output(name: str, kind: str) -> Output:
    """The output ``name``, which must be registered as a ``kind``."""
    out = get_output(name)
    if out.kind != kind:
        raise ValueError(f"output {name!r} is registered as a {out.kind}, not a {kind}")
    return out


def files_of(notebook: str, rl: bool = True) -> list[str]:
    """Files ``notebook`` writes (with ``rl``: those needing PPO too)."""
    if notebook not in NOTEBOOKS:
        raise ValueError(f"unknown notebook {notebook!r}; choose one of {', '.join(NOTEBOOKS)}")
    chosen = [o for o in OUTPUTS if o.notebook == notebook and (rl or not o.needs_rl)]
    return [f for o in sorted(chosen, key=lambda o: o.needs_rl) for f in o.files]


def expected_outputs() -> dict[str, dict[str, tuple[str, ...]]]:
    """notebook -> {"always": files it always writes, "rl": files that need PPO}."""
    return {
        nb: {
            "always": tuple(f for o in OUTPUTS if o.notebook == nb and not o.needs_rl for f in o.files),
            "rl": tuple(f for o in OUTPUTS if o.notebook == nb and o.needs_rl for f in o.files),
        }
        for nb in NOTEBOOKS
    }


DOCS_BEGIN = "<!-- outputs table: generated by pdgc_core.publish.outputs.docs_table(); do not edit -->"
DOCS_END = "<!-- end of outputs table -->"


def docs_table() -> str:
    """The Markdown tables of the notebooks and of every output for ``docs/notebooks.md``
    (between :data:`DOCS_BEGIN` and :data:`DOCS_END`)."""
    lines = [DOCS_BEGIN, "", "| Notebook | Paper section | Outputs |", "|---|---|---|"]
    for nb, section in NOTEBOOKS.items():
        names = ", ".join(f"`{o.name}`" for o in OUTPUTS if o.notebook == nb)
        lines.append(f"| `{nb}` | {section} | {names} |")
    lines += [
        "",
        "| Output | Files | Notebook | What it shows | Paper |",
        "|---|---|---|---|---|",
    ]
    for o in OUTPUTS:
        exts = "/".join(EXTENSIONS[o.kind])
        rl = " (needs PPO)" if o.needs_rl else ""
        lines.append(f"| `{o.name}` | {exts} | `{o.notebook}` | {o.what}{rl} | {o.paper or '-'} |")
    return "\n".join([*lines, "", DOCS_END])


def update_docs(path: str | os.PathLike[str]) -> bool:
    """Write :func:`docs_table` between the markers in ``path``; returns whether it changed."""
    path = Path(path)
    text = path.read_text()
    begin, end = text.index(DOCS_BEGIN), text.index(DOCS_END) + len(DOCS_END)
    new = text[:begin] + docs_table() + text[end:]
    if new != text:
        atomic_write(path, lambda p: p.write_text(new))
    return new != text


# --- where a run's outputs go, and how a page names a folder ----------------------------

COMMITTED_PROFILES = ("paper", "paper-retrain")  # the runs that write figures/
LAB = Path("build") / "lab" / "figures"  # a notebook run by hand, under the project folder


def _chosen(figures_dir: str | os.PathLike[str] | None) -> Path | None:
    chosen = figures_dir or os.environ.get("PDGC_FIGURES")
    return Path(chosen) if chosen else None


def notebook_figures(figures_dir: str | os.PathLike[str] | None = None) -> Path:
    """The figures folder of a notebook: ``figures_dir`` (what ``pdgc reproduce`` passes), else
    ``$PDGC_FIGURES``, else ``build/lab/figures`` (a run by hand); made if missing."""
    path = _chosen(figures_dir) or repo_root() / LAB
    path.mkdir(parents=True, exist_ok=True)
    return path


def profile_figures(
    profile: str, figures_dir: str | os.PathLike[str] | None = None, build: str | os.PathLike[str] = "build"
) -> Path:
    """The figures folder of ``pdgc reproduce --profile PROFILE``: ``figures_dir`` or
    ``$PDGC_FIGURES`` if given, else ``figures/`` for the paper profiles and
    ``BUILD/PROFILE/figures`` for the others (not made)."""
    chosen = _chosen(figures_dir)
    if chosen is not None:
        return chosen
    if profile in COMMITTED_PROFILES:
        return repo_root() / "figures"
    return Path(build) / profile / "figures"


def shown(path: str | os.PathLike[str], *, page: bool = True) -> str:
    """``path`` relative to the project folder when inside it; else, on a page (``page``),
    its last two parts (``.../run/figures``: never the builder's absolute path), and on a
    terminal the whole path."""
    path = Path(path).resolve()
    try:
        return str(path.relative_to(repo_root().resolve()))
    except ValueError:
        return "/".join(("...", *path.parts[-2:])) if page else str(path)


def _output_texts(cell: dict) -> Iterable[str]:
    for out in cell.get("outputs", []):
        text = out.get("text", "")
        yield "".join(text) if isinstance(text, list) else str(text)
        for kind, value in out.get("data", {}).items():
            if kind.startswith("text/"):
                yield "".join(value) if isinstance(value, list) else str(value)
        yield "\n".join(out.get("traceback", []))


def absolute_paths(executed: str | os.PathLike[str], roots: Iterable[str | os.PathLike[str]]) -> list[str]:
    """Output lines of an executed notebook (``.ipynb``) that print one of the folders
    ``roots`` (the project, the run's scratch folder): a page must name folders as
    :func:`shown` does."""
    needles = {str(Path(r).resolve()) for r in roots} | {str(Path(r)) for r in roots}
    found = []
    for cell in json.loads(Path(executed).read_text()).get("cells", []):
        for text in _output_texts(cell):
            found += [line.strip() for line in text.splitlines() if any(n in line for n in needles)]
    return found


# --- how large the paper prints a figure -------------------------------------------------

MIN_PRINTED_PT = 7.0  # the smallest text a figure may have at the size the paper prints it
_TEXTWIDTH_IN = (210 - 2 * 23) / 25.4  # the paper's \textwidth: A4 less two 2.3 cm margins
_GRAPHICS = re.compile(r"\\includegraphics\[width=([\d.]*)\\textwidth\]\{([^}]+)\}")


@functools.cache
def printed_widths() -> dict[str, float]:
    """Figure name -> the width in inches at which ``paper/pdgc.tex`` prints it (none when the
    text is not there)."""
    tex = repo_root() / "paper" / "pdgc.tex"
    text = tex.read_text() if tex.is_file() else ""
    return {m.group(2): float(m.group(1) or 1.0) * _TEXTWIDTH_IN for m in _GRAPHICS.finditer(text)}
