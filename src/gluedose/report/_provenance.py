"""Where each long section of the reproduce report comes from, said beside its numbers.

``doc["provenance"][key]`` (written by :func:`gluedose.experiments.reproduce.run_reproduce`)
says whether section ``key`` was computed in this run, read from the cache or from the result
stored in the package, when and at which commit it was computed, and whether the code it
depends on changed since: a stale section is marked STALE wherever its numbers appear.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from gluedose.experiments.reproduce_store import REFRESH, describe_when
from gluedose.report._html import esc

TITLES = {
    "competitors": "against the strongest competitors",
    "real_actuator": "a real pump",
    "robustness": "robustness",
    "line": "on the line",
}


def badge(doc: Mapping[str, Any], key: str) -> str:
    """A short HTML mark of section ``key``'s source (empty when computed in this run)."""
    p = doc.get("provenance", {}).get(key)
    if p is None or p["source"] == "computed":
        return ""
    if p["current"]:
        what = "stored" if p["source"] == "stored" else "cached"
        return f' <span class="source">[{what} {esc(describe_when(p))}]</span>'
    return (f' <span class="stale">[STALE: stored {esc(describe_when(p))}; code changed since: run '
            f"<code>{esc(REFRESH)}</code>]</span>")


def stale_sections(doc: Mapping[str, Any]) -> list[str]:
    """Keys of the sections whose code changed since they were computed."""
    return [k for k, p in doc.get("provenance", {}).items() if not p["current"]]


def banner(doc: Mapping[str, Any]) -> str:
    """The warning at the top of a report with stale sections (empty otherwise)."""
    stale = stale_sections(doc)
    if not stale:
        return ""
    names = ", ".join(TITLES.get(k, k) for k in stale)
    return (f'<p class="stale"><b>Stale sections: {esc(names)}.</b> Their numbers come from a '
            "result stored by an earlier version of the code they depend on; they are not "
            f"the numbers of this code until <code>{esc(REFRESH)}</code> recomputes them.</p>")


def provenance_table(doc: Mapping[str, Any]) -> str:
    """The long sections: source, date, commit, code hash then and now, changed files."""
    prov = doc.get("provenance", {})
    if not prov:
        return ""
    rows = []
    for key, p in prov.items():
        changed = p["changed_files"]
        status = ("current" if p["current"] else
                  "<span class='stale'>STALE</span>: changed " + esc(", ".join(changed[:6]))
                  + (f" and {len(changed) - 6} more" if len(changed) > 6 else ""))
        rows.append(
            f"<tr><td>{esc(TITLES.get(key, key))}</td><td>{esc(p['source'])}</td>"
            f"<td>{esc(p.get('computed_at') or '')}</td><td>{esc(p.get('commit') or '')}</td>"
            f"<td>{esc(p.get('seconds') or '')}</td><td><code>{esc(p.get('code_hash'))}"
            f"</code></td><td><code>{esc(p.get('code_hash_now'))}</code></td>"
            f"<td>{status}</td></tr>")
    return (
        "<h3>Where the long sections come from</h3><p>The long studies are computed once and "
        "reused: by default from the cache (when this code computed them before) or from the "
        "result stored in the package; <code>gluedose reproduce --full</code> recomputes them. "
        "A result is current while the code hash of the sources its study imports (and the "
        "scenario files) is the one it was computed with.</p>"
        "<table><tr><th>section</th><th>source</th><th>computed</th><th>commit</th>"
        "<th>took [s] where computed</th><th>code hash then</th><th>code hash now</th>"
        "<th>status</th></tr>"
        f"{''.join(rows)}</table>")
