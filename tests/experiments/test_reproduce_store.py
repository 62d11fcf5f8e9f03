"""The long sections of ``gluedose reproduce``: code hashes, cache, stored file, staleness.

Fast: no study is run; the orchestration runs with fake sections and a fake short stage.
"""

import copy
import json

import pytest

from gluedose.cli.__main__ import main
from gluedose.errors import ConfigError
from gluedose.experiments import reproduce as rp
from gluedose.experiments import reproduce_store as st
from gluedose.experiments.reproduce_sections import SECTIONS, Section
from gluedose.report._provenance import badge, banner, provenance_table


def test_closure_follows_imports_and_the_dynamically_loaded_kinds():
    files = st.fingerprint(SECTIONS["line"].modules).files
    assert "experiments/line_benchmark.py" in files
    assert "line/_sequencer.py" in files  # imported by the line package
    assert "controllers/kinds/improved.py" in files  # loaded by pkgutil in kinds/__init__
    assert "experiments/reproduce_sections.py" in files  # the section definitions count
    assert "scenarios/line-shift.toml" in files
    assert not any(f.startswith(("hmi/", "historian/", "report/", "cli/")) for f in files)
    assert "experiments/competitors.py" not in files  # another section's study
    assert "experiments/competitors.py" in st.fingerprint(SECTIONS["competitors"].modules).files


def test_a_changed_file_changes_the_hash_and_is_named():
    fp = st.fingerprint(SECTIONS["robustness"].modules)
    meta = {"files": dict(fp.files)}
    assert fp.changed_since(meta) == []
    meta["files"]["controllers/kinds/improved.py"] = "0" * 16
    del meta["files"]["experiments/sweep.py"]
    assert fp.changed_since(meta) == ["controllers/kinds/improved.py", "experiments/sweep.py"]
    assert st.code_hash(meta["files"]) != fp.hash


def test_unknown_section_module_is_a_config_error():
    with pytest.raises(ConfigError, match=r"gluedose\.nothing_here"):
        st.module_closure(["gluedose.nothing_here"])


def test_cache_round_trip_is_keyed_by_the_code_hash(tmp_path):
    fp = st.fingerprint(["gluedose.errors"])
    entry = {"meta": st.provenance(fp, False, 1.0, "abc"), "doc": {"x": 1}, "data": {}}
    st.cache_put(tmp_path, "k", entry)
    assert st.cache_get(tmp_path, "k", False, fp) == entry
    assert st.cache_get(tmp_path, "k", True, fp) is None  # fast results are kept apart
    other = st.Fingerprint({**fp.files, "errors.py": "0" * 16})
    assert st.cache_get(tmp_path, "k", False, other) is None
    assert st.cache_get(None, "k", False, fp) is None


def test_broken_sections_file_names_the_file(tmp_path):
    bad = tmp_path / st.SECTIONS_FILE
    bad.write_text("{not json")
    with pytest.raises(ConfigError, match=r"sections\.json: not JSON"):
        st.read_sections(bad)
    bad.write_text(json.dumps({"format": st.FORMAT, "sections": {"line": {"doc": {}}}}))
    with pytest.raises(ConfigError, match="'line' lacks meta"):
        st.read_sections(bad)


def _entries(fast=False):
    return {k: {"meta": st.provenance(st.fingerprint(s.modules), fast, 2.0, "abc1234+changes"),
                "doc": {k: {}}, "data": {}} for k, s in SECTIONS.items()}


