"""Literal-only parsing of values typed on the command line or held in configuration files.

``-params``, ``--env-kwargs`` and the ``policy_kwargs`` strings of rl_zoo3 configuration files used to
go through Python's ``eval``, so a value could run any code. :func:`parse_literal` accepts only data:

- numbers (``5e-4``, ``-3``), strings in quotes, ``True`` / ``False`` / ``None``;
- lists, tuples and dicts of those, and ``dict(key=value, ...)`` with keyword arguments;
- the names of :data:`NAMES` (activation functions and optimizers, as rl_zoo3's files spell them:
  ``nn.ReLU``, ``th.optim.Adam``, ``RMSpropTFLike``, ...), which stand for those classes.

Anything else (a call, an attribute of another name, an operator, a comprehension) is refused with a
:class:`LiteralError` naming the field.
"""

from __future__ import annotations

import ast
import importlib
from typing import Any

__all__ = ["NAMES", "LiteralError", "allowed_class_paths", "parse_literal", "resolve_name"]

_ACTIVATIONS = ("ReLU", "Tanh", "ELU", "LeakyReLU", "SiLU", "GELU", "Sigmoid", "Softplus", "Mish", "Identity")
_OPTIMIZERS = ("Adam", "AdamW", "RMSprop", "SGD", "Adagrad", "Adamax", "NAdam", "RAdam")

#: The names a value may use, as written in rl_zoo3 configuration files -> (module, attribute).
NAMES: dict[str, tuple[str, str]] = {
    **{f"{prefix}{name}": ("torch.nn", name) for name in _ACTIVATIONS for prefix in ("nn.", "th.nn.")},
    **{
        f"{prefix}{name}": ("torch.optim", name) for name in _OPTIMIZERS for prefix in ("optim.", "th.optim.")
    },
    "RMSpropTFLike": ("stable_baselines3.common.sb2_compat.rmsprop_tf_like", "RMSpropTFLike"),
}


class LiteralError(ValueError):
    """A value that is not a literal; the message names the field and what is allowed."""


def _allowed_text() -> str:
    examples = ", ".join(sorted(name for name in NAMES if not name.startswith("th.")))
    return (
        "numbers, quoted strings, True/False/None, lists, tuples, dicts, dict(key=value) and the names "
        f"{examples}"
    )


def resolve_name(name: str) -> Any:
    """The class a name of :data:`NAMES` stands for (imported on first use).

    :param name: a key of :data:`NAMES`, e.g. ``"nn.ReLU"``
    :return: the class
    :raises LiteralError: for any other name
    """
    if name not in NAMES:
        raise LiteralError(f"name {name!r} is not allowed; allowed: {_allowed_text()}")
    module, attribute = NAMES[name]
    return getattr(importlib.import_module(module), attribute)


def allowed_class_paths() -> frozenset[str]:
    """``module.qualname`` of every class of :data:`NAMES` (what YAML's ``!!python/name:`` writes)."""
    paths = set()
    for name in NAMES:
        cls = resolve_name(name)
        paths.add(f"{cls.__module__}.{cls.__qualname__}")
    return frozenset(paths)


def _dotted(node: ast.expr) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return None if base is None else f"{base}.{node.attr}"
    return None


def _value(node: ast.expr) -> Any:
    # Walk the expression tree, building the value; any node kind not listed is refused.
    if isinstance(node, ast.Constant) and not isinstance(node.value, bytes):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        number = node.operand.value if isinstance(node.operand, ast.Constant) else None
        if type(number) in (int, float):
            assert isinstance(number, int | float)
            return -number if isinstance(node.op, ast.USub) else number
    if isinstance(node, ast.List):
        return [_value(item) for item in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(_value(item) for item in node.elts)
    if isinstance(node, ast.Dict):
        if any(key is None for key in node.keys):
            raise LiteralError("'**' inside a dict is not allowed")
        return {_value(key): _value(value) for key, value in zip(node.keys, node.values, strict=True)}  # type: ignore[arg-type]
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
        if node.args or any(keyword.arg is None for keyword in node.keywords):
            raise LiteralError("dict(...) takes keyword arguments only (dict(key=value, ...))")
        return {keyword.arg: _value(keyword.value) for keyword in node.keywords}
    dotted = _dotted(node)
    if dotted is not None:
        return resolve_name(dotted)
    raise LiteralError(f"{ast.unparse(node)!r} is not a literal; allowed: {_allowed_text()}")


def parse_literal(text: str, field: str) -> Any:
    """The value ``text`` writes, refusing anything that is not data.

    :param text: e.g. ``"5e-4"``, ``"'summer'"``, ``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``
    :param field: what the value is for (a flag and key), named in the error
    :return: the value
    :raises LiteralError: naming ``field`` if ``text`` is not a literal
    """
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as error:
        raise LiteralError(
            f"{field}: {text!r} is not a literal ({error.msg}); allowed: {_allowed_text()}"
        ) from None
    try:
        return _value(tree.body)
    except LiteralError as error:
        hint = ""
        if isinstance(tree.body, ast.Name):
            hint = f" (a string needs quotes: '{text.strip()}')"
        raise LiteralError(f"{field}: {error}{hint}") from None
    except (TypeError, RecursionError) as error:  # unhashable dict key, absurd nesting
        raise LiteralError(f"{field}: {text!r} is not a literal ({error})") from None
