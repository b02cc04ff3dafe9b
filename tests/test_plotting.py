"""Figure and table helpers: files written whole, figures that show what they claim."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from pdgc_core import CEsc, CMort, model1_fixed_points, near_optimal, tune
from pdgc_core.publish import plotting
from pdgc_core.publish.outputs import OUTPUTS
from pdgc_core.publish.plotting.classical import _principal_line
from pdgc_core.publish.plotting.results import _bilinear_colours


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def test_save_figure_writes_png_and_pdf_and_no_temp_files(tmp_path):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    plotting.save_figure(fig, "fig_unharvested_trajectories", tmp_path, verbose=False)
    assert (tmp_path / "fig_unharvested_trajectories.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "fig_unharvested_trajectories.pdf").read_bytes()[:4] == b"%PDF"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "fig_unharvested_trajectories.pdf",
        "fig_unharvested_trajectories.png",
    ]


def test_save_figure_leaves_the_old_file_when_writing_fails(tmp_path, monkeypatch):
    fig, _ = plt.subplots()
    plotting.save_figure(fig, "fig_unharvested_trajectories", tmp_path, verbose=False)
    before = (tmp_path / "fig_unharvested_trajectories.png").read_bytes()

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(fig, "savefig", broken)
    with pytest.raises(OSError):
        plotting.save_figure(fig, "fig_unharvested_trajectories", tmp_path, verbose=False)
    assert (tmp_path / "fig_unharvested_trajectories.png").read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


def test_save_table_writes_csv_and_booktabs_latex(tmp_path):
    table = pd.DataFrame({"Model": ["Model 1", "Model 2"], "reward": [1.23456, 19.0]})
    plotting.save_table(table, "table_models", tmp_path, caption="A caption.", verbose=False)
    assert pd.read_csv(tmp_path / "table_models.csv").equals(table)
    tex = (tmp_path / "table_models.tex").read_text()
    assert "\\toprule" in tex and "A caption." in tex and "1.235" in tex


def test_only_registered_outputs_are_saved(tmp_path):
    fig, _ = plt.subplots()
    with pytest.raises(ValueError, match="not a registered output"):
        plotting.save_figure(fig, "fig_nobody_knows", tmp_path, verbose=False)
    with pytest.raises(ValueError, match="registered as a figure, not a table"):
        plotting.save_table(pd.DataFrame({"a": [1]}), "fig_model4_stability", tmp_path, verbose=False)
    assert not list(tmp_path.iterdir())


CHAPTERS = ("classical", "models", "learning", "results", "stability", "optimal", "noise")


def test_each_chapter_module_is_re_exported_whole():
    """Notebooks call ``plotting.plot_x``: every chapter's public figure must be found there."""
    import importlib

    for chapter in CHAPTERS:
        module = importlib.import_module(f"pdgc_core.publish.plotting.{chapter}")
        assert module.__all__, chapter
        for name in module.__all__:
            assert getattr(plotting, name) is getattr(module, name), f"{chapter}.{name}"
            assert name in plotting.__all__, f"{chapter}.{name}"
    figures = {n for n in plotting.__all__ if n.startswith("plot_")}
    homes = {n for c in CHAPTERS for n in importlib.import_module(f"pdgc_core.publish.plotting.{c}").__all__}
    assert figures == homes  # one home per figure, none left in __init__


def test_two_dimensional_colour_key_has_distinct_corners():
    corners = _bilinear_colours(np.array([0, 1, 0, 1.0]), np.array([0, 0, 1, 1.0]))
    assert len({tuple(np.round(c, 3)) for c in corners}) == 4
    # values outside [0, 1] are clipped, not extrapolated
    assert np.allclose(_bilinear_colours(np.array(2.0), np.array(-1.0)), corners[1])


def test_principal_line_follows_a_diagonal_cloud():
    t = np.linspace(0, 1, 20)
    xs, ys = _principal_line(np.stack([t, 1 - t], axis=1))
    slope = (ys[1] - ys[0]) / (xs[1] - xs[0])
    assert slope == pytest.approx(-1.0)


def test_fixed_point_diagram_draws_unstable_branch_dotted():
    fig = plotting.plot_fixed_points(model1_fixed_points(np.linspace(0.0, 0.4, 81)))
    styles = {line.get_linestyle() for line in fig.axes[0].lines}
    assert {"-", ":"} <= styles


def test_classical_policy_figure_shows_both_rules():
    policies = {"CMort": CMort([0.1]), "CEsc": CEsc([0.5])}
    traj = pd.DataFrame({"t": [0, 1], "episode": [0, 0], "X": [0.7, 0.6], "harvest": [0.1, 0.1]})
    fig = plotting.plot_classical_policies(policies, {"CMort": traj, "CEsc": traj})
    labels = {line.get_label() for line in fig.axes[0].lines}
    assert {"CMort", "CEsc"} <= labels


