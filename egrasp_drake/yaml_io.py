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

Typed files have a dataclass as their schema: each field a key, its type
annotation the value's type (``str``, ``int``, ``float``, ``bool``,
``list[T]``, ``dict[str, T]``, ``T | None``, a nested dataclass; a field
without a default is a required key)::

    check_schema(root, Scenario)       # the node graph against the schema
    grid = load_typed(text, GridFile)  # checked, then built (plain Python types only)

Both raise :class:`SchemaError` naming the key path (``distances[1].max``),
the line, what was expected and what was found; :meth:`SchemaError.located`
puts the file in front.  Plain scalars are read from their text, as Drake's
``yaml_load_typed`` reads them (``1e-3`` is a number, ``3`` fits a ``str``
too); a quoted one is a string only.
A field with ``metadata={"yaml": False}`` is not a key (a loader sets it).
"""

from __future__ import annotations

import dataclasses
import re
import reprlib
import types
import typing

import yaml

from egrasp_drake.estimation.errors import EgraspError

__all__ = [
    "MAX_ALIAS_NODES",
    "SchemaError",
    "YamlError",
    "brief",
    "build_typed",
    "check_schema",
    "compose_yaml",
    "load_typed",
    "load_yaml",
    "locate",
    "node_at",
]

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


# ---------------------------------------------------------------------------
# Typed documents: a dataclass as the schema


class SchemaError(YamlError):
    """A YAML value that does not fit the schema: ``path`` is its key path
    (``objects[0].placement.min_distance``; ``""`` for the document), ``node``
    its YAML node (for the line), ``message`` what was expected and found."""

    def __init__(self, path: str, node, message: str):
        super().__init__(f"key '{path}': {message}" if path else message)
        self.path, self.node, self.message = path, node, message

    def located(self, source: str) -> str:
        """The message with the file and line in front: ``FILE:LINE: key 'a.b': ...``."""
        return f"{locate(source, self.node)}: {self}"


def locate(source: str, node) -> str:
    """``source:LINE`` of a YAML node (1-based), or ``source`` without one."""
    if node is not None and getattr(node, "start_mark", None) is not None:
        return f"{source}:{node.start_mark.line + 1}"
    return source


def node_at(root, path: str):
    """The YAML node at key path ``a.b[2].c`` below ``root`` (for line numbers), or None."""
    node = root
    for part in re.findall(r"[^.\[\]]+|\[\d+\]", path):
        if node is None:
            return None
        if part.startswith("["):
            i = int(part[1:-1])
            node = (
                node.value[i]
                if isinstance(node, yaml.SequenceNode) and i < len(node.value)
                else None
            )
        elif isinstance(node, yaml.MappingNode):
            node = next((v for k, v in node.value if k.value == part), None)
        else:
            return None
    return node


def _keys(schema) -> dict[str, object] | None:
    """The keys of a schema type and their types: a dataclass's fields (less those
    with ``metadata={"yaml": False}``), or a Drake schema type's ``__fields__``;
    None for a type that is not a mapping of keys."""
    if dataclasses.is_dataclass(schema):
        hints = typing.get_type_hints(schema)
        return {
            f.name: hints[f.name]
            for f in dataclasses.fields(schema)
            if f.metadata.get("yaml", True)
        }
    fields = getattr(schema, "__fields__", None)
    if fields is not None:
        return {f.name: f.type for f in fields}
    return None


def _required(schema) -> list[str]:
    """The keys a dataclass schema needs: its fields without a default."""
    if not dataclasses.is_dataclass(schema):
        return []
    missing = dataclasses.MISSING
    return [
        f.name
        for f in dataclasses.fields(schema)
        if f.default is missing and f.default_factory is missing and f.metadata.get("yaml", True)
    ]


def _is_union(t) -> bool:
    return typing.get_origin(t) in (typing.Union, types.UnionType)


def _type_name(t) -> str:
    if _is_union(t):
        return " or ".join(_type_name(a) for a in typing.get_args(t) if a is not type(None))
    origin = typing.get_origin(t)
    if origin is list:
        return f"a list of {_type_name(typing.get_args(t)[0])}"
    if origin in (dict, typing.Mapping):
        return f"a mapping of names to {_type_name(typing.get_args(t)[1])}"
    return _SCALAR_NAMES.get(t) or f"a {getattr(t, '__name__', str(t))} mapping"


#: how a scalar type is named in messages ("expected int ..., got 'three'")
_SCALAR_NAMES = {
    float: "a number",
    int: "int (a whole number)",
    bool: "bool (true or false)",
    str: "str",
}
_BOOLS = {"true": True, "yes": True, "on": True, "false": False, "no": False, "off": False}


def _found(node) -> str:
    """What a node holds, briefly, for "got ..." in a message."""
    if isinstance(node, yaml.SequenceNode):
        return f"list of {len(node.value)} items"
    if isinstance(node, yaml.MappingNode):
        return f"mapping of {len(node.value)} keys"
    return brief(node.value)


def _is_null(node) -> bool:
    return isinstance(node, yaml.ScalarNode) and node.value in ("", "null", "~")


def _scalar(path: str, node, t):
    """The value of a scalar node as type ``t``, read from its text."""
    if not isinstance(node, yaml.ScalarNode):
        raise SchemaError(path, node, f"expected {_type_name(t)}, got {_found(node)}")
    v = node.value
    if t is not str and node.style in ("'", '"'):  # quoted: YAML says a string, whatever it reads
        raise SchemaError(path, node, f"expected {_type_name(t)}, got the string {brief(v)}")
    try:
        if t is bool:
            return _BOOLS[v.lower()]
        if t is int:
            return int(v)
        if t is float:
            return float(v.replace("_", ""))
        return v
    except (KeyError, ValueError):
        raise SchemaError(path, node, f"expected {_type_name(t)}, got {brief(v)}") from None


def _walk(path: str, node, t, opaque: tuple, build: bool):
    """Check ``node`` against type ``t`` (raising :class:`SchemaError`), and with
    ``build`` return its value as ``t``."""
    if _is_union(t):
        args = [a for a in typing.get_args(t) if a is not type(None)]
        if _is_null(node) and type(None) in typing.get_args(t):
            return None
        if len(args) > 1 and node.tag.startswith("!"):  # a variant named by its tag (!Rpy)
            tag = node.tag[1:]
            for a in args:
                if getattr(a, "__name__", "") == tag:
                    return _walk(path, node, a, opaque, build)
            raise SchemaError(
                path,
                node,
                f"unknown tag !{tag}; expected one of "
                f"{['!' + getattr(a, '__name__', str(a)) for a in args]}",
            )
        return _walk(path, node, args[0], opaque, build)
    origin = typing.get_origin(t)
    if origin is list:
        if not isinstance(node, yaml.SequenceNode):
            raise SchemaError(path, node, f"expected {_type_name(t)}, got {_found(node)}")
        (item,) = typing.get_args(t)
        values = [
            _walk(f"{path}[{i}]", sub, item, opaque, build) for i, sub in enumerate(node.value)
        ]
        return values if build else None
    if origin in (dict, typing.Mapping):
        if not isinstance(node, yaml.MappingNode):
            raise SchemaError(path, node, f"expected {_type_name(t)}, got {_found(node)}")
        _, value_t = typing.get_args(t)
        values = {
            k.value: _walk(f"{path}.{k.value}" if path else k.value, sub, value_t, opaque, build)
            for k, sub in node.value
        }
        return values if build else None
    if t in _SCALAR_NAMES:
        return _scalar(path, node, t)
    keys = _keys(t)
    if keys is None or t in opaque or str(t).startswith("numpy"):
        if build:
            raise TypeError(f"load_typed cannot build a {t!r} (key {path!r}); use Drake's loader")
        return None  # a type we do not look inside; its own loader checks it
    if not isinstance(node, yaml.MappingNode) and not _is_null(node):  # (null: no keys given)
        raise SchemaError(
            path, node, f"expected {_type_name(t)} with keys {sorted(keys)}, got {_found(node)}"
        )
    values = {}
    for k, sub in node.value if isinstance(node, yaml.MappingNode) else ():
        key = k.value
        sub_path = f"{path}.{key}" if path else key
        if key not in keys:
            raise SchemaError(
                sub_path, k, f"unknown key {brief(key)}; expected one of {sorted(keys)}"
            )
        values[key] = _walk(sub_path, sub, keys[key], opaque, build)
    for key in _required(t):
        if key not in values:
            raise SchemaError(f"{path}.{key}" if path else key, node, "missing (required)")
    return t(**values) if build else None


def check_schema(root, schema, *, opaque: tuple = ()) -> None:
    """Check a document's node graph (:func:`compose_yaml`) against ``schema``;
    raises :class:`SchemaError`.  Types in ``opaque``, numpy arrays and types
    without fields are not looked inside (Drake's loader checks them)."""
    _walk("", root, schema, tuple(opaque), build=False)


def build_typed(root, schema):
    """A ``schema`` (dataclass) instance from a document's node graph
    (:func:`compose_yaml`; keep it for the lines of later errors): checked
    against the schema and built, nested dataclasses and all.  Raises
    :class:`SchemaError`."""
    if root is None:
        raise SchemaError(
            "", None, f"empty; expected {_type_name(schema)} with keys {sorted(_keys(schema))}"
        )
    return _walk("", root, schema, (), build=True)


def load_typed(text: str, schema):
    """:func:`build_typed` of YAML text read safely (:func:`compose_yaml`).
    Raises :class:`YamlError` for text that is not YAML, :class:`SchemaError`
    for a document that does not fit."""
    return build_typed(compose_yaml(text), schema)
