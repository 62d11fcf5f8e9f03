"""Stored and cached results of the long sections of ``gluedose reproduce``.

A section's result is valid for the code that produced it. Its *code hash* is a SHA-256 over
the sources of every gluedose module the section's study imports (the static import closure
of :attr:`Section.modules <gluedose.experiments.reproduce_sections.Section>` and of
:mod:`~gluedose.experiments.reproduce_sections`; a module that loads its package dynamically
with ``pkgutil``, such as the controller kinds, brings in every module of its package) and
of the built-in scenario files. Each result carries the per-file hashes, so a stale result
names the files that changed since.

Two places hold results:

* the **stored** file committed in the repository (``experiments/stored/reproduce.json``),
  written by ``gluedose reproduce --store-from DIR`` from a ``--full`` run: shown by default,
  marked with its date and commit, and marked *stale* when the code hash differs;
* a **cache** folder (``$XDG_CACHE_HOME/gluedose/reproduce`` by default), one file per
  section and code hash, written by every run that computes a section.
"""

from __future__ import annotations

import ast
import datetime
import hashlib
import json
import os
import platform
import subprocess
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gluedose.errors import ConfigError

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
STORED_PATH = PACKAGE_ROOT / "experiments" / "stored" / "reproduce.json"
SECTIONS_FILE = "sections.json"
"""The file a run writes beside metrics.json: every long section with its provenance."""
FORMAT = 1


def _module_file(name: str) -> Path | None:
    """The source of gluedose module ``name`` (None: not a module of the package)."""
    parts = name.split(".")
    if parts[0] != "gluedose":
        return None
    base = PACKAGE_ROOT.joinpath(*parts[1:])
    for path in (base / "__init__.py", base.with_name(base.name + ".py")):
        if path.is_file():
            return path
    return None


def _imports(name: str, path: Path) -> set[str]:
    """The gluedose modules ``name`` (at ``path``) imports anywhere in its body."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Name) and node.id == "pkgutil":
            found.update(_package_modules(package))
    out = set()
    for mod in found:
        parts = mod.split(".")
        for i in range(1, len(parts) + 1):
            prefix = ".".join(parts[:i])
            if prefix.startswith("gluedose") and _module_file(prefix) is not None:
                out.add(prefix)
    return out


def _package_modules(package: str) -> list[str]:
    path = _module_file(package)
    if path is None or path.name != "__init__.py":
        return []
    return [f"{package}.{p.stem}" for p in sorted(path.parent.glob("*.py"))
            if p.name != "__init__.py"]


def module_closure(modules: Iterable[str]) -> list[str]:
    """Every gluedose module reachable from ``modules`` by imports (sorted)."""
    seen: set[str] = set()
    todo = list(modules)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        path = _module_file(name)
        if path is None:
            raise ConfigError(f"reproduce: section module {name!r} is not a gluedose module")
        seen.add(name)
        todo.extend(_imports(name, path) - seen)
    return sorted(seen)


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def source_files(modules: Iterable[str], extra: Iterable[str] = ()) -> dict[str, str]:
    """``{path in the package: hash}`` of the closure of ``modules``, the modules ``extra``
    (their files only) and the built-in scenarios."""
    paths = [p for m in [*module_closure(modules), *extra] if (p := _module_file(m)) is not None]
    paths += sorted((PACKAGE_ROOT / "scenarios").glob("*.toml"))
    return {p.relative_to(PACKAGE_ROOT).as_posix(): _digest(p.read_bytes()) for p in paths}


def code_hash(files: Mapping[str, str]) -> str:
    """One hash over the per-file hashes."""
    return _digest("".join(f"{k}:{v}\n" for k, v in sorted(files.items())).encode())


@dataclass(frozen=True)
class Fingerprint:
    """The code a section's result depends on, as it is now."""

    files: dict[str, str]

    @property
    def hash(self) -> str:
        """The code hash of :attr:`files`."""
        return code_hash(self.files)

    def changed_since(self, meta: Mapping[str, Any]) -> list[str]:
        """Files added, removed or changed since the result described by ``meta``."""
        old: Mapping[str, str] = meta.get("files", {})
        return sorted(k for k in set(old) | set(self.files) if old.get(k) != self.files.get(k))


def fingerprint(section_modules: Iterable[str]) -> Fingerprint:
    """The fingerprint of a section's entry modules plus the section definitions (whose own
    imports are the studies of every section: only its file counts)."""
    return Fingerprint(source_files(section_modules, ["gluedose.experiments.reproduce_sections"]))


