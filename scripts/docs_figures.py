"""Generate the figures and tables of the documentation site from the code (run by `make docs`).

Everything written here goes to docs/generated/ (not in git): the pages include the tables with
``--8<--`` and show the figures, so a page never carries a number or a picture that the code
could contradict.

* ``improved_rules.md``: the tuning rules of kind ``improved`` as its design reports them
  (``parameters["rules"]``) with their values on the plant-scale scenario;
* ``status_bits.md``: the loop's status bits (``gluedose.blocks.Status`` and its comments);
* ``fault_reactions.md``: the fault reactions and modes the loop block accepts;
* ``cli.md``: every subcommand's ``--help`` text (the argparse parser of the console script);
* ``usage_run.md``: the usage lines of ``run``, ``twin`` and ``history`` for the runtime reference;
* ``model_classes.png``: step responses of the four built-in model-class scenarios' plants,
  computed by the plants' exact sampled kernels.
"""

from __future__ import annotations

import argparse
import inspect
import os
import re
import sys
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from gluedose.blocks import FAULT_REACTIONS, MODES
from gluedose.blocks._status import BIT_NAMES, Status
from gluedose.cli.__main__ import build_parser
from gluedose.identification import simulate_model
from gluedose.simulation import controller_for, load_scenario

OUT = Path(__file__).resolve().parents[1] / "docs" / "generated"

#: Which entries of ``parameters`` show the value of a rule of ``parameters["rules"]``.
RULE_VALUES = {
    "plan/clip margins": ("plan_limits", "output_limits"),
    "nn_units": ("nn_unit_count",),
    "nn_consistency": ("nn_tolerance", "nn_noise_z"),
    "preview_window": ("preview_window",),
}


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def _cell(text: str) -> str:
    """Text for a Markdown table cell: pipes escaped, reST literals as Markdown code."""
    return text.replace("``", "`").replace("|", "\\|")


def improved_rules() -> str:
    """Markdown table: rule of each default of ``improved`` and its plant-scale value."""
    sc = load_scenario("plant-scale")
    used = controller_for(sc, "improved").parameters
    lines = [
        f"Kind `improved` designed for `plant-scale` (dt = {sc.run.dt:g} s, pump limits "
        f"[{sc.actuator.u_min:g}, {sc.actuator.u_max:g}]), model class *{used['model_class']}*, "
        f"dead time θ = {used['reduced_model']['dead_time']:.4g} s, "
        f"τ1 = {used['reduced_model']['dominant_time']:.4g} s.",
        "",
        "| quantity | rule (`parameters[\"rules\"]`) | plant-scale |",
        "|---|---|---|",
    ]
    for key, rule in used["rules"].items():
        names = RULE_VALUES.get(key, (key,))
        value = " / ".join(_fmt(used[n]) for n in names if n in used)
        lines.append(f"| `{key}` | {_cell(rule)} | {value} |")
    return "\n".join(lines) + "\n"


def status_bits() -> str:
    """Markdown table of the status bits, read from ``Status``'s source comments."""
    src = inspect.getsource(Status)
    meaning = dict(re.findall(r"^\s+(\w+) = 0x[0-9A-Fa-f]+\s+#: (.+)$", src, re.MULTILINE))
    lines = ["| bit | name | meaning |", "|---|---|---|"]
    for bit in Status:
        assert bit.name is not None
        lines.append(f"| 0x{int(bit):04X} | `{BIT_NAMES[bit]}` | {_cell(meaning[bit.name])} |")
    return "\n".join(lines) + "\n"


def modes_and_reactions() -> str:
    """One line each: the modes and the fault reactions a ``[loop]`` table accepts."""
    modes = ", ".join(f"`{m}`" for m in MODES)
    reactions = ", ".join(f"`{r}`" for r in FAULT_REACTIONS)
    return f"Modes: {modes}. Fault reactions (`[loop] fault_reaction`): {reactions}.\n"


def _subcommands() -> dict[str, argparse.ArgumentParser]:
    os.environ["COLUMNS"] = "100"  # argparse wraps to the terminal: fix it for the page
    parser = build_parser()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise RuntimeError("the gluedose parser has no subcommands")


def _block(text: str) -> str:
    return "\n".join("    " + line if line.strip() else "" for line in text.rstrip().split("\n"))


def cli_reference() -> str:
    """Markdown: one section per subcommand with its ``--help`` text as a code block."""
    parts = []
    for name, sub in _subcommands().items():
        parts.append(f"## gluedose {name}\n\n{_block(sub.format_help())}\n")
    return "\n".join(parts)


def usage(names: tuple[str, ...]) -> str:
    """Markdown code block with the usage lines of the named subcommands."""
    subs = _subcommands()
    text = "\n".join(subs[n].format_usage().rstrip() for n in names)
    return _block(text) + "\n"


def model_classes(path: Path) -> None:
    """Unit-step responses of the plants of the four model-class scenarios."""
    fig, ax = plt.subplots(figsize=(7.5, 3.6), dpi=110)
    for name in ("plant-scale", "foptd", "soptd-complex", "integrating"):
        model = load_scenario(name).plant_model
        dt = 0.1
        t = np.arange(0.0, 120.0, dt)
        y = simulate_model(model, np.ones_like(t), dt)
        ax.plot(t, y, label=f"{name} (dead time {model.dead_time:g} s)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("y for a unit input step")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> int:
    """Write every generated file; return the exit status."""
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "improved_rules.md").write_text(improved_rules(), encoding="utf-8")
    (OUT / "status_bits.md").write_text(status_bits(), encoding="utf-8")
    (OUT / "modes.md").write_text(modes_and_reactions(), encoding="utf-8")
    (OUT / "cli.md").write_text(cli_reference(), encoding="utf-8")
    (OUT / "usage_run.md").write_text(usage(("run", "twin", "history")), encoding="utf-8")
    model_classes(OUT / "model_classes.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
