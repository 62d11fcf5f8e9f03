"""A self-contained HTML report: figures embedded as data URIs, numbers tagged with their key.

Every number a report states about a run is written with :func:`num`, which tags it with the
dotted key of the value in the report's metrics.json (``data-key``) and the format used, so a
test can check each printed number against the JSON it was read from.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Mapping, Sequence
from typing import Any

from matplotlib.figure import Figure

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
h1 { border-bottom: 2px solid #444; } h2 { border-bottom: 1px solid #bbb; margin-top: 2em; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
figure { margin: 1.2em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
.claim { background: #f4f4fb; border-left: 4px solid #77a; padding: 0.4em 0.8em; }
.ours { background: #f4fbf4; border-left: 4px solid #7a7; padding: 0.4em 0.8em; }
.verdict-holds { color: #174; font-weight: bold; }
.verdict-fails { color: #a12; font-weight: bold; }
.num { font-variant-numeric: tabular-nums; }
.source { color: #555; font-size: 0.85em; }
.stale { color: #a12; font-weight: bold; }
p.stale { background: #fbf0f0; border-left: 4px solid #a12; padding: 0.4em 0.8em; }
"""


def esc(text: object) -> str:
    """HTML-escaped text."""
    return html.escape(str(text))


def fmt_value(value: Any, fmt: str) -> str:
    """Format a metrics value the way the report prints it (None → "—")."""
    if value is None or (isinstance(value, float) and value != value):
        return "—"
    if isinstance(value, str):
        return value
    return format(value, fmt)


def lookup(doc: Mapping[str, Any], key: str) -> Any:
    """The value at a dotted key (``a.b.c``) of a nested mapping; keys may contain dashes."""
    node: Any = doc
    for part in key.split("."):
        node = node[part]
    return node


def num(doc: Mapping[str, Any], key: str, fmt: str = ".3g", unit: str = "") -> str:
    """A number read from ``doc`` at ``key``, tagged for checking against metrics.json."""
    text = fmt_value(lookup(doc, key), fmt)
    suffix = f"&nbsp;{esc(unit)}" if unit else ""
    return (
        f'<span class="num" data-key="{esc(key)}" data-fmt="{esc(fmt)}">{esc(text)}</span>'
        f"{suffix}"
    )


def png_bytes(fig: Figure, dpi: int = 100) -> bytes:
    """Render ``fig`` as PNG and release it."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def figure(png: bytes, caption: str) -> str:
    """A PNG embedded as a data URI, with its caption."""
    data = base64.b64encode(png).decode("ascii")
    return (
        f'<figure><img alt="{esc(caption)}" src="data:image/png;base64,{data}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


def table(
    doc: Mapping[str, Any],
    prefix: str,
    rows: Sequence[str],
    columns: Sequence[tuple[str, str, str]],
) -> str:
    """A metrics table: one row per key under ``prefix``, columns (metric, header, format)."""
    head = "<tr><th></th>" + "".join(f"<th>{esc(h)}</th>" for _, h, _ in columns) + "</tr>"
    body = []
    for row in rows:
        cells = "".join(f"<td>{num(doc, f'{prefix}.{row}.{k}', f)}</td>" for k, _, f in columns)
        body.append(f"<tr><td>{esc(row)}</td>{cells}</tr>")
    return f"<table>{head}{''.join(body)}</table>"


def page(title: str, body: Sequence[str]) -> str:
    """The whole document."""
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>"
        f"<h1>{esc(title)}</h1>{''.join(body)}</body></html>\n"
    )