def test_tuning_heatmap_marks_best_and_ridge():
    res = tune("model3", "cesc", grid=5, episodes=4, seed=0)
    fig = plotting.plot_tuning_heatmap(res, near_optimal(res))
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(t.startswith("best") for t in texts)


def test_summary_figure_has_a_cell_per_model_and_strategy():
    table = pd.DataFrame(
        {
            "Model": ["Model 1", "Model 1", "Model 2", "Model 2"],
            "policy": ["CEsc", "CMort", "CEsc", "CMort"],
            "normalised_reward": [1.0, 0.2, 0.98, 1.0],
            "survival": [0.8, 0.9, 1.0, 1.0],
        }
    )
    fig = plotting.plot_summary(table)
    cells = [t for t in fig.axes[0].texts if t.get_text().startswith("reward")]
    assert len(cells) == 4


def test_reward_distribution_marks_each_mean():
    ep = pd.DataFrame({"policy": ["CEsc"] * 3 + ["CMort"] * 3, "reward": [1.0, 2, 3, 4, 5, 6]})
    fig = plotting.plot_reward_distributions(ep)
    means = sorted(float(t.get_text()) for t in fig.axes[0].texts)
    assert means == [2.0, 5.0]


def test_seed_means_figure_has_a_point_per_seed_and_an_interval_per_strategy():
    per_seed = pd.DataFrame(
        {
            "Model": ["Model 3"] * 4 + ["Model 4"] * 2,
            "policy": ["CMort", "PPO", "PPO", "PPO", "CMort", "PPO"],
            "mean_reward": [62.0, 66.0, 68.0, 65.0, 43.0, 51.0],
        }
    )
    across = pd.DataFrame(
        {
            "Model": ["Model 3", "Model 3", "Model 4", "Model 4"],
            "policy": ["CMort", "PPO", "CMort", "PPO"],
            "mean": [62.0, 66.3, 43.0, 51.0],
            "mean_ci_low": [61.0, 64.9, 42.0, 50.0],
            "mean_ci_high": [63.0, 67.8, 44.0, 52.0],
        }
    )
    fig = plotting.plot_seed_means(per_seed, across)
    assert len(fig.axes) == 2
    from matplotlib.collections import PathCollection

    points = [len(c.get_offsets()) for c in fig.axes[0].collections if isinstance(c, PathCollection)]
    assert sorted(points) == [1, 3]
    bars = [line for line in fig.axes[0].lines if line.get_marker() == "s"]
    assert sorted(round(b.get_ydata()[0], 1) for b in bars) == [62.0, 66.3]


def test_no_figure_module_picks_a_colour_of_its_own():
    """Every strategy's colour comes from the one palette table (plotting.common): no colour
    literal and no matplotlib cycle colour ("C0", f"C{i}") in any other publishing module."""
    import re
    from pathlib import Path

    import pdgc_core.publish as publish

    literal = re.compile(r"""["']#[0-9a-fA-F]{3,8}["']|["']C\d["']|f["']C\{""")
    root = Path(publish.__file__).parent
    found = [
        f"{path.relative_to(root)}: {m.group()}"
        for path in sorted(root.rglob("*.py"))
        if path.name != "common.py"
        for m in literal.finditer(path.read_text())
    ]
    assert found == []


def test_each_strategy_has_its_palette_colour_in_every_figure():
    from matplotlib.colors import to_hex

    from pdgc_core.publish.plotting.noise import STYLE, plot_noise
    from pdgc_core.publish.plotting.optimal import plot_gap

    colours = plotting.STRATEGY_COLOURS
    with pytest.raises(ValueError, match="no colour"):
        plotting.strategy_colour("a strategy nobody drew")
    order = ["Optimal (DP)", "CEsc", "CMort", "PPO", "PPO+GP"]
    gap = pd.DataFrame(
        {
            "Model": "Model 1",
            "policy": order,
            "fraction_of_optimum": 0.9,
            "fraction_low": 0.8,
            "fraction_high": 1.0,
        }
    )
    fig = plot_gap(gap, order)
    from matplotlib.container import BarContainer

    bars = {
        p.get_label(): to_hex(p.patches[0].get_facecolor())
        for p in fig.axes[0].containers
        if isinstance(p, BarContainer)
    }
    assert bars == {s: colours[s] for s in order}
    plt.close(fig)
    rows = [
        {
            "model": m,
            "strategy": k,
            "obs_noise": s,
            "impl_noise": 0.0,
            "mean_reward": 1.0,
            "ci_low": 0.9,
            "ci_high": 1.1,
        }
        for m in ("model1", "model3")
        for k in STYLE
        for s in (0.0, 0.1)
        if k != "optimal" or m == "model1"
    ]
    fig = plot_noise(pd.DataFrame(rows), stack=4)
    lines = {line.get_label(): to_hex(line.get_color()) for ax in fig.axes for line in ax.get_lines()}
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    plt.close(fig)
    assert "PPO (last 4 estimates)" in legend and not any("last k" in t for t in legend)
    assert "Optimal (DP; certainty-equivalent under $s_m$), Model 1 only" in legend
    for label, colour in lines.items():
        strategy = next(STYLE[k][0] for k, name in _noise_names(legend).items() if name == label)
        assert colour == colours[strategy], label


