"""A probe of the command line: bad command lines and damaged files across every command.

Each case runs in-process through :func:`pdgc_core.cli.main` and must end with exit code 2
and one line ``pdgc: error: ...``: no traceback, no silent wrong result. The saved folders
(copies of the shipped Model 1 agents, damaged in various ways) are made once per module.
``scripts/probe_report.py`` prints every case with its message.
"""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from collections.abc import Sequence
from pathlib import Path

import pytest

from pdgc_core import cli

REPO = Path(__file__).resolve().parent.parent
PRETRAINED = REPO / "pdgc_core" / "pretrained" / "model1"
SWEEP_ROWS = REPO / "figures" / "stability-full"

# small budgets everywhere: a case that is wrongly accepted still finishes quickly
SIM = ["simulate", "1", "--episodes", "3", "--quiet"]
CMORT = ["simulate", "1", "--policy", "cmort:0.1"]  # a good command line, but for one option
EVAL = ["evaluate", "1", "--episodes", "3", "--quiet"]
TUNE = ["tune", "1", "--grid", "3", "--episodes", "2", "--quiet"]
TUNE_CMORT = ["tune", "1", "--strategy", "cmort"]
TRAIN = ["train", "1", "--steps", "10", "--eval-episodes", "2", "--quiet"]
SMOOTH = ["smooth", "1", "--episodes", "2", "--quiet"]
OPT = ["optimal", "1", "--grid", "8", "--episodes", "0", "--quiet"]
STAB = ["stability", "--train-steps", "1", "--tune-grid", "2", "--tune-episodes", "1", "--quiet"]
SWEEP = [*STAB, "--strengths", "0.1", "--sets", "1"]

