"""Test data for identification: a CSV (t, u, y) or a historian written by ``gluedose run``.

Conventions (the simulations' and the runtime's): y_k is the measurement at t_k, u_k the input
applied from t_k to t_{k+1} (zero-order hold), so y_k answers u_{k−1}, u_{k−2}, … The sample
time must be regular (any value). A historian (read through :mod:`gluedose.historian`, any
store, table ``samples``) gives u = ``cv_applied``, y = ``pv``; a row whose ``pv`` is NULL (a
bad sample the controller never saw) is kept in the input sequence and left out of the fit
(``valid`` False); leading and trailing such rows are dropped.

Every defect is a :class:`~gluedose.errors.ConfigError` with one line naming the file, the row
or column and the rule: missing columns, non-numeric or NaN values, time not strictly
increasing or not regular, too few samples, an input that never moves.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gluedose.errors import ConfigError

#: Fewest samples a fit accepts (and at least this many valid measurements).
MIN_SAMPLES = 50
#: Relative tolerance on the sample spacing (a CSV written with 10 significant digits).
DT_RTOL = 1e-5


@dataclass(frozen=True, slots=True, eq=False)
class IdentData:
    """Sampled input/output record of one loop.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times [s], regular.
    u : numpy.ndarray
        Input held from t_k to t_{k+1} (pump command).
    y : numpy.ndarray
        Measured output at t_k (NaN where not ``valid``).
    valid : numpy.ndarray of bool
        Samples whose measurement enters the fit.
    dt : float
        Sample time [s].
    source : str
        Where the data came from (file, loop, run, window), for reports.
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    valid: np.ndarray
    dt: float
    source: str = ""
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def samples(self) -> int:
        """Number of samples."""
        return int(self.t.size)


