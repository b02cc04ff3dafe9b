"""What the tables the notebooks write must hold, whatever the profile: every model and
strategy, the columns the paper reads, finite numbers in their ranges, and the identities
that tie the columns together, and the design of the profile that wrote them.
``check_table(name, table, profile, rl)`` raises AssertionError."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from pdgc_core.study.profiles import Profile

MODELS = ["Model 1", "Model 2", "Model 3", "Model 4"]
KEYS = ["model1", "model2", "model3", "model4"]
HARVESTED = {"Model 1": 1, "Model 2": 1, "Model 3": 2, "Model 4": 2}
CLASSICAL = ["CEsc", "CMort"]
LEARNED = ["PPO", "PPO+GP"]
MAX_STEPS = 200
TOL = 1e-9


def _columns(table: pd.DataFrame, columns: list[str]) -> None:
    assert list(table.columns) == columns, f"columns {list(table.columns)}, expected {columns}"


def _finite(table: pd.DataFrame, *columns: str) -> None:
    for c in columns:
        values = pd.to_numeric(table[c], errors="coerce")
        assert np.isfinite(values).all(), f"{c} is not finite everywhere: {table[c].tolist()}"


def _fraction(table: pd.DataFrame, column: str) -> None:
    _finite(table, column)
    assert table[column].between(0.0, 1.0).all(), f"{column} outside [0, 1]: {table[column].tolist()}"


def _within(table: pd.DataFrame, low: str, mid: str, high: str) -> None:
    _finite(table, low, mid, high)
    ok = (table[low] <= table[mid] + TOL) & (table[mid] <= table[high] + TOL)
    assert ok.all(), f"{mid} outside [{low}, {high}] in rows {list(table.index[~ok])}"


def _one_row_each(table: pd.DataFrame, keys: list[str], expected: set[tuple]) -> None:
    rows = [tuple(r) for r in table[keys].itertuples(index=False)]
    assert len(rows) == len(set(rows)), f"repeated {keys} rows"
    assert set(rows) == expected, f"{keys}: missing {expected - set(rows)}, unexpected {set(rows) - expected}"


def _episodes(table: pd.DataFrame, reward: str, harvest: str, penalty: str, length: str) -> None:
    """Episode summaries: reward = harvest + penalty, harvest >= 0 >= penalty, 0 < length <= 200."""
    _finite(table, reward, harvest, penalty, length)
    assert np.allclose(table[reward], table[harvest] + table[penalty], rtol=0, atol=1e-6), (
        "reward != harvest + penalty"
    )
    assert (table[harvest] >= -TOL).all() and (table[penalty] <= TOL).all(), "harvest < 0 or penalty > 0"
    assert table[length].between(1, MAX_STEPS).all(), f"{length} outside [1, {MAX_STEPS}]"


def models_table(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    _columns(table, ["Model", "Equations", "Species", "Harvested", "Stationary"])
    assert table["Model"].tolist() == MODELS
    assert table["Species"].tolist() == [1, 3, 3, 3]
    assert table["Harvested"].str.count(" and ").add(1).tolist() == [HARVESTED[m] for m in MODELS]
    assert table.notna().all().all()


def mdp_table(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    _columns(table, ["Model", "State", "Action", "Reward", "Start", "End"])
    assert table["Model"].tolist() == MODELS
    assert table.notna().all().all()
    actions = table["Action"].str.extract(r"\^(\d)$")[0].astype(int)
    assert actions.tolist() == [HARVESTED[m] for m in MODELS], "action dimension != harvested species"


def tuned_policies(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    cols = ["model", "Model", "strategy", "parameters", "values", "mean_reward", "se_reward", "survival"]
    _columns(table, [*cols, "grid_points"])
    expected = {(k, m, s) for k, m in zip(KEYS, MODELS, strict=True) for s in CLASSICAL}
    _one_row_each(table, ["model", "Model", "strategy"], expected)
    _finite(table, "mean_reward", "se_reward", "grid_points")
    _fraction(table, "survival")
    assert (table["se_reward"] >= 0).all() and (table["grid_points"] >= 1).all()
    for row in table.itertuples():
        names, values = str(row.parameters).split(", "), [float(v) for v in str(row.values).split(", ")]
        assert len(names) == len(values) == HARVESTED[row.Model], (
            f"{row.Model} {row.strategy}: {names} {values}"
        )
        assert names[0] == ("M_X" if row.strategy == "CMort" else "E_X")
        assert all(np.isfinite(v) and v >= 0 for v in values)
        if row.strategy == "CMort":
            assert all(v <= 1 for v in values), f"a mortality above 1: {values}"
    # the profile's grid: n points per axis (default 101 for one fishery, 51 a side for two)
    points = table["Model"].map(lambda m: (prof.grid or (101 if HARVESTED[m] == 1 else 51)) ** HARVESTED[m])
    assert (table["grid_points"] == points).all(), f"grid points {table['grid_points'].tolist()}"


def results(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    head = ["Model", "Strategy", "Seed", "Mean reward", "CI low", "CI high", "SD over seeds", "Median", "IQM"]
    _columns(table, [*head, "Worst seed", "Harvest", "Penalty", "Length", "Survival", "Study reading"])
    strategies = CLASSICAL + (LEARNED if rl else [])
    assert set(table["Model"]) == set(MODELS) and set(table["Strategy"]) == set(strategies)
    classical = table[table["Strategy"].isin(CLASSICAL)]
    _one_row_each(
        classical, ["Model", "Strategy", "Seed"], {(m, s, "tuned") for m in MODELS for s in CLASSICAL}
    )
    _within(table, "CI low", "Mean reward", "CI high")
    _episodes(table, "Mean reward", "Harvest", "Penalty", "Length")
    _fraction(table, "Survival")
    _finite(table, "Study reading")
    for (model, strategy), rows in table[table["Strategy"].isin(LEARNED)].groupby(["Model", "Strategy"]):
        seeds, pooled = rows[rows["Seed"] != "all"], rows[rows["Seed"] == "all"]
        assert len(seeds) >= 1 and len(pooled) == 1, f"{model} {strategy}: seed rows and one 'all' row"
        assert seeds["Seed"].astype(int).is_unique
        means, row, where = seeds["Mean reward"], pooled.iloc[0], f"{model} {strategy}"
        assert np.isclose(row["Mean reward"], means.mean()), (
            f"{where}: the across-seed mean is not the seeds' mean"
        )
        assert np.isclose(row["Median"], means.median()), f"{where}: median"
        assert np.isclose(row["Worst seed"], means.min()), f"{where}: worst seed"
        if len(seeds) > 1:
            assert np.isclose(row["SD over seeds"], means.std(ddof=1)), f"{where}: sd over seeds"


def cmort_tradeoff(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    _columns(table, ["policy", "fraction", "mean_reward", "sd_reward", "survival", "mean_length"])
    _finite(table, "fraction", "mean_reward", "sd_reward", "mean_length")
    _fraction(table, "survival")
    fractions = table["fraction"].tolist()
    assert fractions == list(prof.tradeoff_fractions), f"fractions {fractions}"
    assert (table["sd_reward"] >= 0).all() and table["mean_length"].between(1, MAX_STEPS).all()
    assert table["policy"].tolist() == [f"{round(100 * f)}% opt. CMort" for f in table["fraction"]]


def probability_of_improvement(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    _columns(table, ["Model", "Strategy", "Over", "P(improvement)", "ci_low", "ci_high"])
    _one_row_each(
        table, ["Model", "Strategy", "Over"], {(m, s, o) for m in MODELS for s in LEARNED for o in CLASSICAL}
    )
    _within(table, "ci_low", "P(improvement)", "ci_high")
    for c in ("P(improvement)", "ci_low", "ci_high"):
        _fraction(table, c)


def stability(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    _columns(table, ["sigma_param", "sets", "PPO_mean", "PPO_sd", "PPO+GP_mean", "PPO+GP_sd"])
    _finite(table, "sigma_param", "sets", "PPO_mean", "PPO+GP_mean")
    strengths = table["sigma_param"].tolist()
    assert strengths == list(prof.stability.sigmas), f"strengths {strengths}"
    assert (table["sets"] == prof.stability.sets).all(), f"sets {table['sets'].tolist()}"
    for c in ("PPO_sd", "PPO+GP_sd"):  # no spread from one set
        sd = table[c]
        assert (
            (sd[table["sets"] > 1].notna()).all()
            and (sd.dropna() >= 0).all()
            and np.isfinite(sd.dropna()).all()
        )


def optimal_gap(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    from pdgc_core.strategies.evaluate import EVALUATION_COLUMNS

    _columns(table, ["Model", *EVALUATION_COLUMNS, "fraction_of_optimum", "dp_value"])
    best = ["best agent", "best agent + end game"]
    policies = ["Optimal (DP)", *CLASSICAL, *([*LEARNED, "PPO (time-aware)", *best] if rl else [])]
    expected = {(m, p) for m in table["Model"].unique() for p in policies}
    assert set(table["Model"]) <= set(MODELS) and "Model 1" in set(table["Model"])
    _one_row_each(table, ["Model", "policy"], expected)
    _within(table, "ci_low", "mean_reward", "ci_high")
    _finite(table, "mean_harvest", "mean_penalty", "fraction_of_optimum")
    assert table["mean_length"].between(1, 200).all(), "episode lengths outside [1, 200]"
    assert np.allclose(table["mean_reward"], table["mean_harvest"] + table["mean_penalty"], atol=1e-6)
    _fraction(table, "survival")
    for model, rows in table.groupby("Model"):
        (opt,) = list(rows[rows["policy"] == "Optimal (DP)"].itertuples())
        assert opt.fraction_of_optimum == 1.0 and np.isfinite(opt.dp_value)
        assert rows["dp_value"].notna().sum() == 1, f"{model}: the DP value belongs to the optimum's row"
        fractions = rows["mean_reward"] / opt.mean_reward
        assert np.allclose(rows["fraction_of_optimum"], fractions), f"{model}: fraction != reward / optimum"
        # no strategy beats the optimum by more than the sampling error of the two means (on
        # the default grids: a coarse grid's policy is not the optimum, and a good agent beats it)
        error = (rows["ci_high"] - rows["ci_low"]) / 2 + (opt.ci_high - opt.ci_low) / 2
        beyond = rows[rows["mean_reward"] > opt.mean_reward + error]
        coarse = prof.optimal.grid3 is not None or prof.optimal.grid1 is not None
        assert coarse or beyond.empty, (
            f"{model}: {beyond['policy'].tolist()} beat the optimum beyond sampling error"
        )


def noise(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    _columns(
        table,
        ["Model", "strategy", "s_m", "s_i", "mean_reward", "ci_low", "ci_high", "survival", "loss", "rank"]
        + ["steps", "seeds", "converged"],
    )
    _finite(table, "s_m", "s_i", "mean_reward", "ci_low", "ci_high")
    # a learner's budget on its rows, on no other
    learned = table["strategy"].str.startswith("PPO")
    assert table.loc[~learned, ["steps", "seeds", "converged"]].isna().all().all(), "a rule with a budget"
    _finite(table[learned], "steps", "seeds")
    assert (table.loc[learned, "seeds"] >= 1).all() and (table.loc[learned, "steps"] >= 1).all()
    _within(table, "ci_low", "mean_reward", "ci_high")
    _fraction(table, "survival")
    assert ((table["s_m"] == 0) | (table["s_i"] == 0)).all(), "a level with both errors at once"
    assert table["s_m"].between(0, 1).all() and table["s_i"].between(0, 1).all()
    _one_row_each(
        table,
        ["Model", "strategy", "s_m", "s_i"],
        set(zip(table["Model"], table["strategy"], table["s_m"], table["s_i"], strict=True)),
    )
    assert set(table["Model"]) <= {"Model 1", "Model 3", "Model 4"}, f"models {set(table['Model'])}"
    zero = table[(table["s_m"] == 0) & (table["s_i"] == 0)]
    groups = set(zip(table["Model"], table["strategy"], strict=True))
    assert set(zip(zero["Model"], zero["strategy"], strict=True)) == groups, (
        "a strategy without its noiseless row"
    )
    assert np.allclose(zero["loss"], 0.0), "a strategy's loss without noise must be zero"
    # without noise, CEsc tuned without noise is CEsc: the same rule on the same episodes
    for _, rows in zero.groupby("Model"):
        by = rows.set_index("strategy")["mean_reward"]
        if {"CEsc", "CEsc (tuned without noise)"} <= set(by.index):
            assert by["CEsc"] == by["CEsc (tuned without noise)"]


ROBUST_LABELS = ["CEsc", "CEsc0", "CMort0", "PPO0", "PPO0+GP", "robust", "robust+GP"]
ROBUST_COLUMNS = [
    "sigma_param",
    "sets",
    *(
        c
        for k in [*ROBUST_LABELS, "set_PPO", "set_PPO+GP"]
        for c in (f"{k}_mean", f"{k}_sd", f"{k}_minus_CEsc_mean", f"{k}_minus_CEsc_sd")
        + ((f"{k}_survival",) if k in ROBUST_LABELS else ())
    ),
    *(f"robust_vs_{o}{end}" for o in ("PPO0", "CEsc0") for end in ("", "_ci_low", "_ci_high")),
    "share_kept",
    "all_misapplied_collapse",
    "robust_survives_there",
]


def robust(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    """The profile's strengths (smoke: every other of the study's five); every strategy's
    mean above the worst penalty and tied to its difference to per-set CEsc; survivals are
    fractions; the robust agent's paired intervals hold their means."""
    _columns(table, ROBUST_COLUMNS)
    _finite(table, "sigma_param", "sets", *(f"{k}_mean" for k in ROBUST_LABELS), "set_PPO_mean")
    study = [0.04, 0.08, 0.12, 0.16, 0.2]
    wanted = study[::2] if prof.name == "smoke" else study
    assert table["sigma_param"].tolist() == wanted, f"strengths {table['sigma_param'].tolist()}"
    for k in ROBUST_LABELS:
        _fraction(table, f"{k}_survival")
        assert (table[f"{k}_mean"] > -100).all(), k  # at worst the penalty of an early collapse
        diff = table[f"{k}_mean"] - table["CEsc_mean"]
        assert np.allclose(diff, table[f"{k}_minus_CEsc_mean"], atol=1e-9), k
    for other in ("PPO0", "CEsc0"):
        _within(table, f"robust_vs_{other}_ci_low", f"robust_vs_{other}", f"robust_vs_{other}_ci_high")
    assert (table["all_misapplied_collapse"] <= table["sets"]).all()