def _noise_names(legend: list[str]) -> dict[str, str]:
    from pdgc_core.publish.plotting.noise import STYLE, strategy_names

    names = strategy_names(4)
    return {k: next(t for t in legend if t.startswith(names[k])) for k in STYLE}


def _header_line(tex: str) -> str:
    lines = tex.splitlines()
    return lines[lines.index(r"\toprule") + 1]


@pytest.mark.parametrize("name", sorted(o.name for o in OUTPUTS if o.kind == "table"))
def test_every_table_prints_a_header_without_data_names(name, tmp_path):
    """Each committed table, written again: no underscore-named column over any column, no
    'model' beside 'Model', and M_X set in math."""
    import re
    from pathlib import Path

    source = Path(__file__).resolve().parents[1] / "figures" / f"{name}.csv"
    plotting.save_table(pd.read_csv(source), name, tmp_path, caption="c", verbose=False)
    tex = (tmp_path / f"{name}.tex").read_text()
    head = _header_line(tex)
    assert "_" not in re.sub(r"\$[^$]*\$", "", head), head
    assert not re.search(r"(^|& )model &", head)
    assert r"M\_X" not in tex and r"E\_X" not in tex
    # the CSV keeps the data's column names
    assert list(pd.read_csv(tmp_path / f"{name}.csv").columns) == list(pd.read_csv(source).columns)


def test_the_stability_summary_table_has_a_printed_header(tmp_path):
    from pdgc_core.publish.tables import latex_table

    summary = pd.DataFrame({"sigma_param": [0.04], "sets": [3], "PPO+GP_mean": [1.0], "PPO+GP_sd": [0.5]})
    head = _header_line(latex_table(summary, caption="c", label="tab:x"))
    assert head == r"$\sigma$ & Sets & PPO+GP mean & PPO+GP SD \\"


def test_a_figure_the_paper_prints_has_no_text_under_seven_points_there(tmp_path):
    """Fig. 13 is printed at 0.49 of the text width: a 10-inch figure with 8-point ticks would
    show them at 2.6 pt; written through write_figure, every text is at least 7 pt there."""
    from matplotlib.text import Text

    from pdgc_core.publish.outputs import MIN_PRINTED_PT, printed_widths
    from pdgc_core.publish.plotting.common import write_figure

    name = "fig_model1_reward_distributions"
    width = printed_widths()[name]
    assert 3.0 < width < 3.3  # 0.49 \textwidth of an A4 page with 2.3 cm margins
    fig, ax = plt.subplots(figsize=(10, 4), layout="constrained")
    ax.plot([0, 1], [0, 1], label="CEsc")
    ax.set_xlabel("episode", fontsize=8)
    ax.legend(fontsize=6)
    write_figure(fig, tmp_path / f"{name}.pdf", "pdf")
    saved = max(fig.get_figwidth(), fig.get_tightbbox().width)
    sizes = [t.get_fontsize() * width / saved for t in fig.findobj(Text) if t.get_text()]
    plt.close(fig)
    assert min(sizes) >= MIN_PRINTED_PT - 0.05


def test_every_figure_the_paper_prints_is_one_a_run_writes():
    from pdgc_core.publish.outputs import OUTPUTS, printed_widths

    figures = {o.name for o in OUTPUTS if o.kind == "figure"} | {"fig_model4_stability_full"}
    assert set(printed_widths()) <= figures and len(printed_widths()) >= 20


def test_a_training_curve_that_never_moves_is_said_in_words_not_drawn_flat():
    """Model 2's training episodes almost never end (no time limit): one ended episode,
    repeated, is no curve."""
    steps = [1e5, 2e5, 3e5]
    curve = pd.DataFrame(
        {"steps": steps, "eval_mean_reward": [10.0, 15.0, 19.0], "mean_episode_reward": [218.1] * 3}
    )
    fig = plotting.plot_learning_curves({"model2": curve})
    bottom = fig.axes[1]
    assert bottom.get_lines() == [] and "almost no training\nepisode ended" in bottom.texts[0].get_text()
    plt.close(fig)
