"""A griffe extension: ``#:`` comments above an attribute are its docstring.

deployjax documents its constants and class attributes with ``#:`` comment lines
directly above the assignment (the convention Sphinx autodoc reads); griffe only
reads a string literal below it. This extension gives an attribute that has no
docstring the text of the ``#:`` lines above it, so the API reference shows them.
"""

from __future__ import annotations

import ast
import re
from typing import Any

import griffe

_COMMENT = re.compile(r"^\s*#:\s?(.*)$")


class AttributeComments(griffe.Extension):
    """Use the ``#:`` comment lines above an attribute as its docstring."""

    def on_attribute_instance(
        self,
        *,
        node: ast.AST | griffe.ObjectNode,
        attr: griffe.Attribute,
        agent: griffe.Visitor | griffe.Inspector,
        **kwargs: Any,
    ) -> None:
        if attr.docstring is not None or not isinstance(node, ast.AST):
            return
        lines = agent.code.splitlines() if isinstance(agent, griffe.Visitor) else []
        index = node.lineno - 2  # the line above the assignment, 0-based
        comment: list[str] = []
        while index >= 0 and (match := _COMMENT.match(lines[index])):
            comment.insert(0, match.group(1))
            index -= 1
        if comment:
            attr.docstring = griffe.Docstring(
                "\n".join(comment),
                lineno=index + 2,
                endlineno=node.lineno - 1,
                parent=attr,
                parser=agent.docstring_parser,
                parser_options=agent.docstring_options,
            )
