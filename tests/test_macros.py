"""The manuscript's numbers: one helper writes them, and the paper's check finds gaps."""

from __future__ import annotations

import json
import os
import re
import time
from concurrent.futures import ThreadPoolExecutor

import pandas as pd
import pytest

from pdgc_core.publish import macros, paper


def _tex(folder) -> str:
    return (folder / macros.RESULTS_TEX).read_text()


def test_record_macro_writes_newcommand_beside_figures(tmp_path):
    figures = tmp_path / "figures"
    text = macros.record_macro("MthreePPOreward", 68.104, "{:.1f}", source="05_results", figures_dir=figures)
    assert text == "68.1"
    generated = tmp_path / "paper" / "generated"
    assert macros.generated_dir(figures) == generated
    assert "\\newcommand{\\MthreePPOreward}{68.1}" in _tex(generated)
    # a second value replaces the first, other macros stay
    macros.record_macro("RunSeed", 3, "{:d}", source="05_results", figures_dir=figures)
    macros.record_macro("MthreePPOreward", 12.0, "{:.1f}", source="05_results", figures_dir=figures)
    tex = _tex(generated)
    assert tex.count("\\MthreePPOreward}") == 1 and "{12.0}" in tex and "\\RunSeed}{3}" in tex
    recorded = macros.read_macros(generated)
    assert recorded["RunSeed"]["source"] == "05_results" and recorded["RunSeed"]["time"] <= time.time()


@pytest.mark.parametrize("name", ["M3reward", "lowercase", "with_underscore", ""])
def test_bad_macro_names_are_refused(tmp_path, name):
    with pytest.raises(ValueError, match="macro names"):
        macros.record_macro(name, 1.0, source="x", figures_dir=tmp_path / "figures")


@pytest.mark.parametrize("value", [float("nan"), float("inf"), None, [1, 2]])
def test_bad_macro_values_are_refused(tmp_path, value):
    with pytest.raises(ValueError, match="macro value"):
        macros.record_macro("Value", value, source="x", figures_dir=tmp_path / "figures")


def test_percent_signs_are_escaped_and_strings_kept(tmp_path):
    figures = tmp_path / "figures"
    assert macros.record_macro("Share", 0.25, "{:.0%}", source="x", figures_dir=figures) == "25\\%"
    assert macros.record_macro("Pair", "0.44, 0.46", "{}", source="x", figures_dir=figures) == "0.44, 0.46"


def test_macro_name_spells_digits():
    assert macros.macro_name("M", "3", "PPO+GP", "reward") == "MthreePPOGPreward"
    with pytest.raises(ValueError):
        macros.macro_name("+", "_")


def test_concurrent_writers_lose_nothing(tmp_path):
    figures = tmp_path / "figures"
    names = [macros.macro_name("Value", str(i)) for i in range(24)]
    with ThreadPoolExecutor(max_workers=6) as pool:
        list(pool.map(lambda n: macros.record_macro(n, 1.5, source="t", figures_dir=figures), names))
    generated = macros.generated_dir(figures)
    assert set(macros.read_macros(generated)) == set(names)
    assert len(re.findall(r"\\newcommand", _tex(generated))) == len(names)
    assert not [p for p in generated.iterdir() if p.name.endswith(".tmp")]


def test_record_results_names_every_cell(tmp_path):
    table = pd.DataFrame(
        {
            "model": ["model3", "model3"],
            "policy": ["CEsc", "PPO+GP"],
            "mean_reward": [49.134, 67.75],
            "ci_low": [46.0, 66.7],
            "ci_high": [52.2, 68.6],
            "survival": [0.63, 0.98],
            "mean_harvest": [50.0, 68.0],
            "mean_penalty": [-1.0, -0.25],
            "mean_length": [170.0, 199.0],
            "mean_study_reward": [51.0, 68.0],
        }
    )
    texts = macros.record_results(table, source="05_results", figures_dir=tmp_path / "figures")
    assert texts["MthreeCEscreward"] == "49.13"
    assert texts["MthreePPOGPsurvival"] == "98"
    assert {"MthreePPOGPlow", "MthreePPOGPhigh", "MthreeCEscstudyreward", "MthreeCEscpenalty"} <= set(texts)


# --- the paper's input check -------------------------------------------------------------------


TEXT = r"""\documentclass{article}
\newcommand{\Local}{x}
\begin{document}
$\Delta$ \Local{} reward \MthreePPOreward{} and \Missing. % \Commented
\includegraphics[width=2cm]{fig_a}
\input{../figures/table_b}
\end{document}
"""


