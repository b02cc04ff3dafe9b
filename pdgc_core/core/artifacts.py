"""Saved folders that are all-or-nothing, bound by a manifest of checksums.

A saved artifact (a PPO policy, a GP, a training checkpoint, an optimal policy) is a
folder of a few files plus ``manifest.json``: the SHA-256 and size of every file.

:func:`write_folder` never lets a reader see a mixture of two saves:

* a new folder is built under a temporary name beside ``dest`` and renamed into place;
* an existing folder (e.g. a training run that holds other files too) is updated through
  a journal: every new file is first written as ``.NAME.new``, then the new manifest
  replaces the old one in one rename (the commit), then the staged files are renamed
  over the old ones. Before the commit the old manifest still matches the old files;
  after it, each listed file is either already in place or still staged, and
  :func:`read_manifest` picks whichever copy matches its checksum.

:func:`read_manifest` returns the verified path of each file, or refuses with a message
naming the file that is missing or changed. Folders without a manifest (written before
manifests existed) are read as they are, with a schema check by the loader.
:func:`require` is that schema check for the JSON parts; :func:`read_metadata` and
:func:`spec_from_metadata` read a saved policy's JSON and its model (no torch needed).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable, Collection, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pdgc_core.core.models import ModelSpec, spec_from_dict
from pdgc_core.utils.files import apply_umask, sha256_file

__all__ = [
    "MANIFEST",
    "MANIFEST_FORMAT",
    "OLD_SWEEP_FILES",
    "SWEEP_FILE",
    "Content",
    "describe_kind",
    "format_kind",
    "read_json",
    "read_manifest",
    "read_metadata",
    "refuse_file_inside",
    "refuse_other_kind",
    "require",
    "saved_files",
    "saved_kind",
    "spec_from_metadata",
    "sweep_kind",
    "write_folder",
]

MANIFEST = "manifest.json"
# kinds of JSON record that describe a folder's outputs without making it a saved artifact
# (the figures folder's provenance.json)
RECORDS = frozenset({"pdgc-provenance"})
MANIFEST_FORMAT = "pdgc-manifest-1"
STAGED = ".{}.new"  # a file written but not yet committed
UNLABELLED = "folder of "  # the kind of a saved folder whose JSON records no format (a checkpoint)

# bytes, text, or a function that writes the file at the path it is given
Content = bytes | str | Callable[[Path], object]


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_file(path: Path, content: Content) -> None:
    """Write one file (bytes, text or a writer function) and flush it to disk."""
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, str):
        path.write_text(content)
    else:
        content(path)
        if not path.is_file():
            raise OSError(f"the writer of {path.name} wrote no file")
    _fsync(path)


def _check_names(names: Iterable[str]) -> None:
    for name in names:
        if not name or name != Path(name).name or name.startswith(".") or name == MANIFEST:
            raise ValueError(f"artifact file names must be plain names, not {name!r}")


def _manifest_text(folder: Path, names: Iterable[str], sources: Mapping[str, Path]) -> str:
    files = {}
    for name in names:
        path = sources[name]
        files[name] = {"sha256": sha256_file(path), "bytes": path.stat().st_size}
    return json.dumps({"format": MANIFEST_FORMAT, "files": files}, indent=2)


def write_folder(dest: str | os.PathLike[str], files: Mapping[str, Content]) -> Path:
    """Save ``files`` (``{name: bytes | text | writer(path)}``) as the artifact in ``dest``.

    The folder ends up holding either its previous artifact or this one, never a mixture,
    whenever the writing stops (see the module docstring). Files in ``dest`` that neither
    artifact lists are left alone; files of the previous artifact that this one does not
    list are removed after the commit.
    """
    dest = Path(dest)
    _check_names(files)
    if dest.exists() and not dest.is_dir():
        raise FileExistsError(f"{dest} exists and is not a folder")
    if not dest.exists():
        return _write_new(dest, files)
    refuse_other_kind(dest, _kind_of(files, lambda name: _content_text(files[name])))
    _settle(dest)
    old = _listed(dest)
    try:
        for name, content in files.items():
            _write_file(dest / STAGED.format(name), content)
        staged = {name: dest / STAGED.format(name) for name in files}
        tmp = dest / f".{MANIFEST}.new"
        tmp.write_text(_manifest_text(dest, files, staged))
        _fsync(tmp)
        os.replace(tmp, dest / MANIFEST)  # the commit
    except BaseException:
        for name in files:
            (dest / STAGED.format(name)).unlink(missing_ok=True)
        (dest / f".{MANIFEST}.new").unlink(missing_ok=True)
        raise
    _settle(dest)
    for name in old - set(files):
        (dest / name).unlink(missing_ok=True)
    _fsync(dest)
    return dest


def _write_new(dest: Path, files: Mapping[str, Content]) -> Path:
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=".tmp"))
    try:
        apply_umask(tmp, folder=True)
        for name, content in files.items():
            _write_file(tmp / name, content)
        (tmp / MANIFEST).write_text(_manifest_text(tmp, files, {n: tmp / n for n in files}))
        _fsync(tmp / MANIFEST)
        _fsync(tmp)
        os.rename(tmp, dest)  # fails if another writer made dest meanwhile
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _fsync(dest.parent)
    return dest


def saved_files(folder: str | os.PathLike[str]) -> set[str]:
    """The files a folder's manifest lists, with the manifest itself (empty without one)."""
    listed = _listed(Path(folder))
    return listed | {MANIFEST} if listed else set()