CONVERGED_LABELS = ["PPOc", "robustc", "robustc_curriculum"]
ROBUST_CONVERGED_COLUMNS = [
    "sigma_param",
    "sets",
    *(f"{k}_mean" for k in ["CEsc", "CEsc0", "PPO0", "robust", *CONVERGED_LABELS]),
    *(
        f"{k}_vs_{o}{end}"
        for k in CONVERGED_LABELS[1:]
        for o in ("PPOc", "CEsc0")
        for end in ("", "_ci_low", "_ci_high")
    ),
    *(f"{k}_{n}" for k in CONVERGED_LABELS for n in ("agents", "converged")),
]


def robust_converged(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    """The profile's strengths; each converged robust agent's paired difference is the
    difference of the means and lies in its interval; at least one agent per strategy and
    strength, no more converged than there are."""
    _columns(table, ROBUST_CONVERGED_COLUMNS)
    _finite(table, *ROBUST_CONVERGED_COLUMNS)
    study = [0.04, 0.08, 0.12, 0.16, 0.2]
    wanted = study[::2] if prof.name == "smoke" else study
    assert table["sigma_param"].tolist() == wanted, f"strengths {table['sigma_param'].tolist()}"
    for k in CONVERGED_LABELS[1:]:
        for other in ("PPOc", "CEsc0"):
            name = f"{k}_vs_{other}"
            _within(table, f"{name}_ci_low", name, f"{name}_ci_high")
            diff = table[f"{k}_mean"] - table[f"{other}_mean"]
            assert np.allclose(diff, table[name], atol=1e-9), name
    for k in CONVERGED_LABELS:
        assert (table[f"{k}_agents"] >= 1).all(), k
        assert table[f"{k}_converged"].between(0, table[f"{k}_agents"]).all(), k


def _across(table: pd.DataFrame) -> None:
    """Across-seed lines: a mean within its interval, a count of seeds, the fraction of the DP
    value the mean over that model's DP value."""
    _within(table, "ci_low", "mean", "ci_high")
    assert (table["seeds"] >= 1).all()
    from pdgc_core.publish.sweeps import dp_values

    dp = {f"Model {k[-1]}": v for k, v in dp_values().items()}
    assert np.allclose(table["fraction_of_optimum"], table["mean"] / table["Model"].map(dp), rtol=1e-9)


def screen(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    _columns(
        table,
        ["Model", "variant", "budget", "best", "fraction_of_optimum", "best_steps", "steps_per_cpu_s"]
        + ["reached", "what"],
    )
    _finite(table, "budget", "best", "fraction_of_optimum", "steps_per_cpu_s")
    assert set(table["Model"]) <= set(MODELS), f"models {set(table['Model'])}"
    pairs = set(zip(table["Model"], table["variant"], strict=True))
    budgets = set(table["budget"])
    _one_row_each(table, ["Model", "variant", "budget"], {(m, v, b) for m, v in pairs for b in budgets})
    for _, rows in table.groupby(["Model", "variant"]):  # a larger budget never scores less
        assert rows.sort_values("budget")["best"].is_monotonic_increasing


def learners(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    _columns(
        table,
        ["Model", "variant", "end_game", "seeds", "mean", "ci_low", "ci_high", "fraction_of_optimum"]
        + ["survival", "steps", "train_cpu_s", "converged"],
    )
    _across(table)
    _fraction(table, "survival")
    _fraction(table, "converged")
    _one_row_each(
        table,
        ["Model", "variant", "end_game"],
        {(m, v, e) for m, v in zip(table["Model"], table["variant"], strict=True) for e in (False, True)},
    )


def tuning(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    from pdgc_core.rl.algos.tuned import TUNED

    _columns(
        table,
        ["Model", "trials", "complete", "pruned", "steps_per_trial", "cpu_h", "best_trial", "best_held_out"]
        + ["fraction_of_optimum", "clock", "net", "activation", "learning_rate", "lr_schedule", "n_steps"]
        + ["n_epochs", "gamma", "ent_coef"],
    )
    _finite(table, "cpu_h", "best_held_out", "fraction_of_optimum", "learning_rate", "gamma")
    assert (table["complete"] + table["pruned"] <= table["trials"]).all() and (table["complete"] >= 1).all()
    assert (table["best_trial"] < table["trials"]).all() and (table["cpu_h"] > 0).all()
    assert table["Model"].is_unique and set(table["Model"]) <= set(MODELS)
    # every model with tuned settings has its study in the table
    assert {f"Model {k[-1]}" for k in TUNED} <= set(table["Model"]), "a tuned model without its study"


def best_agents(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    _columns(
        table,
        ["Model", "policy", "variant", "seeds", "mean", "ci_low", "ci_high", "fraction_of_optimum"]
        + ["fraction_of_simulated"],
    )
    _across(table)
    # the optimum's simulated mean is one number per model: the two fractions keep one ratio
    ratio = table["fraction_of_optimum"] / table["fraction_of_simulated"]
    assert np.allclose(ratio, ratio.groupby(table["Model"]).transform("first"), rtol=1e-9)
    kinds = ["study PPO", "best agent", "best agent + end game"]
    _one_row_each(table, ["Model", "policy"], {(m, k) for m in table["Model"] for k in kinds})


def smoothing(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    _columns(table, ["Model", "policy", "seeds", "mean", "ci_low", "ci_high", "fraction_of_optimum"])
    _across(table)
    kinds = ["converged PPO", "converged PPO+GP", "study PPO", "study PPO+GP"]
    _one_row_each(table, ["Model", "policy"], {(m, k) for m in table["Model"] for k in kinds})


def gap_by_year(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    _columns(table, ["model", "policy", "gap", "se", "final_share", "last10_share", "episodes"])
    _finite(table, "gap", "se", "final_share", "last10_share")
    assert (table["se"] >= 0).all() and (table["episodes"] == prof.optimal.episodes).all()
    kinds = ["CEsc", "PPO", "best agent", "best agent + end game"]
    _one_row_each(table, ["model", "policy"], {(m, k) for m in table["model"].unique() for k in kinds})
    assert set(table["model"]) <= set(KEYS), f"models {set(table['model'])}"


def seed_means_best_agents(table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    _columns(
        table,
        ["Model", "policy", "mean_reward", "ci_low", "ci_high", "sd_seeds", "median", "iqm", "worst"]
        + ["mean_harvest", "mean_penalty", "mean_length", "survival", "mean_study_reward"],
    )
    _within(table, "ci_low", "mean_reward", "ci_high")
    _episodes(table, "mean_reward", "mean_harvest", "mean_penalty", "mean_length")
    _fraction(table, "survival")
    assert set(table["Model"]) <= set(MODELS), f"models {set(table['Model'])}"
    kinds = ["CEsc", "CMort", "PPO", "best agent", "best agent + end game"]
    _one_row_each(table, ["Model", "policy"], {(m, k) for m in table["Model"].unique() for k in kinds})


TABLE_CHECKS: dict[str, Callable[[pd.DataFrame, Profile, bool], None]] = {
    "table_models.csv": models_table,
    "table_mdp.csv": mdp_table,
    "table_tuned_policies.csv": tuned_policies,
    "table_results.csv": results,
    "table_model4_cmort_tradeoff.csv": cmort_tradeoff,
    "table_probability_of_improvement.csv": probability_of_improvement,
    "table_stability.csv": stability,
    "table_optimal_gap.csv": optimal_gap,
    "table_noise.csv": noise,
    "table_robust.csv": robust,
    "table_robust_converged.csv": robust_converged,
    "table_screen.csv": screen,
    "table_learners.csv": learners,
    "table_tuning.csv": tuning,
    "table_best_agents.csv": best_agents,
    "table_smoothing.csv": smoothing,
    "table_gap_by_year.csv": gap_by_year,
    "table_seed_means_best_agents.csv": seed_means_best_agents,
}


def check_table(name: str, table: pd.DataFrame, prof: Profile, rl: bool) -> None:
    """Check one table written under ``prof`` (``rl``: whether the RL strategies are in it)."""
    assert name in TABLE_CHECKS, f"no value check for {name}: add one to tests/notebook_tables.py"
    assert len(table) > 0, f"{name} has no rows"
    TABLE_CHECKS[name](table, prof, rl)
