"""``TrainSettings``: the one description of a training run. Its fields make ``pdgc train``'s
flags (parsed back to the same settings), its ranges are checked at the door, and the same
settings give the shipped agents' recorded identity and command (an old run still resumes)."""

from __future__ import annotations

import json
import re
import shlex
from dataclasses import fields
from pathlib import Path

import pytest

from pdgc_core import cli
from pdgc_core.cli.rl import train_settings_from_args
from pdgc_core.rl.algos.registry import algorithm_preset
from pdgc_core.rl.algos.settings import TrainSettings
from pdgc_core.rl.presets import complete_hyperparameters, get_preset

PRETRAINED = Path(__file__).resolve().parents[1] / "pdgc_core" / "pretrained"


def _parse(*argv: str) -> TrainSettings:
    args = cli.build_parser("train").parse_args(["train", "model4", "--out", "x", *argv])
    return train_settings_from_args(args)


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def test_every_setting_has_a_flag_with_its_help_text():
    parser = cli.build_parser("train")
    sub = next(a for a in parser._actions if a.dest == "command").choices["train"]
    by_dest = {a.dest: a for a in sub._actions}
    for f in fields(TrainSettings):
        action = by_dest[f.name]
        assert _flag(f.name) in action.option_strings
        assert action.help.startswith(f.metadata["help"].split(" (")[0])


@pytest.mark.parametrize(
    ("argv", "direct"),
    [
        (["--steps", "600"], TrainSettings(600)),
        (
            ["--steps", "600", "--seed", "3", "--preset", "paper", "--truncate", "--time-feature"]
            + ["--stack", "4", "--randomise", "0.12", "--curriculum", "--eval-every", "50"]
            + ["--eval-episodes", "7", "--converge", "--gamma", "0.9", "--net-arch", "8,8"],
            TrainSettings(
                600,
                3,
                get_preset("paper", gamma=0.9, net_arch=(8, 8)),
                truncate=True,
                time_feature=True,
                stack=4,
                randomise=0.12,
                curriculum=True,
                eval_every=50,
                eval_episodes=7,
                converge=True,
            ),
        ),
        (
            ["--steps", "64", "--algo", "sac", "--buffer-size", "1000", "--no-truncate"],
            TrainSettings(64, algo="sac", preset=algorithm_preset("sac", "default", buffer_size=1000)),
        ),
        (  # a flag's own range: updates from the first transition on (0 is in it)
            ["--steps", "64", "--algo", "td3", "--learning-starts", "0"],
            TrainSettings(64, algo="td3", preset=algorithm_preset("td3", "default", learning_starts=0)),
        ),
    ],
)
def test_the_flags_parse_to_the_settings_built_directly(argv, direct):
    parsed = _parse(*argv)
    assert parsed == direct
    assert TrainSettings(**json.loads(json.dumps(parsed.to_dict()))) == parsed  # as a runner's task


def test_every_field_given_a_value_other_than_its_default_is_read_from_its_flag():
    values = {
        "steps": "600", "seed": "5", "preset": "paper", "algo": "ppo", "stack": "3", "randomise": "0.2",
        "eval_every": "40", "eval_episodes": "9", "time_feature": "left",
    }  # fmt: skip
    argv = []
    for f in fields(TrainSettings):
        argv += [_flag(f.name)] if f.type == "bool" else [_flag(f.name), values[f.name]]
    parsed = _parse(*argv)
    for f in fields(TrainSettings):
        if f.name not in ("preset", "algo"):  # the default algorithm: the only one with two presets
            assert getattr(parsed, f.name) != f.default, f.name
    assert parsed.preset == get_preset("paper")


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["--randomise", "1.5"], "randomise must be a number in [0, 1)"),
        (["--randomise", "-0.1"], "randomise must be a number in [0, 1)"),
        (["--stack", "0"], "--stack must be a positive integer"),
        (["--eval-episodes", "0"], "--eval-episodes must be a positive integer"),
        (["--eval-every", "0"], "--eval-every must be a positive integer"),
        (["--seed", "-1"], "--seed must be a non-negative integer"),
        (["--curriculum"], "--curriculum raises the strength of --randomise"),
        (["--algo", "recurrent-ppo", "--stack", "2"], "keeps its own history"),
        (["--algo", "sac", "--preset", "paper"], "unknown sac preset 'paper'"),
    ],
)
def test_a_setting_out_of_its_range_is_one_line_and_exit_code_2(argv, words, tmp_path, capsys):
    out = tmp_path / "run"
    try:  # refused while parsing (SystemExit) or by the settings (the exit code)
        code = cli.main(["train", "model4", "--steps", "64", "--out", str(out), "--quiet", *argv])
    except SystemExit as stop:
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("pdgc: error: "), err
    assert words in err, err
    assert not out.exists()


