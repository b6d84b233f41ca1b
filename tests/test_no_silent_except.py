"""No product module swallows a broad exception silently (issue 22): a handler of a bare
``except``, ``Exception`` or ``BaseException`` whose body is only ``pass`` (or ``...``) hides
the failure; it logs, re-raises or records it instead. Read with ``ast``; a failure names
each handler as file:line."""

from __future__ import annotations

import ast

from test_layers import MODULES, ROOT

BROAD = {"Exception", "BaseException"}


def silent_handlers(source: str) -> list[int]:
    """Line numbers of the broad handlers whose body does nothing."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.ExceptHandler):
            continue
        names = ([] if node.type is None else
                 [e.id for e in (node.type.elts if isinstance(node.type, ast.Tuple)
                                 else [node.type]) if isinstance(e, ast.Name)])
        broad = node.type is None or any(n in BROAD for n in names)
        idle = all(isinstance(s, ast.Pass) or (isinstance(s, ast.Expr) and
                                               isinstance(s.value, ast.Constant))
                   for s in node.body)
        if broad and idle:
            out.append(node.lineno)
    return out


def test_the_finder_finds_a_silent_handler():  # the canary: the check can fail
    src = ("try:\n    f()\nexcept Exception:\n    pass\n"
           "try:\n    f()\nexcept (OSError, BaseException):\n    ...\n"
           "try:\n    f()\nexcept OSError:\n    pass\n"  # narrow: allowed
           "try:\n    f()\nexcept Exception as e:\n    log(e)\n")
    assert silent_handlers(src) == [3, 7]


def test_no_product_module_swallows_a_broad_exception():
    found = [f"{f.relative_to(ROOT)}:{line}" for f in MODULES.values()
             for line in silent_handlers(f.read_text())]
    assert not found, "silent broad except: " + ", ".join(found)