def test_store_from_accepts_only_full_runs_of_this_code(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    stored = tmp_path / "stored.json"
    st.write_sections(run / st.SECTIONS_FILE, _entries(fast=True))
    with pytest.raises(ConfigError, match="--fast run"):
        st.store_from(run, stored)
    entries = _entries()
    entries["line"]["meta"]["files"]["line/_station.py"] = "0" * 16
    st.write_sections(run / st.SECTIONS_FILE, entries)
    with pytest.raises(ConfigError, match=r"'line' was computed by other code .*line/_station"):
        st.store_from(run, stored)
    assert not stored.exists()
    st.write_sections(run / st.SECTIONS_FILE, _entries())
    assert st.store_from(run, stored) == list(SECTIONS)
    assert set(st.load_stored(stored)) == set(SECTIONS)


def test_cli_store_from_a_folder_without_a_run_is_one_line(tmp_path, capsys):
    assert main(["reproduce", "--store-from", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "sections.json: cannot read" in err[0]
    assert main(["reproduce", "--jobs", "0", "--out", str(tmp_path / "r")]) == 2
    assert "--jobs 0" in capsys.readouterr().err


def test_the_stored_file_is_current_or_the_report_says_stale():
    """The package's stored result: every section present, and a hash that differs from the
    code's is shown as STALE (never as current numbers)."""
    stored = st.load_stored()
    assert set(stored) == set(SECTIONS), "gluedose reproduce --full --out X; --store-from X"
    for key, entry in stored.items():
        assert not entry["meta"]["fast"]
        p = rp._mark(entry, key, "stored")
        now = st.fingerprint(SECTIONS[key].modules).hash
        assert p["current"] == (entry["meta"]["code_hash"] == now)
        doc = {"provenance": {key: p}}
        assert ("STALE" in badge(doc, key)) == (not p["current"])
        assert ("Stale sections" in banner(doc)) == (not p["current"])
        assert entry["meta"]["computed_at"] in badge(doc, key) or not badge(doc, key)


def test_a_kernel_change_marks_the_stored_section_stale():
    key = "competitors"
    entry = {"meta": st.provenance(st.fingerprint(SECTIONS[key].modules), False, 300.0,
                                   "abc1234"), "doc": {}, "data": {}}
    changed = copy.deepcopy(entry)
    changed["meta"]["files"]["controllers/kinds/mpc.py"] = "0" * 16
    for e, current in ((entry, True), (changed, False)):
        p = rp._mark(e, key, "stored")
        assert p["current"] is current
        doc = {"provenance": {key: p}}
        assert ("STALE" in badge(doc, key)) is not current
        assert ("STALE" in provenance_table(doc)) is not current
    stale = rp._mark(changed, key, "stored")
    assert stale["changed_files"] == ["controllers/kinds/mpc.py"]
    assert "controllers/kinds/mpc.py" in provenance_table({"provenance": {key: stale}})
    assert "run gluedose reproduce --full" in st.source_text(stale)


# --- the orchestration, with fake sections -------------------------------------------------

CALLS: list[tuple[str, bool]] = []


def _fake(key):
    def compute(fast, say):
        CALLS.append((key, fast))
        say("working")
        return {"doc": {key: {"value": 2.0 if fast else 1.0}},
                "data": {f"fig_{key}": [{"n": 1}]}}
    return Section(key, f"fake {key}", ("gluedose.errors",), compute)


class Recorder:
    def __init__(self):
        self.events = []

    def plan(self, stages, jobs):
        self.events.append(("plan", [k for k, _, _ in stages], jobs))

    def start(self, key):
        self.events.append(("start", key))

    def note(self, key, text):
        self.events.append(("note", key, text))

    def done(self, key):
        self.events.append(("done", key))

    def tick(self):
        pass


@pytest.fixture
def fake(monkeypatch):
    sections = {k: _fake(k) for k in ("alpha", "beta")}
    monkeypatch.setattr(rp, "SECTIONS", sections)
    monkeypatch.setattr("gluedose.experiments.reproduce_sections.SECTIONS", sections)

    def stage(c):
        c.doc["core"] = 1

    monkeypatch.setattr(rp, "CORE_STAGES", (("core", "a short stage", stage, 0.1),))
    monkeypatch.setattr(rp, "findings", lambda doc: {"n": len(doc)})
    CALLS.clear()
    return sections


def test_full_computes_every_section_and_fills_the_cache(fake, tmp_path):
    rec = Recorder()
    out = rp.run_reproduce(full=True, jobs=1, cache_dir=tmp_path, progress=rec)
    assert sorted(CALLS) == [("alpha", False), ("beta", False)]
    assert out.doc["alpha"] == {"value": 1.0}
    assert out.data["fig_alpha"] == ({"n": 1},)
    assert {p["source"] for p in out.doc["provenance"].values()} == {"computed"}
    assert all(p["current"] for p in out.doc["provenance"].values())
    assert len(list(tmp_path.glob("alpha-full-*.json"))) == 1
    assert ("note", "alpha", "working") in rec.events
    assert rec.events[0] == ("plan", ["core", "alpha", "beta"], 0)
    assert [e for e in rec.events if e[0] == "done"][-1] == ("done", "beta")
    # the next default run takes both from the cache: nothing computed
    CALLS.clear()
    again = rp.run_reproduce(cache_dir=tmp_path, stored_path=tmp_path / "none.json")
    assert CALLS == []
    assert {p["source"] for p in again.doc["provenance"].values()} == {"cache"}
    assert again.doc["alpha"] == {"value": 1.0}


def test_default_shows_the_stored_result_marked_stale_when_the_code_changed(fake, tmp_path):
    first = rp.run_reproduce(full=True, jobs=1, cache_dir=None)
    entries = copy.deepcopy(first.sections)
    entries["beta"]["meta"]["files"]["errors.py"] = "0" * 16  # computed by other code
    stored = tmp_path / "stored.json"
    st.write_sections(stored, entries)
    CALLS.clear()
    out = rp.run_reproduce(cache_dir=tmp_path / "empty", stored_path=stored)
    assert CALLS == []
    prov = out.doc["provenance"]
    assert prov["alpha"]["source"] == prov["beta"]["source"] == "stored"
    assert prov["alpha"]["current"]
    assert not prov["beta"]["current"]
    assert prov["beta"]["changed_files"] == ["errors.py"]
    assert out.doc["beta"] == {"value": 1.0}  # shown, but marked
    assert "Stale sections: beta" in banner(out.doc)


def test_fast_ignores_the_stored_result_and_a_missing_section_is_computed(fake, tmp_path):
    first = rp.run_reproduce(full=True, jobs=1, cache_dir=None)
    stored = tmp_path / "stored.json"
    st.write_sections(stored, {"alpha": first.sections["alpha"]})
    CALLS.clear()
    out = rp.run_reproduce(fast=True, stored_path=stored)
    assert sorted(CALLS) == [("alpha", True), ("beta", True)]
    assert out.doc["alpha"] == {"value": 2.0}
    CALLS.clear()
    out = rp.run_reproduce(stored_path=stored)
    assert CALLS == [("beta", False)]
    assert out.doc["provenance"]["alpha"]["source"] == "stored"
    assert out.doc["provenance"]["beta"]["source"] == "computed"