def check_record(
    t: np.ndarray, u: np.ndarray, y: np.ndarray, where: str,
    valid: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """Validate a record; return (valid mask, dt). ConfigError naming what is wrong."""
    n = t.size
    if not (u.size == n and y.size == n):
        raise ConfigError(f"{where}: t, u and y must have the same length, got {n}, {u.size}, "
                          f"{y.size}")
    if n < MIN_SAMPLES:
        raise ConfigError(f"{where}: too short: {n} samples, at least {MIN_SAMPLES} needed")
    ok = np.ones(n, dtype=bool) if valid is None else valid.copy()
    for name, a in (("t", t), ("u", u)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise ConfigError(f"{where}: {name} is not a finite number at sample {int(bad[0])} "
                              f"(t index {int(bad[0])}, value {a[bad[0]]!r})")
    bad_y = np.flatnonzero(ok & ~np.isfinite(y))
    if bad_y.size:
        raise ConfigError(f"{where}: y is not a finite number at sample {int(bad_y[0])} "
                          f"(t = {t[bad_y[0]]:g} s, value {y[bad_y[0]]!r})")
    steps = np.diff(t)
    back = np.flatnonzero(~(steps > 0))
    if back.size:
        k = int(back[0]) + 1
        raise ConfigError(f"{where}: time is not strictly increasing at sample {k} "
                          f"(t = {t[k - 1]:g} s then {t[k]:g} s)")
    dt = float((t[-1] - t[0]) / (n - 1))
    off = np.flatnonzero(np.abs(steps - dt) > DT_RTOL * dt + 1e-9 * abs(float(t[-1])))
    if off.size:
        k = int(off[0]) + 1
        raise ConfigError(f"{where}: the sample time is not regular: t = {t[k - 1]:g} s then "
                          f"{t[k]:g} s (step {steps[k - 1]:g} s, mean {dt:g} s)")
    if int(ok.sum()) < MIN_SAMPLES:
        raise ConfigError(f"{where}: too few valid measurements: {int(ok.sum())}, at least "
                          f"{MIN_SAMPLES} needed")
    span = float(np.max(u) - np.min(u))
    if not span > 1e-9 * max(1.0, float(np.max(np.abs(u)))):
        raise ConfigError(f"{where}: no excitation: the input u stays at {u[0]:g} over the whole "
                          "record (make a step)")
    yv = y[ok]
    if not float(np.max(yv) - np.min(yv)) > 0.0:
        raise ConfigError(f"{where}: no response: the output y stays at {yv[0]:g}")
    return ok, dt


def read_csv(path: str | Path) -> IdentData:
    """Read a CSV with a header naming columns ``t``, ``u``, ``y`` (others are ignored)."""
    p = Path(path)
    where = str(p)
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise ConfigError(f"{where}: empty file")
            names = [h.strip() for h in header]
            missing = [c for c in ("t", "u", "y") if c not in names]
            if missing:
                raise ConfigError(f"{where}: missing column(s) {missing}; the header must name "
                                  f"t, u, y, got {names}")
            idx = [names.index(c) for c in ("t", "u", "y")]
            rows: list[list[float]] = []
            for line, row in enumerate(reader, start=2):
                if not row or all(not c.strip() for c in row):
                    continue
                vals = []
                for c, i in zip(("t", "u", "y"), idx, strict=True):
                    text = row[i].strip() if i < len(row) else ""
                    try:
                        v = float(text)
                    except ValueError:
                        raise ConfigError(f"{where}: line {line}: {c} is not a number, got "
                                          f"{text!r}") from None
                    if not math.isfinite(v):
                        raise ConfigError(f"{where}: line {line}: {c} is not a finite number, "
                                          f"got {text!r}")
                    vals.append(v)
                rows.append(vals)
    except OSError as exc:
        raise ConfigError(f"{where}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{where}: not a text CSV file") from None
    if not rows:
        raise ConfigError(f"{where}: no data rows")
    a = np.array(rows, dtype=np.float64)
    t, u, y = a[:, 0], a[:, 1], a[:, 2]
    valid, dt = check_record(t, u, y, where)
    return IdentData(t, u, y, valid, dt, where)


def read_historian(
    path: str | Path, loop: str | None = None, run: int | None = None,
    t_from: float | None = None, t_to: float | None = None,
) -> IdentData:
    """Read one loop of one run from a ``gluedose run`` historian (any store).

    Read through :func:`gluedose.historian.open_reader`: the store's reader does the one schema
    check, and a span older than the raw retention comes back reconstructed from the compressed
    signals at every sample (each within its stated deviation); the notes say which
    resolution was read.

    Parameters
    ----------
    path : str or Path
        The history.sqlite file, ``sqlite:///PATH`` or ``postgresql://…``.
    loop : str, optional
        Loop name; required when the run has several loops.
    run : int, optional
        Run number; default the last run.
    t_from, t_to : float, optional
        Read only this span of t [s] (the whole run otherwise).
    """
    from gluedose.historian import open_reader, select

    reader = open_reader(path)
    try:
        sel = select(reader, run, loop, t_from, t_to, one_loop=True)
        run, loop = sel.run, sel.loops[0].loop
        cols: dict[str, list[np.ndarray]] = {"k": [], "t": [], "pv": [], "cv_applied": []}
        counts: dict[str, int] = {}
        for chunk in reader.samples(run, loop, t_from, t_to, regular=True):
            for name in cols:
                cols[name].append(chunk.column(name))
            counts[chunk.resolution] = counts.get(chunk.resolution, 0) + len(chunk)
    finally:
        reader.close()
    label = f"{reader.source} (run {run}, loop {loop!r})"
    if not counts:
        raise ConfigError(f"{label}: no samples in the selected span")
    k, t, pv, cv = (np.concatenate(cols[n]) for n in ("k", "t", "pv", "cv_applied"))
    k = k.astype(np.int64)
    gaps = np.flatnonzero(np.diff(k) != 1)
    if gaps.size:
        raise ConfigError(f"{label}: samples missing after k = {int(k[gaps[0]])} (next k = "
                          f"{int(k[gaps[0] + 1])}); the historian must have no gaps")
    notes = ["history resolution: " + ", ".join(
        f"{name} {n} samples" + (" (reconstructed within the stated deviation)"
                                 if name == "compressed" else "")
        for name, n in counts.items())]
    valid = np.isfinite(pv)
    if valid.any():
        first, last = int(np.argmax(valid)), int(valid.size - 1 - np.argmax(valid[::-1]))
        if first or last < valid.size - 1:
            notes.append(f"dropped {first} leading and {valid.size - 1 - last} trailing rows "
                         "with pv NULL")
        sl = slice(first, last + 1)
        t, pv, cv, valid, k = t[sl], pv[sl], cv[sl], valid[sl], k[sl]
    inner = int((~valid).sum())
    if inner:
        notes.append(f"{inner} rows with pv NULL left out of the fit")
    bad_cv = np.flatnonzero(~np.isfinite(cv))
    if bad_cv.size:
        raise ConfigError(f"{label}: cv_applied is NULL at k = {int(k[bad_cv[0]])}: the applied "
                          "input is unknown there; select a window without it (--from/--to)")
    vmask, dt = check_record(t, cv, pv, label, valid)
    return IdentData(t, cv, pv, vmask, dt, label, tuple(notes))


def select_window(data: IdentData, t_from: float | None, t_to: float | None) -> IdentData:
    """The samples with t_from <= t <= t_to (re-validated)."""
    if t_from is None and t_to is None:
        return data
    lo = -math.inf if t_from is None else float(t_from)
    hi = math.inf if t_to is None else float(t_to)
    if not lo < hi:
        raise ConfigError(f"--from {t_from!r} must be less than --to {t_to!r}")
    keep = (data.t >= lo) & (data.t <= hi)
    label = f"{data.source}, t in [{t_from if t_from is not None else '…'}, " \
            f"{t_to if t_to is not None else '…'}] s"
    if not keep.any():
        raise ConfigError(f"{data.source}: no samples with t in [{lo:g}, {hi:g}] s (the data "
                          f"covers {data.t[0]:g} … {data.t[-1]:g} s)")
    t, u, y, valid = data.t[keep], data.u[keep], data.y[keep], data.valid[keep]
    vmask, dt = check_record(t, u, y, label, valid)
    return IdentData(t, u, y, vmask, dt, label, data.notes)


def load_data(
    path: str | Path,
    loop: str | None = None,
    t_from: float | None = None,
    t_to: float | None = None,
) -> IdentData:
    """Read DATA for ``gluedose identify``: SQLite historian (by its header) or CSV."""
    text = str(path)
    if "://" in text:  # a historian URL (sqlite:///… or postgresql://…)
        return select_window(read_historian(text, loop, t_from=t_from, t_to=t_to), t_from, t_to)
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"{p}: no such file")
    if p.is_dir():
        raise ConfigError(f"{p}: is a folder, give a CSV or a history.sqlite file")
    try:
        with p.open("rb") as fh:
            head = fh.read(16)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if head.startswith(b"SQLite format 3"):
        data = read_historian(p, loop, t_from=t_from, t_to=t_to)
    else:
        if loop is not None:
            raise ConfigError(f"--loop {loop!r}: only a historian file has loops; {p} is a CSV")
        data = read_csv(p)
    return select_window(data, t_from, t_to)
