"""Reading YAML safely: the one loader every YAML file of the project goes
through (scenarios, benchmark grids), and short quotes of values for error
messages.

YAML aliases (``*name``) repeat an anchored node without copying it, so a
2 KB file of nested aliases stands for 10^9 values: fine for PyYAML's node
graph, fatal for whatever walks it as a tree (Drake's typed loader, our
schema check, ``repr`` in an error message).  :func:`compose_yaml` and
:func:`load_yaml` count the nodes the document expands to and refuse one
whose aliases add more than :data:`MAX_ALIAS_NODES` nodes, or an alias that
contains itself::

    root = compose_yaml(text)          # the node graph (for line numbers)
    data = load_yaml(text)             # plain Python values

Both raise :class:`YamlError` (a ``yaml.YAMLError`` and an
:class:`~egrasp_drake.estimation.errors.EgraspError`) for a document that is
not YAML or expands too far; callers add the file name.
"""

from __future__ import annotations

import reprlib

import yaml

from egrasp_drake.estimation.errors import EgraspError

__all__ = ["MAX_ALIAS_NODES", "YamlError", "brief", "compose_yaml", "load_yaml"]

#: How many nodes aliases may add to a document beyond the nodes written in
#: it.  Our files use none; a few shared blocks (a camera config repeated for
#: four cameras) add hundreds.
MAX_ALIAS_NODES = 10_000


class YamlError(yaml.YAMLError, EgraspError):
    """YAML that cannot be read, or whose aliases expand beyond the bound."""


def _expanded_size(root: yaml.Node) -> tuple[int, int]:
    """(nodes the document expands to as a tree, distinct nodes), counting
    each node's expanded size once (memoised), so it is linear in the graph.
    Raises :class:`YamlError` for a node that contains itself, or as soon as
    the expansion exceeds the bound."""
    size: dict[int, int] = {}
    open_nodes: set[int] = set()
    stack = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if children_done:
            open_nodes.discard(key)
            size[key] = 1 + sum(size[id(c)] for c in _children(node))
            if size[key] - len(size) > MAX_ALIAS_NODES:
                raise YamlError(_too_many(node))
            continue
        if key in size:
            continue
        if key in open_nodes:
            raise YamlError(
                f"{_line(node)}an alias refers to a node that contains it (a recursive alias)"
            )
        open_nodes.add(key)
        stack.append((node, True))
        stack.extend((c, False) for c in _children(node) if id(c) not in size)
    return size[id(root)], len(size)


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return node.value
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def _line(node: yaml.Node) -> str:
    mark = getattr(node, "start_mark", None)
    return f"line {mark.line + 1}: " if mark is not None else ""


def _too_many(node: yaml.Node) -> str:
    return (
        f"{_line(node)}its aliases (*name) expand to more than {MAX_ALIAS_NODES} nodes beyond "
        "those written in the file; refusing it (an alias bomb?). Write the values out, or share "
        "fewer levels"
    )


def _check(node):
    if node is not None:
        _expanded_size(node)
    return node


def compose_yaml(text: str) -> yaml.Node | None:
    """The node graph of one YAML document (None if empty), checked as above."""
    try:
        return _check(yaml.compose(text, Loader=yaml.SafeLoader))
    except YamlError:
        raise
    except yaml.YAMLError as exc:
        raise YamlError(f"not valid YAML: {exc}") from None


def load_yaml(text: str):
    """The plain Python value (``yaml.safe_load``) of one YAML document, checked as above."""
    loader = yaml.SafeLoader(text)
    try:
        node = _check(loader.get_single_node())
        return None if node is None else loader.construct_document(node)
    except YamlError:
        raise
    except yaml.YAMLError as exc:
        raise YamlError(f"not valid YAML: {exc}") from None
    finally:
        loader.dispose()


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 3, 8, 8, 8
_REPR.maxstring = _REPR.maxother = 60


def brief(value, limit: int = 200) -> str:
    """``repr(value)`` cut to at most about ``limit`` characters (a long list
    shows its first items then ``...``), for quoting input in error messages."""
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
