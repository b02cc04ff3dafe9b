"""The one sweep: a folder of sealed JSON rows, one per task, made with one set of settings.

A :class:`Sweep` is parameterised by its kind (``stability``, ``noise``, ``robust``), its
settings dataclass (frozen, validated in ``__post_init__``), its task function, the row
fields that name a task (``identity``) and the key made of them, and the results a summary
reads. It owns everything the three sweeps share:

* the settings file ``_sweep.json`` (its kind, its schema and the settings), written before
  the first task and checked on every resume: a folder of another kind, of other settings,
  or with a damaged settings file is refused with one line naming it;
* sealing: every row records the sweep's kind, the schema, its key, the settings it was made
  with and a checksum of the whole row, so that an edited, foreign or cut-short row shows;
* the field-by-field check of a row (:meth:`Sweep.row_problem`), with the difference shown
  when its settings are not the sweep's; a sweep whose tasks depend on part of the settings
  only (``depends``) checks a row against that part, so that a folder's settings may be
  changed on purpose (``update=True``): the rows a change touches are redone, the others kept;
* settings fields added after a folder was written (``metadata["added"]``) read there as
  the behaviour from before they existed: ``metadata["before"]`` where the default has
  changed since, else their default;
* the task list (:meth:`Sweep.tasks`: checked for repeated keys and for memory before it is
  built), the run and its resume through :func:`pdgc_core.utils.runner.run_tasks` (a sealed
  valid row is skipped, any other is redone and named), and loading (:meth:`Sweep.load`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from pdgc_core.core.artifacts import OLD_SWEEP_FILES, SWEEP_FILE, read_json, sweep_kind
from pdgc_core.core.memory import check_fits
from pdgc_core.utils.files import atomic_write, sha256_bytes
from pdgc_core.utils.runner import Runner, RunReport, Task, read_row, row_paths

__all__ = [
    "FORMAT",
    "SEAL_FIELDS",
    "SWEEP_FILE",
    "Sweep",
    "SweepMismatch",
    "SweepRows",
    "refuse_repeats",
    "sha",
]

FORMAT = "pdgc-sweep-1"  # the schema of the settings file and of every sealed row
SEAL_FIELDS = ("kind", "schema", "key", "settings", "checksum")  # what sealing adds to a row
TASK_BYTES = 4096  # a generous upper bound of one task in memory (its key and JSON arguments)


def sha(data: Any) -> str:
    """The SHA-256 of ``data``'s canonical JSON (sorted keys, no spaces)."""
    return sha256_bytes(json.dumps(data, sort_keys=True, separators=(",", ":")).encode())


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


class SweepMismatch(ValueError):
    """The folder holds another sweep: another kind, other settings, or a damaged settings file."""


@dataclass(frozen=True)
class SweepRows:
    """A sweep folder's rows: those that belong (``table``, sorted, without the seal's fields)
    and those left out (file name -> why)."""

    settings: Any
    table: pd.DataFrame
    left_out: dict[str, str]


RowCheck = Callable[[dict[str, Any], Any], str | None]


