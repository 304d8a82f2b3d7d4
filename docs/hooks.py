"""MkDocs hook of the quad_mj site (mkdocs.yml, ``hooks:``).

The package's docstrings cross-reference with Sphinx roles (``:class:`~quad_mj.tasks.Task```),
which Markdown renders as the role name glued to a code span (":class:Task"). This hook shows them
as the code span alone, as Sphinx would: ``~a.b.C`` as ``C``, ``a.b.C`` as ``a.b.C``.
"""

from __future__ import annotations

import re

ROLE = re.compile(r":(?:py:)?(?:class|mod|func|meth|attr|data|exc|obj|const|term|ref):"
                  r"(<code[^>]*>)(~?)([^<]*)(</code>)")


def _code(match: re.Match) -> str:
    opening, tilde, text, closing = match.groups()
    if tilde:
        text = text.rsplit(".", 1)[-1]
    return f"{opening}{text}{closing}"


def on_page_content(html: str, **kwargs) -> str:
    return ROLE.sub(_code, html)