def git_commit() -> str | None:
    """Short commit of the checkout the package runs from (``+changes`` if the tree is dirty)."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short=10", "HEAD"], cwd=PACKAGE_ROOT,
                              capture_output=True, text=True, timeout=10, check=True)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--",
                                str(PACKAGE_ROOT)], cwd=PACKAGE_ROOT, capture_output=True,
                               text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+changes" if dirty.stdout.strip() else "")


def provenance(fp: Fingerprint, fast: bool, seconds: float) -> dict[str, Any]:
    """What a freshly computed result records about its making."""
    import numpy

    return {
        "code_hash": fp.hash,
        "files": fp.files,
        "fast": fast,
        "computed_at": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "commit": git_commit(),
        "seconds": round(seconds, 1),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "cpus": os.cpu_count(),
    }


def read_sections(path: Path) -> dict[str, Any]:
    """The sections of a stored or written sections file (ConfigError naming the file)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or not isinstance(
            doc.get("sections"), dict):
        raise ConfigError(f"{path}: not a gluedose reproduce sections file (format {FORMAT})")
    for key, entry in doc["sections"].items():
        if not isinstance(entry, dict) or not {"meta", "doc", "data"} <= set(entry):
            raise ConfigError(f"{path}: section {key!r} lacks meta, doc or data")
    sections: dict[str, Any] = doc["sections"]
    return sections


def write_sections(path: Path, sections: Mapping[str, Any]) -> None:
    """Write a sections file (indented: the stored one is read in review diffs)."""
    text = json.dumps({"format": FORMAT, "sections": sections}, indent=1, allow_nan=False)
    path.write_text(text + "\n", encoding="utf-8")


def load_stored(path: Path = STORED_PATH) -> dict[str, Any]:
    """The stored sections, or none when the package has no stored file."""
    return read_sections(path) if path.exists() else {}


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/gluedose/reproduce`` (``~/.cache/...``)."""
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "gluedose" / "reproduce"


def _cache_file(cache_dir: Path, key: str, fast: bool, hash_: str) -> Path:
    return cache_dir / f"{key}-{'fast' if fast else 'full'}-{hash_}.json"


def cache_get(cache_dir: Path | None, key: str, fast: bool, fp: Fingerprint) -> Any:
    """The cached entry of section ``key`` for the current code, or None."""
    if cache_dir is None:
        return None
    path = _cache_file(cache_dir, key, fast, fp.hash)
    try:
        entry = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    ok = isinstance(entry, dict) and entry.get("meta", {}).get("code_hash") == fp.hash
    return entry if ok else None


def cache_put(cache_dir: Path | None, key: str, entry: Mapping[str, Any]) -> None:
    """Keep a computed entry in the cache (a cache that cannot be written is skipped)."""
    if cache_dir is None:
        return
    meta = entry["meta"]
    path = _cache_file(cache_dir, key, bool(meta["fast"]), str(meta["code_hash"]))
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(entry, allow_nan=False), encoding="utf-8")
        tmp.replace(path)
    except OSError:
        pass


def store_from(out_dir: Path, stored: Path = STORED_PATH) -> list[str]:
    """Copy the sections of a ``--full`` run in ``out_dir`` to the stored file.

    Refused (ConfigError) when the run was a fast one or when the code changed since it ran:
    the stored file only ever holds results of the code beside it.

    Returns
    -------
    list of str
        The sections stored.
    """
    from gluedose.experiments.reproduce_sections import SECTIONS

    src = out_dir / SECTIONS_FILE
    sections = read_sections(src)
    missing = sorted(set(SECTIONS) - set(sections))
    if missing:
        raise ConfigError(f"{src}: sections {missing} missing (run reproduce --full)")
    for key, entry in sections.items():
        if entry["meta"].get("fast"):
            raise ConfigError(f"{src}: section {key!r} is from a --fast run; store --full runs")
        changed = fingerprint(SECTIONS[key].modules).changed_since(entry["meta"])
        if changed:
            raise ConfigError(f"{src}: section {key!r} was computed by other code than this "
                              f"checkout's (changed: {', '.join(changed[:5])}); run "
                              "reproduce --full again")
    stored.parent.mkdir(parents=True, exist_ok=True)
    write_sections(stored, {k: sections[k] for k in SECTIONS})
    return list(SECTIONS)