def _setup(tmp_path):
    figures = tmp_path / "figures"
    tex = tmp_path / "paper.tex"
    tex.write_text(TEXT)
    macros.record_macro(
        "MthreePPOreward", 1.0, source="05_results", figures_dir=figures, profile="smoke", seed=0
    )
    return figures, macros.generated_dir(figures), tex


def test_paper_sources_finds_results_macros_figures_and_tables(tmp_path):
    _, _, tex = _setup(tmp_path)
    used = paper.paper_sources(tex)
    assert used.macros == {"MthreePPOreward", "Missing"}  # not \Delta, \Local or the comment
    assert used.figures == ("fig_a",) and used.tables == ("table_b",)


def test_check_reports_missing_macros_figures_and_tables(tmp_path):
    figures, generated, tex = _setup(tmp_path)
    problems = paper.check_sources(figures, generated, tmp_path / "build", tex)
    assert any("\\Missing" in p for p in problems)
    assert any("fig_a.pdf" in p for p in problems)
    assert any("table_b.tex" in p for p in problems)
    assert not any("MthreePPOreward" in p for p in problems)


def test_check_reports_outputs_older_than_their_notebook_run(tmp_path):
    figures, generated, tex = _setup(tmp_path)
    tex.write_text(TEXT.replace(r"\Missing", ""))
    for name in ("fig_a.pdf", "table_b.tex"):
        (figures / name).write_text("x")
    assert paper.check_sources(figures, generated, tmp_path / "build", tex) == []
    # table_b comes from notebook 05 (manifest); 05 ran again after it was written
    old = time.time() - 3600
    os.utime(figures / "table_b.tex", (old, old))
    manifest = {
        "format": "pdgc-manifest-1",
        "files": {"table_b.tex": {"notebook": "05_results", "time": old, "profile": "smoke", "seed": 0}},
    }
    (figures / "provenance.json").write_text(json.dumps(manifest))
    executed = tmp_path / "build" / "notebooks" / "05_results.ipynb"
    executed.parent.mkdir(parents=True)
    start = pd.Timestamp.now(tz="UTC").isoformat()
    executed.write_text(json.dumps({"cells": [], "metadata": {"papermill": {"start_time": start}}}))
    problems = paper.check_sources(figures, generated, tmp_path / "build", tex, slack_s=60)
    assert len(problems) == 1 and "table_b.tex is older than the last run of 05_results" in problems[0]


def test_check_reports_numbers_and_outputs_from_different_runs(tmp_path):
    figures, generated, tex = _setup(tmp_path)
    tex.write_text(TEXT.replace(r"\Missing", ""))
    for name in ("fig_a.pdf", "table_b.tex"):
        (figures / name).write_text("x")
    entry = {"notebook": "05_results", "time": time.time(), "profile": "paper", "seed": 0}
    (figures / "provenance.json").write_text(
        json.dumps({"format": "pdgc-manifest-1", "files": {"table_b.tex": entry}})
    )
    problems = paper.check_sources(figures, generated, tmp_path / "build", tex)
    assert len(problems) == 1 and "different runs" in problems[0]


def _ready(tmp_path):
    """A run whose inputs are complete: the check finds nothing."""
    figures, generated, tex = _setup(tmp_path)
    tex.write_text(TEXT.replace(r"\Missing", r"\RunSeed"))
    macros.record_macro(
        "RunSeed", 3, "{:d}", source="05_results", figures_dir=figures, profile="smoke", seed=0
    )
    for name in ("fig_a.pdf", "table_b.tex"):
        (figures / name).write_text("x")
    assert paper.check_sources(figures, generated, tmp_path / "build", tex) == []
    return figures, generated, tex


def test_check_reads_the_file_latex_reads(tmp_path):
    figures, generated, tex = _ready(tmp_path)
    results = generated / macros.RESULTS_TEX
    full = results.read_text()
    assert macros.tex_macros(generated) == {"MthreePPOreward": "1.00", "RunSeed": "3"}
    # a macro deleted from results.tex (results.json still records it)
    results.write_text("\n".join(x for x in full.splitlines() if "RunSeed" not in x))
    problems = paper.check_sources(figures, generated, tmp_path / "build", tex)
    assert len(problems) == 1 and "\\RunSeed" in problems[0] and "does not define" in problems[0]
    # a value edited by hand
    results.write_text(full.replace("{3}", "{4}"))
    problems = paper.check_sources(figures, generated, tmp_path / "build", tex)
    assert len(problems) == 1 and "'4'" in problems[0] and "'3'" in problems[0]
    # emptied, or the definitions commented out
    for text in ("", "% " + full.replace("\n", "\n% ")):
        results.write_text(text)
        problems = paper.check_sources(figures, generated, tmp_path / "build", tex)
        assert len(problems) == 1 and "defines no macros" in problems[0]