@dataclass(frozen=True)
class Sweep:
    """One kind of sweep (see the module's docstring)."""

    kind: str
    settings: type  # a frozen dataclass: the settings every row of a folder shares
    task_fn: str  # "module:function" called with a task's JSON arguments
    identity: tuple[str, ...]  # the row fields that name its task, in key order
    key: Callable[..., str]  # key(**identity) -> the row's file name (without .json)
    results: tuple[str, ...]  # fields a summary reads: each a finite number in every row
    order: tuple[str, ...]  # the columns the table is sorted by
    check: RowCheck | None = None  # a sweep's own check of a sealed row against the settings
    key_column: bool = False  # the table keeps each row's key (the robust rows are joined on it)
    # depends(row or task fields) -> the settings fields that task depends on (None: all of them)
    depends: Callable[[Mapping[str, Any]], Sequence[str]] | None = None

    # --- settings ---------------------------------------------------------------------------
    def settings_dict(self, settings: Any) -> dict[str, Any]:
        """The JSON form of ``settings`` (tuples become lists). A field added later, at the
        value folders had before it existed, is left out: their settings stay as written."""
        data = json.loads(json.dumps(dataclasses.asdict(settings)))
        defaults = self._added_defaults()
        return {k: v for k, v in data.items() if k not in defaults or v != defaults[k]}

    def settings_from(self, data: Any, where: object) -> Any:
        """Settings read from ``where``: every field there, nothing else, each valid."""
        if not isinstance(data, dict):
            raise ValueError(f"{where}: the settings should be a JSON object, not {type(data).__name__}")
        names = [f.name for f in dataclasses.fields(self.settings)]
        added = {f.name for f in dataclasses.fields(self.settings) if f.metadata.get("added")}
        unknown = sorted(set(data) - set(names))
        missing = [n for n in names if n not in data and n not in added]
        if unknown:
            raise ValueError(f"{where}: unknown {self.kind} settings {', '.join(unknown)}")
        if missing:
            raise ValueError(f"{where}: the settings lack {', '.join(missing)}")
        values = {
            k: tuple(v) if isinstance(v, list) else v for k, v in {**self._added_defaults(), **data}.items()
        }
        try:
            return self.settings(**values)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{where}: {err}") from None

    def relevant(self, settings: Mapping[str, Any], fields: Mapping[str, Any]) -> dict[str, Any]:
        """The part of ``settings`` (a JSON form, older ones completed with the added fields'
        defaults) that the task of ``fields`` depends on."""
        full = {**self._added_defaults(), **settings}
        named = all(n in fields for n in self.identity)
        names = self.depends(fields) if self.depends is not None and named else list(full)
        return {name: full.get(name) for name in names}

    def _added_defaults(self) -> dict[str, Any]:
        """Each added field's value in folders made before it existed."""
        return {
            f.name: json.loads(json.dumps(f.metadata.get("before", f.default)))
            for f in dataclasses.fields(self.settings)
            if f.metadata.get("added")
        }

    def diff(self, there: Mapping[str, Any], here: Any) -> str:
        """The settings that differ, ``name X there, Y here``."""
        mine = here if isinstance(here, Mapping) else self.settings_dict(here)
        names = sorted(set(there) | set(mine))
        return ", ".join(
            f"{n} {there.get(n)!r} there, {mine.get(n)!r} here" for n in names if there.get(n) != mine.get(n)
        )

    def read_settings(self, folder: str | os.PathLike[str]) -> Any:
        """The settings of a sweep folder of this kind; one line naming the file when it is
        missing, damaged or of another kind."""
        folder = Path(folder)
        path = folder / SWEEP_FILE
        self.refuse_other_kind(folder)
        if not path.is_file():
            raise SweepMismatch(f"{folder} is not a {self.kind} sweep folder: it has no {SWEEP_FILE}")
        try:
            data = read_json(path)
        except ValueError as err:
            raise SweepMismatch(f"{err} (the {self.kind} sweep's settings file is damaged)") from None
        if data.get("schema") != FORMAT:
            raise SweepMismatch(f"{path} is a settings file of schema {data.get('schema')!r}, not {FORMAT!r}")
        try:
            return self.settings_from(data.get("settings"), path)
        except ValueError as err:
            raise SweepMismatch(str(err)) from None

    def refuse_other_kind(self, folder: Path) -> None:
        """One line when ``folder`` holds a sweep of another kind (or of the older format)."""
        there = sweep_kind(folder)
        old = [n for n in OLD_SWEEP_FILES if (folder / n).is_file()]
        if old:
            raise SweepMismatch(
                f"{folder} holds a {OLD_SWEEP_FILES[old[0]]} sweep of the older format ({old[0]}); "
                "convert it (pdgc_core.study.sweeps.convert) or choose another folder"
            )
        if there is not None and there not in (self.kind, "sweep"):  # "sweep": damaged, named below
            raise SweepMismatch(
                f"{folder / SWEEP_FILE} names a {there} sweep, not a {self.kind} sweep: choose another folder"
            )

    def open(
        self,
        folder: str | os.PathLike[str],
        settings: Any,
        note: Mapping[str, Any] | None = None,
        update: bool = False,
    ) -> Path:
        """Make ``folder`` this sweep's (its settings file written) or check that it is: a
        folder of another kind or other settings, or with rows but no settings file, is refused.
        ``update=True`` (a sweep with ``depends`` only) takes ``settings`` as the folder's new
        settings instead: its rows are then checked against the part they depend on."""
        folder = Path(folder)
        if (folder / SWEEP_FILE).is_file() or any((folder / n).is_file() for n in OLD_SWEEP_FILES):
            there = self.read_settings(folder)
            if there != settings and not (update and self.depends is not None):
                how = " or update them (--update-settings)" if self.depends is not None else ""
                raise SweepMismatch(
                    f"{folder} holds a {self.kind} sweep with other settings "
                    f"({self.diff(self.settings_dict(there), settings)}); choose another folder{how}"
                )
            if there != settings:  # an update: the conversion record of older rows stays
                converted = read_json(folder / SWEEP_FILE).get("converted")
                self.write_settings(folder, settings, converted, replaced=self.settings_dict(there))
            return folder
        stray = row_paths(folder) if folder.is_dir() else []
        if stray:
            raise SweepMismatch(
                f"{folder} holds {len(stray)} JSON file(s) (e.g. {stray[0].name}) but no {SWEEP_FILE}: "
                "not a sweep folder of pdgc; choose another folder"
            )
        self.write_settings(folder, settings, note)
        return folder

    def write_settings(
        self,
        folder: Path,
        settings: Any,
        note: Mapping[str, Any] | None = None,
        replaced: Mapping[str, Any] | None = None,
    ) -> None:
        """The settings file; ``note``: how older rows were converted; ``replaced``: the
        settings these replace (an update)."""
        data: dict[str, Any] = {"kind": self.kind, "schema": FORMAT, "settings": self.settings_dict(settings)}
        if note:
            data["converted"] = dict(note)
        if replaced:
            data["replaced"] = dict(replaced)
        text = json.dumps(data, indent=2)
        atomic_write(folder / SWEEP_FILE, lambda p: p.write_text(text + "\n"))

    # --- rows -------------------------------------------------------------------------------
    def key_of(self, row: Mapping[str, Any]) -> str:
        return self.key(**{name: row[name] for name in self.identity})

    def seal(self, row: Mapping[str, Any], settings: Any) -> dict[str, Any]:
        """``row`` with what proves it a row of this sweep: kind, schema, key, settings and a
        checksum of everything else in it."""
        body = {k: v for k, v in row.items() if k not in SEAL_FIELDS}
        body.update(
            kind=self.kind, schema=FORMAT, key=self.key_of(body), settings=self.settings_dict(settings)
        )
        return {**body, "checksum": sha(body)}

    def row_problem(self, row: Any, key: str, settings: Any) -> str | None:
        """Why ``row``, read from ``<key>.json``, is not a row of this sweep with ``settings``
        (None: it is)."""
        if not isinstance(row, dict):
            return f"not a JSON object but {type(row).__name__}"
        if row.get("kind") != self.kind:
            return f"a row of kind {row.get('kind')!r}, not of a {self.kind} sweep"
        if row.get("schema") != FORMAT:
            return f"schema {row.get('schema')!r}, not {FORMAT!r}"
        if row.get("checksum") != sha({k: v for k, v in row.items() if k != "checksum"}):
            return "its checksum does not match its contents (edited after it was written)"
        if row.get("key") != key:
            return f"it holds the row of {row.get('key')!r}"
        missing = [n for n in self.identity if n not in row]
        there = row.get("settings")
        mine = self.settings_dict(settings)
        if not isinstance(there, dict) or self.relevant(there, row) != self.relevant(mine, row):
            there = there if isinstance(there, dict) else {}
            why = self.diff(self.relevant(there, row), self.relevant(mine, row))
            return f"made with other settings ({why})"
        if missing or self.key_of(row) != key:
            return f"its fields {', '.join(self.identity)} do not give its key {key!r}"
        bad = [name for name in self.results if not _number(row.get(name))]
        if bad:
            return f"no finite {', '.join(bad)}"
        return self.check(row, settings) if self.check is not None else None

    def _reject(self, settings: Any, task_check: Callable[[Task, dict], str | None] | None) -> Callable:
        def reject(task: Task, row: dict) -> str | None:
            why = self.row_problem(row, task.key, settings)
            if why is None:
                wrong = [n for n in self.identity if row[n] != task.kwargs[n]]
                why = f"its {', '.join(wrong)} differ from the task's" if wrong else None
            if why is None and task_check is not None:
                why = task_check(task, row)
            return why

        return reject

    # --- tasks, run, load -------------------------------------------------------------------
    def tasks(self, count: int, items: Callable[[], Iterable[dict[str, Any]]], what: str) -> list[Task]:
        """One task per item (its identity fields and any further arguments), in the order
        given; ``count`` items are checked against memory before the list is built, and a
        repeated key is refused naming ``what`` (e.g. ``--levels``)."""
        check_fits(count * TASK_BYTES, f"a {self.kind} sweep of {count:,} tasks")
        tasks, seen = [], {}
        for kwargs in items():
            key = self.key_of(kwargs)
            if key in seen:
                raise ValueError(
                    f"{what} give the task {key} twice ({_ident(seen[key], self.identity)} and "
                    f"{_ident(kwargs, self.identity)}); give each once"
                )
            seen[key] = kwargs
            tasks.append(Task(key, self.task_fn, dict(kwargs)))
        return tasks

    def run(
        self,
        folder: str | os.PathLike[str],
        settings: Any,
        tasks: Sequence[Task],
        runner: Runner | None = None,
        task_check: Callable[[Task, dict], str | None] | None = None,
        update: bool = False,
    ) -> RunReport:
        """Run every task of ``tasks`` whose sealed row is not yet in ``folder`` (made this
        sweep's first); a row there that does not belong is redone, and the report says why.
        ``update``: see :meth:`open`."""
        runner = runner or Runner()
        runner.check()  # before the folder or its settings file exist
        self.open(folder, settings, update=update)
        return runner.run(tasks, folder, reject=self._reject(settings, task_check))

    def load(self, folder: str | os.PathLike[str]) -> SweepRows:
        """Every row of a sweep folder, checked against its settings file; one line when none belongs."""
        settings = self.read_settings(folder)
        rows, left_out = [], {}
        for path in row_paths(folder):
            try:
                row = read_row(path)
            except ValueError as err:
                left_out[path.name] = str(err)
                continue
            why = self.row_problem(row, path.stem, settings)
            if why is None:
                dropped = [f for f in SEAL_FIELDS if not (f == "key" and self.key_column)]
                rows.append({k: v for k, v in row.items() if k not in dropped})
            else:
                left_out[path.name] = why
        if not rows:
            said = f": {said_briefly(left_out)}" if left_out else ""
            raise ValueError(f"no {self.kind} rows in {folder} belong to its sweep{said}")
        table = pd.DataFrame(rows).sort_values(list(self.order)).reset_index(drop=True)
        return SweepRows(settings, table, left_out)

    def load_table(self, folder: str | os.PathLike[str]) -> pd.DataFrame:
        """The rows that belong, sorted; a warning names those left out."""
        rows = self.load(folder)
        if rows.left_out:
            said = said_briefly(rows.left_out)
            warnings.warn(
                f"{len(rows.left_out)} row(s) of {folder} left out, not of its sweep: {said}", stacklevel=2
            )
        return rows.table


def refuse_repeats(items: Sequence[Any], option: str, name: Callable[[Any], Any] = str) -> None:
    """One line naming ``option`` when two of its ``items`` name the same thing (``name``)."""
    seen: dict[Any, Any] = {}
    for item in items:
        key = name(item)
        if key in seen:
            both = f"{seen[key]!r} and {item!r} (both {key})" if seen[key] != item else f"{item!r}"
            raise ValueError(f"{option} repeat {both}; give each once")
        seen[key] = item


def _ident(kwargs: Mapping[str, Any], names: Sequence[str]) -> str:
    return " ".join(f"{n}={kwargs[n]!r}" for n in names)


def said_briefly(left_out: Mapping[str, str], most: int = 3) -> str:
    """The first ``most`` rows left out and why, in one line."""
    items = [f"{name} ({why})" for name, why in list(left_out.items())[:most]]
    more = f" and {len(left_out) - most} more" if len(left_out) > most else ""
    return "; ".join(items) + more
