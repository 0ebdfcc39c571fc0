"""The one YAML reader of the package: data only, with a bound on what aliases may expand to.

PyYAML's ``safe_load`` builds an alias tree such as ``a1: &a1 [*a0, *a0, ...]`` nine levels deep in a
few milliseconds, because every alias shares its anchor's object; the code that then walks the
result (a copy, a check, a print) visits each of the 9**9 shared leaves and never returns. The reader
here counts the nodes a document expands to, aliases included, before anything is constructed, and
refuses one of more than :data:`MAX_YAML_NODES` nodes, nested deeper than :data:`MAX_YAML_DEPTH`, or
one that contains itself, with a one-line ``ValueError`` naming the file. Setting files, barrier maps,
zoo configurations and run files are all read through :func:`read_yaml`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

#: Most nodes (scalars, sequences, mappings) a YAML document may expand to, aliases counted each time
#: they are used: far above any setting, barrier map or configuration, far below a hang.
MAX_YAML_NODES = 100_000

#: Deepest nesting of sequences and mappings a YAML document may have.
MAX_YAML_DEPTH = 100


class YamlSizeError(yaml.YAMLError):
    """A document expanding beyond :data:`MAX_YAML_NODES` nodes, nested deeper than
    :data:`MAX_YAML_DEPTH`, or containing itself."""


def _children(node: yaml.Node) -> list[yaml.Node]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [part for pair in node.value for part in pair]
    return []


def expanded_size(root: yaml.Node, limit: int = MAX_YAML_NODES) -> int:
    """How many nodes ``root`` expands to, each use of an alias counted in full.

    Each distinct node is visited once (sizes are remembered), so the count costs time in proportion to
    the file, not to its expansion.

    :param root: a composed node
    :param limit: the most nodes allowed
    :return: the expanded node count, at most ``limit``
    :raises YamlSizeError: more than ``limit`` nodes, or a node that contains itself
    """
    sizes: dict[int, int] = {}
    open_nodes: set[int] = set()  # nodes whose children are being counted: their ancestors' path
    stack: list[tuple[yaml.Node, bool]] = [(root, False)]
    while stack:
        node, children_done = stack.pop()
        key = id(node)
        if children_done:
            open_nodes.discard(key)
            size = 1 + sum(sizes[id(child)] for child in _children(node))
            if size > limit:
                raise YamlSizeError(
                    f"its aliases expand to more than {limit} nodes (line {node.start_mark.line + 1})"
                )
            sizes[key] = size
            continue
        if key in sizes:
            continue
        if key in open_nodes:
            line = node.start_mark.line + 1
            raise YamlSizeError(f"an alias at line {line} refers to a node that contains it")
        open_nodes.add(key)
        stack.append((node, True))
        stack.extend((child, False) for child in _children(node))
    return sizes[id(root)]


class BoundedSafeLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses documents expanding beyond :data:`MAX_YAML_NODES` nodes or
    nested deeper than :data:`MAX_YAML_DEPTH`.

    Subclass it to add constructors (as the run-file reader of the zoo does); the bounds stay.
    """

    depth = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        self.depth += 1
        try:
            if self.depth > MAX_YAML_DEPTH:
                line = self.peek_event().start_mark.line + 1
                raise YamlSizeError(f"it is nested deeper than {MAX_YAML_DEPTH} levels (line {line})")
            node = super().compose_node(parent, index)
            assert node is not None  # composing an event's node never gives None
            return node
        finally:
            self.depth -= 1

    def construct_document(self, node: yaml.Node) -> Any:
        expanded_size(node)
        return super().construct_document(node)


def read_yaml(path: str | Path, loader: type[BoundedSafeLoader] = BoundedSafeLoader) -> Any:
    """The content of a YAML file, read as data.

    :param path: the file
    :param loader: :class:`BoundedSafeLoader` or a subclass of it
    :return: what the file holds (``None`` for an empty file)
    :raises ValueError: one line naming the file, for a directory, an unreadable file, YAML that does
        not parse, a tag that is not plain data (``!!python/...``), or an alias bomb
    """
    if not issubclass(loader, BoundedSafeLoader):
        raise TypeError(f"loader must be a subclass of BoundedSafeLoader, got {loader!r}")
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a directory, not a YAML file")
    try:
        with path.open(encoding="utf-8") as f:
            reader = loader(f)  # a SafeLoader subclass: data only (what yaml.safe_load does)
            try:
                return reader.get_single_data()
            finally:
                reader.dispose()
    except FileNotFoundError:
        raise ValueError(f"{path} does not exist") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not a UTF-8 text file") from None
    except YamlSizeError as error:
        raise ValueError(f"{path} is refused: {error}") from None
    except yaml.constructor.ConstructorError as error:
        mark = error.problem_mark
        where = "" if mark is None else f" at line {mark.line + 1}"
        problem = str(error.problem).replace("could not determine a constructor for the tag ", "tag ")
        problem = problem.replace("'tag:yaml.org,2002:", "'!!")
        raise ValueError(
            f"{path}: refused {problem}{where}; YAML files are read as data only "
            "(a !!python/... tag could run code)"
        ) from None
    except yaml.YAMLError as error:
        raise ValueError(f"{path} is not valid YAML: {' '.join(str(error).split())}") from None