@pytest.mark.parametrize(
    "text, match",
    [
        ('{"RunSeed": {"value": "3"', "not valid JSON"),
        ("[1, 2]", "JSON object, not list"),
        ('{"RunSeed": "3"}', "'RunSeed' is not a recorded macro"),
        ('{"RunSeed": {"value": 3, "source": "x", "time": 1}}', "'RunSeed' is not a recorded macro"),
        ('{"RunSeed": {"value": "3", "source": "x", "time": "now"}}', "no time"),
    ],
)
def test_a_broken_results_json_is_one_line_naming_it(tmp_path, text, match):
    figures, generated, tex = _ready(tmp_path)
    (generated / macros.RESULTS_JSON).write_text(text)
    with pytest.raises(ValueError, match=match):
        macros.read_macros(generated)
    problems = paper.check_sources(figures, generated, tmp_path / "build", tex)
    assert len(problems) == 1 and str(generated / macros.RESULTS_JSON) in problems[0] and match in problems[0]


@pytest.mark.parametrize("text", ['{"files": {', "[1]", '{"files": [1]}'])
def test_a_broken_manifest_is_one_problem_naming_it(tmp_path, text):
    figures, generated, tex = _ready(tmp_path)
    (figures / "provenance.json").write_text(text)
    problems = paper.check_sources(figures, generated, tmp_path / "build", tex)
    assert len(problems) == 1 and str(figures / "provenance.json") in problems[0]


def test_the_check_counts_only_the_branch_of_a_conditional_that_the_run_takes(tmp_path):
    from pdgc_core.publish.paper import resolve_conditionals

    tex = tmp_path / "paper.tex"
    tex.write_text(
        "\\ifnum\\StabProfileIsFull=1\nThe same rows.\n\\else\n"
        "\\begin{figure}\\includegraphics{fig_b}\\end{figure}\n\\fi\n"
        "\\begin{figure}\\includegraphics{fig_a}\\end{figure} \\MacroX\n"
    )
    assert paper.paper_sources(tex, {"StabProfileIsFull": "1"}).figures == ("fig_a",)
    assert paper.paper_sources(tex, {"StabProfileIsFull": "0"}).figures == ("fig_b", "fig_a")
    assert paper.paper_sources(tex).figures == ("fig_b", "fig_a")  # no run: every branch
    assert resolve_conditionals("\\ifnum\\Other=1 x\\fi", {}) == "\\ifnum\\Other=1 x\\fi"


def test_every_count_the_paper_prints_equals_what_it_counts():
    """The committed numbers of the paper profile: \\SeedCount is the shipped seeds, \\NoiseRows
    the committed noise rows, \\RobSets the robust rows ... (each count macro has a counter)."""
    from pdgc_core.publish.macros import count_problems
    from pdgc_core.utils.paths import repo_root

    generated = repo_root() / "paper" / "generated"
    defined = macros.tex_macros(generated)
    assert defined["RunProfile"] == "paper"
    assert count_problems(defined, repo_root()) == []


def test_a_wrong_count_and_an_unchecked_count_are_named():
    from pdgc_core.publish.macros import count_problems, is_count, shipped_seeds
    from pdgc_core.utils.paths import repo_root

    root = repo_root()
    seeds = shipped_seeds(root)
    assert seeds == len(list((root / "pdgc_core" / "pretrained" / "model4").glob("seed[0-9]*")))
    problems = count_problems({"SeedCount": "2", "BogusRows": "3", "MthreePPOreward": "2"}, root)
    assert problems == [
        "\\BogusRows is a count that nothing checks: add it to pdgc_core.publish.macros.COUNTS",
        f"\\SeedCount prints '2', but it counts {seeds}",
    ]
    assert is_count("NoiseRows") and is_count("StabFullSetsMin") and not is_count("MthreePPOreward")
    assert count_problems({"SeedCount": str(seeds), "NoiseEpisodes": "1,000"}, root) == []