def _listed(folder: Path) -> set[str]:
    try:
        return set(_manifest(folder)["files"])
    except (FileNotFoundError, ValueError):
        return set()


def _settle(folder: Path) -> None:
    """Finish the renames of a committed save that stopped before they were done."""
    try:
        listed = _manifest(folder)["files"]
    except (FileNotFoundError, ValueError):
        return
    for name, entry in listed.items():
        staged = folder / STAGED.format(name)
        if staged.is_file() and _matches(staged, entry):
            os.replace(staged, folder / name)


def _manifest(folder: Path) -> dict[str, Any]:
    path = folder / MANIFEST
    data = read_json(path)
    require(data, {"format": str, "files": dict}, path)
    if data["format"] != MANIFEST_FORMAT:
        raise ValueError(f"{path} is not a {MANIFEST_FORMAT} file (format {data['format']!r})")
    for name, entry in data["files"].items():
        require(entry, {"sha256": str, "bytes": int}, f"{path} (entry {name!r})")
    return data


def _matches(path: Path, entry: Mapping[str, Any]) -> bool:
    return path.stat().st_size == entry["bytes"] and sha256_file(path) == entry["sha256"]


def read_manifest(
    folder: str | os.PathLike[str], required: Collection[str], optional: Collection[str] = ()
) -> dict[str, Path]:
    """Verified paths of the ``required`` (and present ``optional``) files of an artifact.

    With a manifest, each file asked for must be listed and match its checksum (a committed
    but unfinished save is read from its staged copies). Without a manifest (a folder from
    before manifests) the files are returned as found.
    """
    folder = Path(folder)
    if not folder.is_dir():
        hint = _leftover_hint(folder)
        raise FileNotFoundError(f"no saved folder {folder}" + hint)
    if not (folder / MANIFEST).is_file():
        found = {n: folder / n for n in (*required, *optional) if (folder / n).is_file()}
        missing = [n for n in required if n not in found]
        if missing:
            raise FileNotFoundError(f"{folder} is incomplete: {', '.join(missing)} missing")
        return found
    listed = _manifest(folder)["files"]
    missing = [n for n in required if n not in listed]
    if missing:
        raise ValueError(f"{folder / MANIFEST} does not list {', '.join(missing)}: not the artifact expected")
    out = {}
    for name in (*required, *(n for n in optional if n in listed)):
        entry = listed[name]
        path, staged = folder / name, folder / STAGED.format(name)
        if path.is_file() and _matches(path, entry):
            out[name] = path
        elif staged.is_file() and _matches(staged, entry):
            out[name] = staged
        elif not path.is_file():
            raise FileNotFoundError(f"{path} is missing (listed in {folder / MANIFEST})")
        else:
            raise ValueError(
                f"{path} was changed or damaged after saving (its checksum differs from "
                f"{MANIFEST}); save it again, or delete {MANIFEST} to load it unchecked"
            )
    return out


