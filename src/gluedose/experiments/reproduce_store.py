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
import functools
import hashlib
import json
import os
import platform
import subprocess
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gluedose.errors import ConfigError

PACKAGE_ROOT = Path(__file__).resolve().parents[1]
STORED_PATH = PACKAGE_ROOT / "experiments" / "stored" / "reproduce.json"
SECTIONS_FILE = "sections.json"
"""The file a run writes beside metrics.json: every long section with its provenance."""
FORMAT = 1


@functools.cache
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


def _statements(nodes: Iterable[ast.AST]) -> Iterator[ast.AST]:
    """Every statement, also those nested in functions, classes and blocks."""
    for node in nodes:
        yield node
        for name in ("body", "orelse", "finalbody", "handlers", "cases"):
            yield from _statements(getattr(node, name, None) or ())


@functools.cache
def _imported_names(path: Path, _mtime_ns: int, package: str) -> frozenset[str]:
    """Module names the file imports anywhere; a file that imports ``pkgutil`` loads its
    package's modules dynamically, so it imports all of them."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in _statements(tree.body):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)
    if "pkgutil" in found:
        found.update(_package_modules(package))
    return frozenset(found)


def _imports(name: str, path: Path) -> set[str]:
    """The gluedose modules ``name`` (at ``path``) imports anywhere in its body."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for mod in _imported_names(path, path.stat().st_mtime_ns, package):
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


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(["git", *args], cwd=PACKAGE_ROOT, capture_output=True, text=True,
                              timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout


def git_commit(files: Iterable[str]) -> str | None:
    """Short commit of the checkout the package runs from, ``+changes`` when one of ``files``
    (paths in the package) differs from it; None outside a git checkout."""
    head = _git("rev-parse", "--short=10", "HEAD")
    if head is None:
        return None
    dirty = _git("status", "--porcelain", "--", *(str(PACKAGE_ROOT / f) for f in files))
    return head.strip() + ("+changes" if dirty is None or dirty.strip() else "")


def _files_at(commit: str, files: Mapping[str, str]) -> bool:
    """Whether every file of ``files`` has that hash at ``commit`` (one ``git cat-file``)."""
    prefix = _git("rev-parse", "--show-prefix")
    if prefix is None:
        return False
    names = list(files)
    query = "".join(f"{commit}:{prefix.strip()}{rel}\n" for rel in names).encode()
    try:
        done = subprocess.run(["git", "cat-file", "--batch"], cwd=PACKAGE_ROOT, input=query,
                              capture_output=True, timeout=60, check=True)
    except (OSError, subprocess.SubprocessError):
        return False
    out, pos = done.stdout, 0
    for rel in names:
        end = out.index(b"\n", pos)
        header = out[pos:end].split()
        if len(header) != 3 or header[1] != b"blob":
            return False
        size = int(header[2])
        if _digest(out[end + 1:end + 1 + size]) != files[rel]:
            return False
        pos = end + 1 + size + 1
    return True


def provenance(fp: Fingerprint, fast: bool, seconds: float, commit: str | None) -> dict[str, Any]:
    """What a freshly computed result records about its making (``commit``: its
    :func:`git_commit` when it started)."""
    import numpy

    return {
        "code_hash": fp.hash,
        "files": fp.files,
        "fast": fast,
        "computed_at": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "commit": commit,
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
        commit = entry["meta"].get("commit") or ""
        base = commit.removesuffix("+changes")
        if commit != base and _files_at(base, entry["meta"]["files"]):
            entry["meta"]["commit"] = base  # the changes were not in the files it depends on
    stored.parent.mkdir(parents=True, exist_ok=True)
    write_sections(stored, {k: sections[k] for k in SECTIONS})
    return list(SECTIONS)


REFRESH = "gluedose reproduce --full"
"""The command that recomputes the long sections."""


def describe_when(p: Mapping[str, Any]) -> str:
    """``<date> at commit <commit>`` of a section's provenance."""
    return f"{p.get('computed_at') or 'unknown date'} at commit {p.get('commit') or 'unknown'}"


def source_text(p: Mapping[str, Any]) -> str:
    """One plain sentence on where a section's numbers come from (``doc["provenance"][key]``)."""
    if p["source"] == "computed":
        return f"computed in this run ({p.get('seconds') or 0:.0f} s)"
    what = "stored result" if p["source"] == "stored" else "cached result"
    if p["current"]:
        return f"{what} of {describe_when(p)}; the code it depends on is unchanged since"
    n = len(p["changed_files"])
    return (f"STALE {what} of {describe_when(p)}: {n} source file{'s' if n != 1 else ''} it "
            f"depends on changed since; run {REFRESH}")
