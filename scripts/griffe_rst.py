"""Griffe extension of `make docs`: the reST bits of the numpydoc docstrings as Markdown.

The docstrings are written for numpydoc (Sphinx roles, ``.. [X]`` citations, ``::`` literal
blocks); mkdocstrings renders docstrings as Markdown. Only the page changes, not the code:

* ``:func:`~a.b.c``` and the other roles become the code span `c` (or `a.b.c`);
* ``.. [X] text`` citations become the line **[X]** text;
* a paragraph ``::`` (or a line ending in ``::``) introduces the indented block that follows,
  which Markdown already shows as code: the marker is dropped (a trailing ``::`` becomes ``:``).
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:func|meth|class|mod|data|attr|obj|exc|const|py:\w+):`(~?)([^`]+)`")
_CITATION = re.compile(r"^(\s*)\.\. \[(\w+)\] ", re.MULTILINE)
_LITERAL_ALONE = re.compile(r"^\s*::\s*$", re.MULTILINE)
_LITERAL_END = re.compile(r"::\s*$", re.MULTILINE)


def _role(match: re.Match[str]) -> str:
    tilde, target = match.groups()
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


def markdown(text: str) -> str:
    """The docstring ``text`` with its reST roles, citations and literal markers as Markdown."""
    text = _ROLE.sub(_role, text)
    text = _CITATION.sub(lambda m: f"{m.group(1)}**[{m.group(2)}]** ", text)
    text = _LITERAL_ALONE.sub("", text)
    return _LITERAL_END.sub(":", text)


class RstToMarkdown(griffe.Extension):
    """Rewrite every object's docstring before mkdocstrings parses it."""

    def on_object(self, *, obj: griffe.Object, loader: griffe.GriffeLoader, **kwargs: Any) -> None:
        """Called by griffe once per loaded object."""
        if obj.docstring is not None:
            obj.docstring.value = markdown(obj.docstring.value)
