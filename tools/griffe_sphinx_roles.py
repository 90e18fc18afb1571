"""Griffe extension for the docs site (see mkdocs.yml): Sphinx roles in docstrings become cross-references.

e2r's docstrings name code with Sphinx roles (:func:`make_task`, :mod:`e2r.runs.run`,
:class:`~e2r.physics.pybullet.PyBulletWorld`). mkdocstrings reads Markdown, where such a role would
show as literal text. Once the package is loaded, this resolves each role's name the way Python
would from where the docstring sits (the object itself, then its parents: their members and
imports), or as a full dotted path, and writes a Markdown cross-reference to the object's
canonical path, which mkdocs-autorefs turns into a link. A name that resolves nowhere is left as a
reference to itself, so `mkdocs build --strict` fails on it: the site checks every name the
docstrings cite. Private names (a part starting with `_`) and members without a docstring are not
in the reference: they are written as code, not links.

Doctest lines (`>>> ...`, with the output lines under them) would read as nested Markdown quotes;
each run of them becomes a `pycon` code block.
"""

from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:mod|func|class|meth|attr|data|exc|obj|const):`(~?)([^`<>]+?)`")


def _lookup(scope: griffe.Object, dotted: str) -> griffe.Object | griffe.Alias | None:
    try:
        return scope[dotted]
    except (KeyError, ValueError, griffe.AliasResolutionError, griffe.CyclicAliasError):
        return None


def resolve(obj: griffe.Object, target: str, root: griffe.Module) -> griffe.Object | griffe.Alias | None:
    """The object `target` names in a docstring of `obj`: from `obj`'s scopes outwards, else a full path."""
    scope = obj if obj.kind in (griffe.Kind.MODULE, griffe.Kind.CLASS) else obj.parent
    while scope is not None:
        if scope.path == target:
            return scope
        found = _lookup(scope, target)
        if found is not None:
            return found
        scope = scope.parent
    head, _, rest = target.partition(".")
    if head == root.name:
        return root if not rest else _lookup(root, rest)
    return None


def _canonical(found: griffe.Object | griffe.Alias) -> tuple[str, bool]:
    """(canonical path, whether the reference renders it)."""
    try:
        target = found.final_target if isinstance(found, griffe.Alias) else found
    except (griffe.AliasResolutionError, griffe.CyclicAliasError):
        return found.path, False
    path = target.path
    private = any(part.startswith("_") and not part.startswith("__") for part in path.split("."))
    shown = target.docstring is not None
    return path, shown and not private


def convert(obj: griffe.Object, text: str, root: griffe.Module) -> str:
    """`text` (a docstring of `obj`) with every Sphinx role written as Markdown."""

    def sub(match: re.Match) -> str:
        tilde, target = match.group(1), match.group(2).strip().removesuffix("()")
        shown = target.rsplit(".", 1)[-1] if tilde else target
        if any(part.startswith("_") and not part.startswith("__") for part in target.split(".")):
            return f"`{shown}`"
        found = resolve(obj, target, root)
        if found is None:
            return f"[`{shown}`][{target}]"  # unresolved: autorefs reports it, --strict fails
        path, linked = _canonical(found)
        return f"[`{shown}`][{path}]" if linked else f"`{shown}`"

    return ROLE.sub(sub, text)


def fence_doctests(text: str) -> str:
    """`text` with each run of doctest lines (a `>>>` line and the lines up to a blank one) fenced as `pycon`."""
    out, block = [], []
    for line in text.split("\n") + [""]:
        if line.lstrip().startswith(">>>") or (block and line.strip()):
            block.append(line)
            continue
        if block:
            indent = block[0][: len(block[0]) - len(block[0].lstrip())]
            out += [f"{indent}```pycon", *block, f"{indent}```"]
            block = []
        out.append(line)
    return "\n".join(out[:-1])


def _walk(obj: griffe.Object):
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            yield from _walk(member)


class SphinxRoles(griffe.Extension):
    """Rewrites the Sphinx roles of every docstring of a loaded package into Markdown cross-references."""

    def on_package(self, *, pkg: griffe.Module, **kwargs) -> None:  # noqa: ARG002 (griffe's hook signature)
        for obj in _walk(pkg):
            if obj.docstring is not None:
                obj.docstring.value = fence_doctests(convert(obj, obj.docstring.value, pkg))