# -- the kind of a saved folder: the ``format`` its metadata JSON records ------------------------
def _format_of(text: str | bytes | None) -> str | None:
    try:
        data = json.loads(text) if text is not None else None
    except (ValueError, UnicodeDecodeError):
        return None
    fmt = data.get("format") if isinstance(data, dict) else None
    return fmt if isinstance(fmt, str) else None


def _kind_of(names: Iterable[str], text: Callable[[str], str | bytes | None]) -> str:
    """A saved folder's kind: the ``format`` of its metadata JSON less its version
    (``pdgc-gp-1`` and ``pdgc-gp-2`` are one kind); without one, its file names."""
    names = sorted(names)
    for name in names:
        fmt = _format_of(text(name)) if name.endswith(".json") else None
        if fmt:
            return format_kind(fmt)
    return UNLABELLED + ", ".join(names)


def format_kind(fmt: str) -> str:
    """The kind a saved format belongs to: the format less its version (``pdgc-gp-2`` -> ``pdgc-gp``)."""
    return fmt.rstrip("0123456789").rstrip("-")


def _content_text(content: Content) -> str | bytes | None:
    return content if isinstance(content, (str, bytes)) else None


def _file_text(path: Path) -> bytes | None:
    try:
        return path.read_bytes() if path.stat().st_size < 1 << 20 else None
    except OSError:
        return None


def saved_kind(folder: str | os.PathLike[str]) -> str | None:
    """The kind of artifact saved in ``folder`` (e.g. ``pdgc-ppo``, ``pdgc-optimal``), or
    None when it holds none (or is no folder). Without a manifest (folders from before
    manifests) the first ``pdgc-*`` format among its JSON files names the kind."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    if (folder / MANIFEST).is_file():
        try:
            listed = _manifest(folder)["files"]
        except ValueError:  # not an artifact's manifest (e.g. the figures' provenance)
            return None
        return _kind_of(
            listed, lambda name: _file_text(folder / name) or _file_text(folder / STAGED.format(name))
        )
    for path in sorted(folder.glob("*.json")):
        fmt = _format_of(_file_text(path)) if not path.name.startswith("_") else None
        if fmt and fmt.startswith("pdgc-") and format_kind(fmt) not in RECORDS:
            return format_kind(fmt)
    return None


def refuse_other_kind(folder: str | os.PathLike[str], kind: str, option: str | None = None) -> None:
    """Refuse to save an artifact of ``kind`` into ``folder`` when it already holds a saved
    artifact of another kind: saving would delete that one's files."""
    there = saved_kind(folder)
    both_unlabelled = there is not None and there.startswith(UNLABELLED) and kind.startswith(UNLABELLED)
    if there is not None and there != kind and not both_unlabelled:
        where = f"{option} {folder}" if option else str(folder)
        raise ValueError(
            f"{where} holds {describe_kind(there)}; writing a {kind} there would destroy it: "
            "choose another folder"
        )


SWEEP_FILE = "_sweep.json"  # a sweep folder's settings file; it names the sweep's kind
OLD_SWEEP_FILES = {"_noise_sweep.json": "noise", "_robust.json": "robust"}  # before they named it


def sweep_kind(folder: str | os.PathLike[str]) -> str | None:
    """The kind of sweep whose rows ``folder`` holds (``stability``, ``noise``, ``robust``, as
    its settings file names it; ``sweep`` when that file says none), or None: no sweep folder."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    if (folder / SWEEP_FILE).is_file():
        try:
            kind = json.loads((folder / SWEEP_FILE).read_text()).get("kind")
        except (OSError, ValueError, AttributeError):
            kind = None
        if kind is None and b"stability:run_set" in (_file_text(folder / SWEEP_FILE) or b""):
            kind = "stability"  # the settings file of a stability sweep before kinds were named
        return kind if isinstance(kind, str) and kind else "sweep"
    for name, kind in OLD_SWEEP_FILES.items():
        if (folder / name).is_file():
            return kind
    return None


def refuse_file_inside(path: str | os.PathLike[str], option: str = "--out") -> None:
    """The one rule for output files: none lies inside a saved folder (a training run, an
    agent, a policy) or a sweep folder, whether the manifest lists it or not: writing there
    would replace a file that the folder's reader trusts (or slip in one it does not know)."""
    for folder in Path(path).resolve().parents:
        if not folder.is_dir():
            continue
        kind = saved_kind(folder)
        sweep = sweep_kind(folder) if kind is None else None
        if kind is not None or sweep is not None:
            what = describe_kind(kind) if kind is not None else f"a {sweep} sweep's folder"
            where = "is a file of" if folder == Path(path).resolve().parent else "lies inside"
            raise ValueError(f"{option} {path} {where} {what} ({folder}); write it somewhere else")


