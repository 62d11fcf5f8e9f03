"""``gluedose identify DATA``: a model of the plant's class from a step test.

A thin wrapper over :mod:`gluedose.identification`: read DATA (CSV or a ``gluedose run``
historian), fit, write DIR/model.json, DIR/model.toml and DIR/fit.png, print a summary. Bad data
is a :class:`~gluedose.errors.ConfigError` raised before anything is written (exit 2, one line).
"""

from __future__ import annotations

import argparse
from typing import Any

from gluedose._io import prepare_out_dir, write_json
from gluedose.identification import MODEL_CHOICES, IdentificationResult, identify_data, load_data
from gluedose.report import plot_identification, save

DEFAULT_OUT = "gluedose-identify"


def add_parser(sub: Any) -> None:
    """Register ``identify``."""
    p = sub.add_parser(
        "identify",
        help="fit a model class to a step test (CSV t,u,y or a run historian); write model.*",
        description=(
            "Fit gain, time constants (or zeta, omega_n) and a fractional dead time by least "
            "squares on the exact sampled model, with 95 % intervals; --model auto picks the "
            "class by BIC. DATA is a CSV with columns t, u, y (regular sample time; u held from "
            "t_k to t_k+1) or a history.sqlite of `gluedose run` (u = cv_applied, y = pv). "
            "Writes DIR/model.json, DIR/model.toml (a [controller.model] table) and DIR/fit.png."
        ),
    )
    p.add_argument("data", metavar="DATA", help="CSV (t, u, y) or history.sqlite")
    p.add_argument("--model", choices=MODEL_CHOICES, default="auto",
                   help="model class, or auto (default: auto, by BIC)")
    p.add_argument("--loop", metavar="NAME", help="loop of a historian with several loops")
    p.add_argument("--from", dest="t_from", type=float, metavar="S",
                   help="first sample time to use [s]")
    p.add_argument("--to", dest="t_to", type=float, metavar="S", help="last sample time [s]")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT, help="output folder")
    p.set_defaults(func=run_identify)


def summary_table(result: IdentificationResult) -> str:
    """Markdown: the parameters with their intervals, then the candidates (auto)."""
    b = result.best
    lines = [f"class {b.model_class} ({result.criterion}); rmse {b.rmse:.4g}; residuals "
             f"{'white' if b.whiteness.white else 'not white'} (Ljung-Box p = "
             f"{b.whiteness.p_value:.3g})", "", "| parameter | value | 95 % interval |",
             "|---|---|---|"]
    for k, v in b.parameters.items():
        ci = b.ci95[k]
        shown = "on its bound" if ci is None else f"[{ci[0]:.6g}, {ci[1]:.6g}]"
        lines.append(f"| {k} | {v:.6g} | {shown} |")
    if len(result.candidates) > 1:
        lines += ["", "| class | rmse | BIC | white |", "|---|---|---|---|"]
        for c in sorted(result.candidates.values(), key=lambda f: f.bic):
            mark = " **chosen**" if c is b else ""
            lines.append(f"| {c.model_class}{mark} | {c.rmse:.4g} | {c.bic:.1f} | "
                         f"{'yes' if c.whiteness.white else 'no'} |")
    return "\n".join(lines)


def run_identify(args: argparse.Namespace) -> int:
    """Load, fit, then write; every data error is raised before the output folder is made."""
    data = load_data(args.data, args.loop, args.t_from, args.t_to)
    result = identify_data(data, args.model)
    out = prepare_out_dir(args.out)
    write_json(out / "model.json", result.as_dict())
    (out / "model.toml").write_text(result.toml(), encoding="utf-8")
    save(plot_identification(result), out / "fit.png")
    for note in data.notes:
        print(f"note: {note}")
    print(summary_table(result))
    print(f"\nwrote {out / 'model.json'}, {out / 'model.toml'}, {out / 'fit.png'}")
    return 0
