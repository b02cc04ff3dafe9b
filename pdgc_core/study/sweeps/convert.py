"""The one-time conversion of sweep folders written before the sweep base: each row checked
as its old format checked it, then sealed in the new format; the settings file rewritten to
name the sweep's kind and to record the conversion (``converted``).

Run once on the committed folders (``figures/stability-full``, ``figures/noise``,
``figures/robust-full``) with :func:`convert_folder`; a row the old check refuses stops the
conversion before anything is written, naming it. A folder interrupted part-way converts
again (rows already sealed in the new format are checked as such).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pdgc_core.core.artifacts import read_json
from pdgc_core.study.sweeps.base import FORMAT, SWEEP_FILE, Sweep
from pdgc_core.utils.files import atomic_write, sha256_bytes
from pdgc_core.utils.runner import read_row, row_paths

__all__ = ["CONVERTER", "convert_folder"]

CONVERTER = "pdgc_core.study.sweeps.convert:convert_folder"
OLD_FIELDS = ("schema", "key", "settings_digest", "checksum")  # the old seals' fields
OLD_FILES = {"stability": "_sweep.json", "noise": "_noise_sweep.json", "robust": "_robust.json"}


def _old_sha(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return sha256_bytes(text.encode())


def _old_settings(kind: str, folder: Path) -> dict[str, Any]:
    data = read_json(folder / OLD_FILES[kind])
    if data.get("schema") == FORMAT:
        raise ValueError(f"{folder / OLD_FILES[kind]} is already of schema {FORMAT!r}")
    settings = data.get("settings")
    if not isinstance(settings, dict):
        raise ValueError(f"{folder / OLD_FILES[kind]} records no settings")
    return settings


def _old_problem(kind: str, row: dict[str, Any], raw: dict[str, Any]) -> str | None:
    """Why a row of the old format does not belong (None: it does): its old seal or, for
    the unsealed stability rows, the settings it records field by field."""
    if kind == "noise":
        digest = sha256_bytes(json.dumps(raw, sort_keys=True).encode())[:16]
        if row.get("schema") != 1 or row.get("settings_digest") != digest:
            return "not a row of the folder's noise sweep (schema or settings digest)"
        return None
    if "checksum" in row:
        if row["checksum"] != _old_sha({k: v for k, v in row.items() if k != "checksum"}):
            return "its old checksum does not match its contents"
        if row.get("settings_digest") != _old_sha(raw)[:16]:
            return "its old settings digest is not the folder's"
        return None
    if kind != "stability":
        return "an unsealed row"
    wrong = [n for n, v in raw.items() if n not in row or row[n] != v or isinstance(row[n], bool)]
    return f"its {', '.join(wrong)} are not the folder's" if wrong else None


def convert_folder(
    folder: str | os.PathLike[str], sweep: Sweep, *, made_from: Callable[[dict], dict] | None = None
) -> int:
    """Seal every row of the old-format ``folder`` of ``sweep``'s kind in the new format and
    rewrite its settings file; ``made_from(row)`` adds fields a new row records (the robust
    rows' stability row). Returns the number of rows converted."""
    folder = Path(folder)
    raw = _old_settings(sweep.kind, folder)
    settings = sweep.settings_from({k: v for k, v in raw.items()}, folder / OLD_FILES[sweep.kind])
    new_rows = {}
    for path in row_paths(folder):
        row = read_row(path)
        if row.get("schema") == FORMAT:
            why = sweep.row_problem(row, path.stem, settings)
            new_rows[path] = row
        else:
            why = _old_problem(sweep.kind, row, raw)
            body = {k: v for k, v in row.items() if k not in OLD_FIELDS}
            if why is None:
                body.update(made_from(body) if made_from is not None else {})
                new_rows[path] = sealed = sweep.seal(body, settings)
                why = sweep.row_problem(sealed, path.stem, settings)
        if why is not None:
            raise ValueError(f"{path}: {why}; nothing converted")
    for path, row in new_rows.items():
        text = json.dumps(row, indent=1, sort_keys=True) + "\n"
        atomic_write(path, lambda p, text=text: p.write_text(text))
    note = {"by": CONVERTER, "from": OLD_FILES[sweep.kind], "rows": len(new_rows)}
    sweep.write_settings(folder, settings, note)
    if OLD_FILES[sweep.kind] != SWEEP_FILE:
        (folder / OLD_FILES[sweep.kind]).unlink()
    return len(new_rows)


def robust_made_from(stability_dir: str | os.PathLike[str]) -> Callable[[dict], dict]:
    """``made_from`` of a robust folder evaluated on the (converted) stability sweep
    ``stability_dir``: the digest of the stability row each robust row re-scored, after a
    check that the row's run seed and copied means are that row's."""
    from pdgc_core.study.sweeps.robust import RobustSettings, robust_tasks, set_row_digest
    from pdgc_core.study.sweeps.stability import STUDY_SIGMAS

    tasks = {t.key: t.kwargs["set_row"] for t in robust_tasks(stability_dir, RobustSettings(), STUDY_SIGMAS)}

    def made_from(row: dict) -> dict:
        key = f"sigma{row['sigma_param']:.4f}_set{row['set']:03d}"
        set_row = tasks.get(key)
        copied = {k: row[f"set_{k}"] for k in ("CEsc", "PPO", "PPO+GP")}
        if (
            set_row is None
            or set_row["run_seed"] != row["run_seed"]
            or any(set_row[k] != v for k, v in copied.items())
        ):
            raise ValueError(f"robust row {key} was not made against {stability_dir}")
        return {"stability_row": set_row_digest(set_row)}

    return made_from