def describe_kind(kind: str) -> str:
    """A saved folder's kind in words: ``a saved pdgc-ppo folder``, ``a saved folder of state.json``."""
    return f"a saved {kind}" if kind.startswith(UNLABELLED) else f"a saved {kind} folder"


def _leftover_hint(folder: Path) -> str:
    parent = folder.parent
    if not parent.is_dir():
        return ""
    leftovers = sorted(parent.glob(f".{folder.name}.*.tmp"))
    return f" (an unfinished save left {leftovers[-1]})" if leftovers else ""


def read_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A JSON object from ``path``; a clear error for a missing, broken or non-object file."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path} is missing") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path} is not valid JSON: {err}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} should hold a JSON object, not {type(data).__name__}")
    return data


_TYPE_WORDS = {str: "text", int: "an integer", float: "a number", bool: "true or false", dict: "an object"}
_TYPE_WORDS.update({list: "a list", type(None): "null"})


def require(data: Mapping[str, Any], fields: Mapping[str, type | tuple[type, ...]], where: object) -> None:
    """Refuse ``data`` (read from ``where``) unless each of ``fields`` is there with its type.

    Types are JSON's: ``int`` accepts no ``bool``, ``float`` also accepts integers.
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a JSON object, got {type(data).__name__}")
    for key, kinds in fields.items():
        if key not in data:
            raise ValueError(f"{where}: field {key!r} is missing")
        kinds = kinds if isinstance(kinds, tuple) else (kinds,)
        value = data[key]
        ok = any(_is(value, k) for k in kinds)
        if not ok:
            wanted = " or ".join(_TYPE_WORDS.get(k, k.__name__) for k in kinds)
            raise ValueError(f"{where}: field {key!r} should be {wanted}, got {value!r:.60}")


def _is(value: Any, kind: type) -> bool:
    if kind is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, kind)


def read_metadata(
    folder: str | os.PathLike[str],
    kind: str | tuple[str, ...],
    name: str,
    path: Path | None = None,
) -> dict[str, Any]:
    """Read and check a policy's JSON metadata; clear errors for missing or foreign files."""
    path = path or Path(folder) / name
    if not path.is_file():
        raise FileNotFoundError(f"no saved policy in {folder}: {name} is missing")
    meta = read_json(path)
    kinds = (kind,) if isinstance(kind, str) else kind
    if meta.get("format") not in kinds:
        raise ValueError(f"{path} is not a {' or '.join(kinds)} policy file (format {meta.get('format')!r})")
    return meta


def spec_from_metadata(meta: Mapping[str, Any], path: object, spec: ModelSpec | None = None) -> ModelSpec:
    """The model a saved policy was made for, from its ``model_spec`` (or ``model``) field.

    A caller that already holds the model passes it as ``spec``: the file must describe that
    model, and no name is looked up again; without it the recorded name is resolved here."""
    if "model_spec" in meta:
        require(meta, {"model_spec": dict}, path)
        require(meta["model_spec"], {"model": str}, f"{path} (model_spec)")
        model = dict(meta["model_spec"])
    else:
        require(meta, {"model": str}, path)
        model = {"model": meta["model"]}
    if spec is not None:
        if not spec.describes(model):
            raise ValueError(f"{path} holds a policy for {model}, not for {spec.name} ({spec.to_dict()})")
        return spec
    try:
        return spec_from_dict(model)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: model_spec does not describe a model: {err}") from None


def jsonable(value: Any) -> Any:
    """``json.dumps(default=...)`` hook for numpy scalars and arrays in saved metadata."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"cannot write {type(value).__name__} to JSON")