# (case id, command line); {name} stands for a path of the fixture ``saved``
CASES: list[tuple[str, list[str]]] = [
    # --- no or unknown command ---------------------------------------------------------------
    ("no-command", []),
    ("unknown-command", ["fly"]),
    ("models-unknown-flag", ["models", "--bogus"]),
    # --- simulate: models and parameters -----------------------------------------------------
    ("sim-unknown-model", ["simulate", "model9", "--policy", "cmort:0.1"]),
    ("sim-model-0", ["simulate", "0", "--policy", "cmort:0.1"]),
    ("sim-unknown-variant", [*SIM, "--variant", "NOPE", "--policy", "cmort:0.1"]),
    ("sim-variant-on-model1", [*SIM, "--variant", "KFLUC", "--policy", "cmort:0.1"]),
    ("sim-param-no-value", [*SIM, "--param", "beta", "--policy", "cmort:0.1"]),
    ("sim-param-not-number", [*SIM, "--param", "r=abc", "--policy", "cmort:0.1"]),
    ("sim-param-unknown", [*SIM, "--param", "nosuch=1", "--policy", "cmort:0.1"]),
    ("sim-param-nan", [*SIM, "--param", "r=nan", "--policy", "cmort:0.1"]),
    ("sim-param-inf", [*SIM, "--param", "K=inf", "--policy", "cmort:0.1"]),
    ("sim-param-negative-K", [*SIM, "--param", "K=-1", "--policy", "cmort:0.1"]),
    (
        "sim-x0-wrong-length",
        ["simulate", "3", "--episodes", "3", "--param", "x0=0.5", "--policy", "cmort:0.1"],
    ),
    ("sim-param-negative-sigma", [*SIM, "--param", "sigma=-0.1", "--policy", "cmort:0.1"]),
    ("sim-x0-negative", [*SIM, "--param", "x0=-1", "--policy", "cmort:0.1"]),
    ("sim-noise-unknown", [*SIM, "--noise", "pink", "--policy", "cmort:0.1"]),
    # --- simulate: policy specs ----------------------------------------------------------------
    ("sim-no-policy", SIM),
    ("sim-policy-unknown-kind", [*SIM, "--policy", "bogus:1"]),
    ("sim-policy-no-colon", [*SIM, "--policy", "cmort"]),
    ("sim-policy-empty-args", [*SIM, "--policy", "cmort:"]),
    ("sim-cmort-not-number", [*SIM, "--policy", "cmort:abc"]),
    ("sim-cmort-above-1", [*SIM, "--policy", "cmort:1.5"]),
    ("sim-cmort-negative", [*SIM, "--policy", "cmort:-0.1"]),
    ("sim-cmort-nan", [*SIM, "--policy", "cmort:nan"]),
    ("sim-cmort-too-many", [*SIM, "--policy", "cmort:0.1,0.2,0.3"]),
    ("sim-cmort-fraction-too-large", [*SIM, "--policy", "cmort:0.6@2"]),
    ("sim-cmort-fraction-text", [*SIM, "--policy", "cmort:0.1@x"]),
    ("sim-cmort-fraction-negative", [*SIM, "--policy", "cmort:0.1@-1"]),
    ("sim-cesc-negative", [*SIM, "--policy", "cesc:-1"]),
    ("sim-cesc-inf", [*SIM, "--policy", "cesc:inf"]),
    ("sim-precautionary-lower-above-upper", [*SIM, "--policy", "precautionary:0.5,0.1,0.2"]),
    ("sim-precautionary-too-few", [*SIM, "--policy", "precautionary:0.1,0.2"]),
    ("sim-ppo-missing-folder", [*SIM, "--policy", "ppo:{missing}"]),
    ("sim-ppo-file-not-folder", [*SIM, "--policy", "ppo:{file}"]),
    ("sim-ppo-json-changed", [*SIM, "--policy", "ppo:{ppo_changed}"]),
    ("sim-ppo-json-truncated", [*SIM, "--policy", "ppo:{ppo_truncated}"]),
    ("sim-ppo-json-empty", [*SIM, "--policy", "ppo:{ppo_empty}"]),
    ("sim-ppo-json-list", [*SIM, "--policy", "ppo:{ppo_list}"]),
    ("sim-ppo-json-foreign-format", [*SIM, "--policy", "ppo:{ppo_foreign}"]),
    ("sim-ppo-json-no-model", [*SIM, "--policy", "ppo:{ppo_no_model}"]),
    ("sim-ppo-weights-missing", [*SIM, "--policy", "ppo:{ppo_no_weights}"]),
    ("sim-ppo-weights-garbage", [*SIM, "--policy", "ppo:{ppo_bad_weights}"]),
    ("sim-ppo-manifest-truncated", [*SIM, "--policy", "ppo:{ppo_bad_manifest}"]),
    ("sim-ppo-is-gp-folder", [*SIM, "--policy", "ppo:{gp}"]),
    ("sim-gp-is-ppo-folder", [*SIM, "--policy", "gp:{ppo}"]),
    ("sim-gp-npz-garbage", [*SIM, "--policy", "gp:{gp_bad_npz}"]),
    ("sim-gp-npz-truncated", [*SIM, "--policy", "gp:{gp_truncated_npz}"]),
    ("sim-gp-json-wrong-shape", [*SIM, "--policy", "gp:{gp_wrong_shape}"]),
    ("sim-optimal-npz-garbage", [*SIM, "--policy", "optimal:{opt_bad_npz}"]),
    ("sim-optimal-json-no-grid", [*SIM, "--policy", "optimal:{opt_no_grid}"]),
    ("sim-optimal-other-model", ["simulate", "3", "--episodes", "3", "--policy", "optimal:{opt}"]),
    ("sim-ppo-other-model", ["simulate", "3", "--episodes", "3", "--policy", "ppo:{ppo}"]),
    ("sim-pretrained-unknown-seed", [*SIM, "--policy", "ppo:pretrained@99"]),
    ("sim-pretrained-seed-not-number", [*SIM, "--policy", "ppo:pretrained@x"]),
    ("sim-ppo-t-is-gp-folder", [*SIM, "--policy", "ppo-t:{gp}"]),
    ("sim-optimal-pretrained-model3", ["simulate", "3", "--episodes", "3", "--policy", "optimal:pretrained"]),
    # --- simulate: counts and outputs ----------------------------------------------------------
    ("sim-episodes-0", [*CMORT, "--episodes", "0"]),
    ("sim-episodes-negative", [*CMORT, "--episodes", "-1"]),
    ("sim-episodes-text", [*CMORT, "--episodes", "many"]),
    ("sim-episodes-float", [*CMORT, "--episodes", "1e3"]),
    ("sim-seed-negative", [*SIM, "--policy=cmort:0.1", "--seed", "-1"]),
    ("sim-seed-float", [*SIM, "--policy=cmort:0.1", "--seed", "1.5"]),
    ("sim-out-missing-folder", [*SIM, "--policy=cmort:0.1", "--out", "{missing}/x.csv"]),
    ("sim-out-is-folder", [*SIM, "--policy=cmort:0.1", "--out", "{empty}"]),
    (
        "sim-two-outputs-one-path",
        [*SIM, "--policy=cmort:0.1", "--out", "{new}.csv", "--trajectories", "{new}.csv"],
    ),
    ("sim-out-onto-own-weights", [*SIM, "--policy", "ppo:{ppo_victim}", "--out", "{ppo_victim}/policy.pt"]),
    ("sim-out-inside-own-input", [*SIM, "--policy", "gp:{gp}", "--out", "{gp}/episodes.csv"]),
    (
        "sim-trajectories-onto-saved-file",
        [*SIM, "--policy=cmort:0.1", "--trajectories", "{opt}/optimal.json"],
    ),
    ("sim-out-onto-manifest", [*SIM, "--policy=cmort:0.1", "--out", "{ppo}/manifest.json"]),
    # --- tune ------------------------------------------------------------------------------------
    ("tune-no-strategy", TUNE),
    ("tune-unknown-strategy", [*TUNE, "--strategy", "bogus"]),
    ("tune-grid-1", [*TUNE_CMORT, "--grid", "1"]),
    ("tune-grid-0", [*TUNE_CMORT, "--grid", "0"]),
    ("tune-grid-negative", [*TUNE_CMORT, "--grid", "-3"]),
    ("tune-episodes-0", [*TUNE_CMORT, "--episodes", "0"]),
    ("tune-jobs-0", [*TUNE, "--strategy=cmort", "--jobs", "0"]),
    ("tune-out-onto-saved-npz", [*TUNE, "--strategy=cmort", "--out", "{opt}/optimal.npz"]),
    ("tune-out-is-folder", [*TUNE, "--strategy=cmort", "--out", "{empty}"]),
    ("tune-unknown-model", ["tune", "model5", "--strategy", "cmort"]),
    # --- evaluate --------------------------------------------------------------------------------
    ("eval-no-policy", EVAL),
    ("eval-same-policy-twice", [*EVAL, "--policy", "cmort:0.1", "--policy", "cmort:0.1"]),
    ("eval-unknown-counting", [*EVAL, "--policy", "cmort:0.1", "--counting", "generous"]),
    ("eval-out-onto-weights", [*EVAL, "--policy", "ppo:{ppo_victim}", "--out", "{ppo_victim}/policy.pt"]),
    ("eval-out-onto-gp-arrays", [*EVAL, "--policy", "gp:{gp}", "--out", "{gp}/gp.npz"]),
    (
        "eval-out-onto-optimal-arrays",
        [*EVAL, "--policy", "optimal:{opt_victim}", "--out", "{opt_victim}/optimal.npz"],
    ),
    ("eval-out-into-pretrained", [*EVAL, "--policy", "ppo:pretrained", "--out", "{pretrained}/probe.csv"]),
    ("eval-second-policy-missing", [*EVAL, "--policy", "cmort:0.1", "--policy", "ppo:{missing}"]),
    ("eval-episodes-0", ["evaluate", "1", "--policy", "cmort:0.1", "--episodes", "0"]),
    ("eval-gp-other-model", ["evaluate", "2", "--episodes", "3", "--policy", "gp:{gp}"]),
    # --- train -----------------------------------------------------------------------------------
    ("train-no-steps", ["train", "1", "--out", "{new}"]),
    ("train-no-out", ["train", "1", "--steps", "10"]),
    ("train-steps-0", ["train", "1", "--steps", "0", "--out", "{new}"]),
    ("train-steps-negative", ["train", "1", "--steps", "-5", "--out", "{new}"]),
    ("train-out-optimal-folder", [*TRAIN, "--out", "{opt_victim}"]),
    ("train-out-gp-folder", [*TRAIN, "--out", "{gp_victim}"]),
    ("train-out-sweep-folder", [*TRAIN, "--out", "{sweep}"]),
    ("train-out-checkpoint-folder", [*TRAIN, "--out", "{checkpoint}"]),
    ("train-out-is-file", [*TRAIN, "--out", "{file}"]),
    ("train-out-holds-a-run", [*TRAIN, "--out", "{ppo}"]),
    ("train-resume-nothing", [*TRAIN, "--out", "{new}", "--resume"]),
    ("train-gamma-above-1", [*TRAIN, "--out", "{new}", "--gamma", "1.5"]),
    ("train-gamma-negative", [*TRAIN, "--out", "{new}", "--gamma", "-0.1"]),
    ("train-gamma-nan", [*TRAIN, "--out", "{new}", "--gamma", "nan"]),
    ("train-learning-rate-0", [*TRAIN, "--out", "{new}", "--learning-rate", "0"]),
    ("train-learning-rate-inf", [*TRAIN, "--out", "{new}", "--learning-rate", "inf"]),
    ("train-learning-rate-above-1", [*TRAIN, "--out", "{new}", "--learning-rate", "5"]),
    ("train-n-envs-0", [*TRAIN, "--out", "{new}", "--n-envs", "0"]),
    ("train-n-steps-negative", [*TRAIN, "--out", "{new}", "--n-steps", "-4"]),
    ("train-batch-size-1", [*TRAIN, "--out", "{new}", "--batch-size", "1"]),
    ("train-n-epochs-0", [*TRAIN, "--out", "{new}", "--n-epochs", "0"]),
    ("train-clip-range-0", [*TRAIN, "--out", "{new}", "--clip-range", "0"]),
    ("train-clip-range-vf-negative", [*TRAIN, "--out", "{new}", "--clip-range-vf", "-1"]),
    ("train-gae-lambda-2", [*TRAIN, "--out", "{new}", "--gae-lambda", "2"]),
    ("train-ent-coef-negative", [*TRAIN, "--out", "{new}", "--ent-coef", "-1"]),
    ("train-vf-coef-negative", [*TRAIN, "--out", "{new}", "--vf-coef", "-0.5"]),
    ("train-max-grad-norm-0", [*TRAIN, "--out", "{new}", "--max-grad-norm", "0"]),
    ("train-target-kl-negative", [*TRAIN, "--out", "{new}", "--target-kl", "-1"]),
    ("train-log-std-init-10", [*TRAIN, "--out", "{new}", "--log-std-init", "10"]),
    ("train-init-mortality-1.5", [*TRAIN, "--out", "{new}", "--init-mortality", "1.5"]),
    ("train-net-arch-zero", [*TRAIN, "--out", "{new}", "--net-arch", "0,64"]),
    ("train-net-arch-empty", [*TRAIN, "--out", "{new}", "--net-arch", ","]),
    ("train-net-arch-text", [*TRAIN, "--out", "{new}", "--net-arch", "wide"]),
    ("train-activation-unknown", [*TRAIN, "--out", "{new}", "--activation", "sigmoid"]),
    ("train-lr-schedule-unknown", [*TRAIN, "--out", "{new}", "--lr-schedule", "cosine"]),
    ("train-preset-unknown", [*TRAIN, "--out", "{new}", "--preset", "fast"]),
    ("train-seeds-and-resume", [*TRAIN, "--out", "{new}", "--seeds", "0-1", "--resume"]),
    ("train-seed-and-seeds", [*TRAIN, "--out", "{new}", "--seed", "1", "--seeds", "0-1"]),
    ("train-seeds-bad", [*TRAIN, "--out", "{new}", "--seeds", "two"]),
    ("train-seeds-out-optimal-folder", [*TRAIN, "--out", "{opt_victim}", "--seeds", "0"]),
    ("train-eval-every-0", [*TRAIN, "--out", "{new}", "--eval-every", "0"]),
    ("train-eval-episodes-0", ["train", "1", "--steps", "10", "--out", "{new}", "--eval-episodes", "0"]),
    # --- smooth ----------------------------------------------------------------------------------
    ("smooth-ppo-missing", [*SMOOTH, "--ppo", "{missing}", "--out", "{new}"]),
    ("smooth-ppo-is-gp", [*SMOOTH, "--ppo", "{gp}", "--out", "{new}"]),
    ("smooth-ppo-damaged", [*SMOOTH, "--ppo", "{ppo_changed}", "--out", "{new}"]),
    ("smooth-out-is-input", [*SMOOTH, "--ppo", "{ppo_victim}", "--out", "{ppo_victim}"]),
    ("smooth-out-inside-input", [*SMOOTH, "--ppo", "{ppo}", "--out", "{ppo}/gp"]),
    ("smooth-out-holds-gp", [*SMOOTH, "--ppo", "{ppo}", "--out", "{gp_victim}"]),
    ("smooth-out-holds-optimal", [*SMOOTH, "--ppo", "{ppo}", "--out", "{opt_victim}"]),
    ("smooth-episodes-0", ["smooth", "1", "--ppo", "{ppo}", "--out", "{new}", "--episodes", "0"]),
    ("smooth-other-model", ["smooth", "3", "--ppo", "{ppo}", "--out", "{new}", "--quiet"]),
    ("smooth-seeds-out-is-input", [*SMOOTH, "--ppo", "{ppo}", "--out", "{ppo}", "--seeds", "0"]),
    # --- optimal ---------------------------------------------------------------------------------
    ("optimal-out-ppo-folder", [*OPT, "--out", "{ppo_victim}"]),
    ("optimal-out-gp-folder", [*OPT, "--out", "{gp_victim}"]),
    ("optimal-out-sweep-folder", [*OPT, "--out", "{sweep}"]),
    ("optimal-out-is-file", [*OPT, "--out", "{file}"]),
    ("optimal-no-out", OPT),
    ("optimal-grid-too-small", ["optimal", "1", "--grid", "4", "--out", "{new}"]),
    ("optimal-grid-text", ["optimal", "1", "--grid", "a,b", "--out", "{new}"]),
    ("optimal-grid-too-many-axes", [*OPT[:2], "--grid", "8,8", "--episodes", "0", "--out", "{new}"]),
    ("optimal-grid-too-few-axes", ["optimal", "3", "--grid", "8", "--episodes", "0", "--out", "{new}"]),
    ("optimal-nodes-negative", [*OPT, "--nodes", "-1", "--out", "{new}"]),
    ("optimal-threads-0", [*OPT, "--threads", "0", "--out", "{new}"]),
    ("optimal-episodes-negative", ["optimal", "1", "--grid", "8", "--episodes", "-1", "--out", "{new}"]),
    # --- stability -------------------------------------------------------------------------------
    ("stab-nothing", ["stability"]),
    ("stab-strength-1.5", [*STAB, "--strengths", "1.5", "--sets", "1", "--out", "{new}"]),
    ("stab-strength-negative", [*STAB, "--strengths", "-0.1", "--sets", "1", "--out", "{new}"]),
    ("stab-strength-text", [*STAB, "--strengths", "strong", "--sets", "1", "--out", "{new}"]),
    ("stab-sets-0", [*STAB, "--strengths", "0.1", "--sets", "0", "--out", "{new}"]),
    ("stab-no-out", SWEEP),
    ("stab-out-ppo-folder", [*SWEEP, "--out", "{ppo_victim}"]),
    ("stab-out-is-file", [*SWEEP, "--out", "{file}"]),
    ("stab-address-without-ray", [*SWEEP, "--out", "{new}", "--address", "auto"]),
    ("stab-backend-unknown", [*SWEEP, "--out", "{new}", "--backend", "slurm"]),
    ("stab-preset-unknown", [*SWEEP, "--out", "{new}", "--preset", "fast"]),
    ("stab-tune-grid-1", [*STAB, "--strengths", "0.1", "--sets", "1", "--out", "{new}", "--tune-grid", "1"]),
    ("stab-other-settings", [*SWEEP, "--out", "{sweep}"]),
    ("stab-figures-without-summarise", [*SWEEP, "--out", "{new}", "--figures", "{empty}"]),
    ("stab-summarise-missing", ["stability", "--summarise", "{missing}"]),
    ("stab-summarise-empty", ["stability", "--summarise", "{empty}"]),
    ("stab-summarise-file", ["stability", "--summarise", "{file}"]),
    ("stab-summarise-ppo-folder", ["stability", "--summarise", "{ppo}"]),
    ("stab-summarise-with-sweep-options", ["stability", "--summarise", "{sweep}", "--out", "{new}"]),
    ("stab-summarise-figures-into-saved", ["stability", "--summarise", "{sweep}", "--figures", "{opt}"]),
    (
        "stab-summarise-figures-onto-row",
        ["stability", "--summarise", "{sweep}", "--figures", "{sweep}/{row}"],
    ),
    # --- reproduce -------------------------------------------------------------------------------
    ("repro-profile-unknown", ["reproduce", "--profile", "huge"]),
    ("repro-only-unknown", ["reproduce", "--only", "99", "--build", "{new}", "--figures", "{new}-fig"]),
    ("repro-build-ppo-folder", ["reproduce", "--build", "{ppo}", "--figures", "{new}"]),
    ("repro-build-and-figures-one-path", ["reproduce", "--build", "{new}", "--figures", "{new}"]),
    ("repro-figures-optimal-folder", ["reproduce", "--build", "{new}", "--figures", "{opt}"]),
    ("repro-build-over-notebooks", ["reproduce", "--build", "{repo}", "--figures", "{new}", "--only", "01"]),
    ("repro-figures-into-notebooks", ["reproduce", "--build", "{new}", "--figures", "{repo}/notebooks"]),
    ("repro-seed-negative", ["reproduce", "--seed", "-1"]),
]