def test_the_library_refuses_what_the_flags_refuse():
    for bad, words in [
        ({"steps": 0}, "train setting steps must be an integer >= 1, got 0"),
        ({"steps": 10, "randomise": 1.0}, "train setting randomise must be a number in [0, 1) or none"),
        ({"steps": 10, "truncate": 1}, "train setting truncate must be true or false"),
        ({"steps": 10, "algo": "a2c"}, "unknown algorithm 'a2c'"),
        ({"steps": 10, "preset": "fancy"}, "unknown preset 'fancy'"),
    ]:
        with pytest.raises(ValueError, match=re.escape(words)):
            TrainSettings(**bad)


def _shipped_agents() -> list[Path]:
    return sorted(p.parent for p in PRETRAINED.rglob("policy.json") if (p.parent / "policy.pt").is_file())


def _settings_of(meta: dict) -> TrainSettings:
    """The settings that a saved agent's metadata records."""
    sweep = meta.get("randomise")
    hyper = {**complete_hyperparameters(meta["hyperparameters"]), "name": meta["preset"]}
    return TrainSettings(
        meta["target_steps"], meta["seed"], hyper, meta.get("algo", "ppo"), truncate=meta["truncate"],
        time_feature=meta.get("time_feature", False), stack=meta.get("stack", 1),
        randomise=None if sweep is None else sweep["sigma"], curriculum=bool(sweep and sweep["ramp_steps"]),
        eval_episodes=meta["eval_episodes"], converge="converge" in meta,
    )  # fmt: skip


@pytest.mark.parametrize("folder", _shipped_agents(), ids=lambda p: str(p.relative_to(PRETRAINED)))
def test_the_settings_a_shipped_agent_records_give_its_identity_and_command(folder):
    pytest.importorskip("stable_baselines3")
    from pdgc_core.core.models import spec_from_dict
    from pdgc_core.rl.checkpoints import check_same_run
    from pdgc_core.rl.train import run_record

    meta = json.loads((folder / "policy.json").read_text())
    spec = spec_from_dict(meta["model_spec"])
    words = shlex.split(meta["command"])
    out = Path(words[words.index("--out") + 1])
    identity, start = run_record(spec, _settings_of(meta), out)
    for key, value in identity.items():
        if key == "hyperparameters":
            assert complete_hyperparameters(meta[key]) == value
        elif key in meta:
            assert meta[key] == value, key
        else:  # recorded only since these agents were trained, at the value they had
            assert (key, value) == ("time_feature", False)
    if set(identity) <= set(meta):
        check_same_run(folder, folder / "no-checkpoint", identity, "policy.json")  # it would resume
    if " --preset " in meta["command"]:  # written by the library (the CLI records its own line)
        assert start["command"] == meta["command"]
    for key in ("target_steps", "eval_stream", "seed", "preset", "truncate", "eval_episodes"):
        assert start[key] == meta[key], key


def test_tune_agent_flags_are_made_from_its_settings_and_parse_back_to_them():
    from pdgc_core.cli.rl import tune_settings_from_args
    from pdgc_core.rl.algos.tune import TuneSettings

    def parse(*argv: str) -> TuneSettings:
        base = ["tune-agent", "model3", "--trials", "3", "--storage", "s.db", "--steps", "256"]
        return tune_settings_from_args(cli.build_parser("tune-agent").parse_args([*base, *argv]))

    assert parse() == TuneSettings("model3", 256)
    argv = ["--algo", "sac", "--seed", "2", "--sampler-seed", "4", "--eval-every", "128"]
    argv += ["--eval-episodes", "3", "--startup-trials", "0", "--warmup-evals", "1", "--fix", "tau=0.01"]
    argv += ["--truncate", "--time-feature", "last3"]
    direct = TuneSettings("model3", 256, "sac", 2, 4, 128, 3, 0, 1, True, "last3", fixed={"tau": 0.01})
    assert parse(*argv) == direct
    for f in fields(TuneSettings):
        if f.name not in ("model", "fixed"):  # the MODEL argument and --fix
            assert getattr(direct, f.name) != f.default, f.name  # each flag was read
