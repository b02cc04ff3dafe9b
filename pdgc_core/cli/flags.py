"""``pdgc`` flags made from a settings dataclass: one flag per field, its type, metavar,
choices, help text, range and default taken from the field (its annotation and metadata), so
that each is said once, where the field is declared (:class:`~pdgc_core.rl.presets.Preset`,
:class:`~pdgc_core.rl.algos.settings.TrainSettings`, the sweeps' settings ...)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from dataclasses import MISSING
from typing import Any

from pdgc_core.utils.checks import positive_int

__all__ = ["add_field_flag", "add_settings_flags", "settings_from_args", "settings_given"]


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _number_or_none(text: str) -> float | None:
    return None if text.strip().lower() == "none" else _number(text)


def _sizes(text: str) -> tuple[int, ...]:
    return tuple(positive_int(v) for v in text.split(",") if v.strip())


# the type of a field (its annotation) -> how its flag reads the text, its metavar
_FLAG_TYPES = {
    "float": (_number, "X"),
    "float | None": (_number_or_none, "X|none"),
    "tuple[int, ...]": (_sizes, "N,N"),
}


def _int_type(f: Any, flag: str) -> Any:
    """An integer flag's type: at least the field's ``low`` (or its range's), else 1."""
    from pdgc_core.utils.checks import int_at_least

    low = f.metadata.get("range", {}).get("low")
    low = f.metadata.get("low", 1 if low is None else int(low))

    def kind(text: str) -> int:
        return int_at_least(text, low, flag)

    return kind


def add_field_flag(
    group: Any, f: Any, flag: str, default: Any = None, show_default: bool = True, required: bool = False
) -> None:
    """The flag of dataclass field ``f``: its type, metavar and choices from the field's
    annotation and metadata (``help``, ``range``, ``low``, ``choices``, ``metavar``), its help
    text with its range and (``show_default``) its default; ``default``: its value when not
    given (None, or ``argparse.SUPPRESS`` to leave it out)."""
    from pdgc_core.rl.presets import _range_text

    md, kind = f.metadata, str(f.type)
    notes = [_range_text(md["range"])] if md.get("range", {}).get("low") is not None else []
    if show_default and all(f.default is not v for v in (None, False, MISSING)):
        notes.append(f"default {f.default}")
    text = md["help"] + (f" ({'; '.join(notes)})" if notes else "")
    how: dict[str, Any] = {"dest": f.name, "default": default, "help": text, "required": required}
    if kind == "bool":
        group.add_argument(flag, action=argparse.BooleanOptionalAction, **how)
        return
    if "const" in md:  # a flag alone means const, or it takes one of its choices
        group.add_argument(
            flag, nargs="?", const=md["const"], choices=md.get("choices"), metavar=md.get("metavar"), **how
        )
        return
    if "choices" in md:
        group.add_argument(flag, choices=list(md["choices"]), **how)
        return
    reads, metavar = _FLAG_TYPES.get(kind, (str, "TEXT"))
    if kind.startswith("int"):
        reads, metavar = _int_type(f, flag), "N"
    group.add_argument(flag, type=reads, metavar=md.get("metavar", metavar), **how)


def _settings_flags(cls: type) -> list[tuple[Any, str]]:
    """``(field, flag)`` of each field of ``cls`` that has a flag (``metadata["help"]``)."""
    from dataclasses import fields

    out = []
    for f in fields(cls):
        flag = f.metadata.get("flag", "--" + f.name.replace("_", "-"))
        if "help" in f.metadata and flag is not None:
            out.append((f, flag))
    return out


def add_settings_flags(
    parser: argparse.ArgumentParser, cls: type, title: str, place: Mapping[str, Any] | None = None
) -> None:
    """One flag per field of the settings dataclass ``cls`` that has a help text (its default
    said once, from the dataclass; a field without one: a required flag); each is None unless
    given, so that a caller sees which. ``place``: field name -> the group its flag goes in
    (e.g. a mutually exclusive one), instead of the group ``title``."""
    group = parser.add_argument_group(title)
    for f, flag in _settings_flags(cls):
        where = (place or {}).get(f.name, group)
        add_field_flag(where, f, flag, required=f.default is MISSING and f.default_factory is MISSING)


def settings_given(args: argparse.Namespace, cls: type) -> list[str]:
    """The flags of ``cls``' fields given on this command line."""
    return [flag for f, flag in _settings_flags(cls) if getattr(args, f.name, None) is not None]


def settings_from_args(args: argparse.Namespace, cls: type, **fixed: Any) -> Any:
    """``cls`` from its flags (a flag not given: the field's default) and ``fixed``."""
    values = {
        f.name: getattr(args, f.name) for f, _ in _settings_flags(cls) if getattr(args, f.name) is not None
    }
    return cls(**{**values, **fixed})