def _copy(src: Path, dst: Path, drop_manifest: bool = False) -> Path:
    shutil.copytree(src, dst)
    if drop_manifest:
        (dst / "manifest.json").unlink()
    return dst


def make_saved(root: Path) -> dict[str, str]:
    """Saved folders and damaged copies under ``root``; the paths by name, as text."""
    ppo, gp, opt = PRETRAINED / "seed0" / "ppo", PRETRAINED / "seed0" / "gp", PRETRAINED / "optimal"
    paths: dict[str, Path] = {
        "missing": root / "no-such-folder",
        "new": root / "new",
        "empty": root / "empty",
    }
    paths["empty"].mkdir()
    paths["file"] = root / "file.txt"
    paths["file"].write_text("not a folder\n")
    for name, src in (("ppo", ppo), ("gp", gp), ("opt", opt)):
        paths[name] = _copy(src, root / name)
        paths[f"{name}_victim"] = _copy(src, root / f"{name}_victim")  # outputs aimed at it
    # damaged PPO folders: with the manifest a change is caught by its checksum; without
    # (a folder from before manifests) the loader's own checks must catch it
    paths["ppo_changed"] = _copy(ppo, root / "ppo_changed")
    meta = paths["ppo_changed"] / "policy.json"
    meta.write_text(meta.read_text().replace('"PPO"', '"PPX"'))
    damaged = {
        "ppo_truncated": ("policy.json", lambda b: b[: len(b) // 2]),
        "ppo_empty": ("policy.json", lambda b: b""),
        "ppo_list": ("policy.json", lambda b: b"[1, 2, 3]"),
        "ppo_foreign": ("policy.json", lambda b: b.replace(b"pdgc-ppo-1", b"pdgc-gp-2")),
        "ppo_no_model": ("policy.json", lambda b: _drop_fields(b, "model", "model_spec")),
        "ppo_bad_weights": ("policy.pt", lambda b: b"garbage" * 10),
        "gp_bad_npz": ("gp.npz", lambda b: b"PK\x03\x04 not a zip"),
        "gp_wrong_shape": ("gp.json", lambda b: _drop_fields(b, "thetas")),
        "opt_bad_npz": ("optimal.npz", lambda b: b[:100]),
        "opt_no_grid": ("optimal.json", lambda b: _drop_fields(b, "grid")),
    }
    sources = {"ppo": ppo, "gp": gp, "opt": opt}
    for name, (file, damage) in damaged.items():
        folder = _copy(sources[name.split("_")[0]], root / name, drop_manifest=True)
        (folder / file).write_bytes(damage((folder / file).read_bytes()))
        paths[name] = folder
    paths["ppo_no_weights"] = _copy(ppo, root / "ppo_no_weights")
    (paths["ppo_no_weights"] / "policy.pt").unlink()
    paths["ppo_bad_manifest"] = _copy(ppo, root / "ppo_bad_manifest")
    (paths["ppo_bad_manifest"] / "manifest.json").write_text('{"format": "pdgc-manifest-1", "fil')
    paths["gp_truncated_npz"] = _copy(gp, root / "gp_truncated_npz")
    npz = paths["gp_truncated_npz"] / "gp.npz"
    npz.write_bytes(npz.read_bytes()[:200])
    # a training checkpoint and a stability sweep (its settings and two rows)
    checkpoint = root / "run" / "checkpoints" / "ckpt_0000000100"
    checkpoint.mkdir(parents=True)
    (checkpoint / "state.json").write_text("{}")
    (checkpoint / "manifest.json").write_text(_manifest(checkpoint, "state.json"))
    paths["checkpoint"] = checkpoint
    rows = sorted(SWEEP_ROWS.glob("sigma*.json"))[:2]
    paths["sweep"] = root / "sweep"
    paths["sweep"].mkdir()
    for src in [SWEEP_ROWS / "_sweep.json", *rows]:
        shutil.copy(src, paths["sweep"] / src.name)
    out = {k: str(v) for k, v in paths.items()}
    out.update(pretrained=str(REPO / "pdgc_core" / "pretrained"), repo=str(REPO), row=rows[0].name)
    return out


def _drop_fields(text: bytes, *names: str) -> bytes:
    data = json.loads(text)
    return json.dumps({k: v for k, v in data.items() if k not in names}).encode()


def _manifest(folder: Path, *names: str) -> str:
    import hashlib

    files = {}
    for name in names:
        data = (folder / name).read_bytes()
        files[name] = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
    return json.dumps({"format": "pdgc-manifest-1", "files": files})


def run_case(argv: Sequence[str], saved: dict[str, str]) -> tuple[int, str]:
    """Run ``pdgc argv`` (placeholders filled in) in-process: its exit code and stderr."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main([a.format(**saved) for a in argv])
        except SystemExit as stop:
            code = stop.code if isinstance(stop.code, int) else 2
    return code, err.getvalue()


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> dict[str, str]:
    pytest.importorskip("stable_baselines3")
    return make_saved(tmp_path_factory.mktemp("probe"))


def test_the_probe_is_large_and_its_ids_unique():
    ids = [case for case, _ in CASES]
    assert len(ids) >= 100 and len(set(ids)) == len(ids)


@pytest.mark.parametrize(("case", "argv"), CASES, ids=[c for c, _ in CASES])
def test_bad_input_is_one_error_line(saved, case, argv):
    code, err = run_case(argv, saved)
    assert "Traceback" not in err, err
    assert code == 2, f"{case}: exit code {code}; stderr: {err}"
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("pdgc: error: "), err


def test_refused_outputs_left_the_inputs_whole(saved):
    """After the probe (whatever order it ran in), the folders outputs were aimed at still
    load: the refusals came before any write."""
    from pdgc_core.optimal.policy import OptimalPolicy
    from pdgc_core.rl.algos.agent import AgentPolicy
    from pdgc_core.rl.gp import GPPolicy

    for _, argv in CASES:
        if "victim" in " ".join(argv):
            run_case(argv, saved)
    AgentPolicy.load(saved["ppo_victim"])
    GPPolicy.load(saved["gp_victim"])
    OptimalPolicy.load(saved["opt_victim"])
    assert not Path(saved["new"]).exists()
