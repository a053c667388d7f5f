"""Command-line flags built from the config dataclasses of :mod:`ssrl_core.config`.

One ``--flag`` per field, nested settings as dotted flags (``--teacher.alpha``,
``--mbts.dynamics.members``), each with its field docstring as help and its true
default under every ``--scale`` (per family where a budget differs).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
from typing import Any

SCALES = ("smoke", "bench", "paper")


def _docs(cls: type) -> dict[str, str]:
    """Field docstrings of a dataclass (the string literal under each field)."""
    body = ast.parse(inspect.getsource(cls)).body[0].body  # type: ignore[attr-defined]
    return {node.target.id: " ".join(str(nxt.value.value).split())  # type: ignore[union-attr]
            for node, nxt in zip(body, body[1:])
            if isinstance(node, ast.AnnAssign) and isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)}


def _get(cfg: Any, path: tuple[str, ...]) -> Any:
    for name in path:
        cfg = getattr(cfg, name)
    return cfg


def _text(value: Any) -> str:
    if isinstance(value, tuple):
        return ",".join(map(str, value))
    return f"{value:g}" if isinstance(value, float) else str(value)


def scale_defaults(cls: type, path: tuple[str, ...]) -> str:
    """The true default of one (nested) field under each scale, e.g. ``bench 10000 (smoke 120, paper 150000)``."""
    from ssrl_core.tasks import FAMILIES

    per_family = "family" in inspect.signature(cls.for_scale).parameters and path != ("family",)
    shown = {}
    for scale in SCALES:
        if per_family:
            values = {family: _text(_get(cls.for_scale(scale, family=family), path)) for family in FAMILIES}
            shown[scale] = (next(iter(values.values())) if len(set(values.values())) == 1
                            else ", ".join(f"{f} {v}" for f, v in values.items()))
        else:
            shown[scale] = _text(_get(cls.for_scale(scale), path))
    if len(set(shown.values())) == 1:
        return shown["bench"]
    return f"bench {shown['bench']} (smoke {shown['smoke']}, paper {shown['paper']})"


def parse_bool(text: str) -> bool:
    """``true``/``false`` (also 1/0, yes/no) for a boolean field."""
    if text.lower() in ("1", "true", "yes"):
        return True
    if text.lower() in ("0", "false", "no"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def parse_sizes(text: str) -> tuple[int, ...]:
    """``256,256`` for a tuple of layer sizes."""
    try:
        sizes = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise argparse.ArgumentTypeError(f"layer sizes must be >= 1, got {text!r}")
    return sizes


_PARSERS = {"int": int, "float": float, "str": str, "bool": parse_bool, "tuple[int, ...]": parse_sizes}


def _leaves(cls: type, prefix: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], dataclasses.Field, str]]:
    """(path, field, docstring) of every non-dataclass field, nested ones included."""
    docs, out = _docs(cls), []
    sample = cls()
    for f in dataclasses.fields(cls):
        value = getattr(sample, f.name)
        if dataclasses.is_dataclass(value):
            out += _leaves(type(value), prefix + (f.name,))
        else:
            out.append((prefix + (f.name,), f, docs.get(f.name, "")))
    return out


def _flag(path: tuple[str, ...]) -> str:
    return "--" + ".".join(name.replace("_", "-") for name in path)


def add_config_args(parser: argparse.ArgumentParser, cls: type) -> None:
    """One flag per (nested) field of ``cls``: its docstring and its default under each ``--scale``."""
    for path, f, doc in _leaves(cls):
        parse = _PARSERS.get(str(f.type), str)
        text = f"{doc} (default: {scale_defaults(cls, path)})".replace("%", "%%")
        parser.add_argument(_flag(path), dest=".".join(path), type=parse, default=None, help=text)


def overrides(args: argparse.Namespace, cls: type) -> dict[str, Any]:
    """The fields set on the command line, nested ones as ``{"mbts": {"iterations": 3}}``."""
    out: dict[str, Any] = {}
    for path, _, _ in _leaves(cls):
        value = getattr(args, ".".join(path), None)
        if value is not None:
            node = out
            for name in path[:-1]:
                node = node.setdefault(name, {})
            node[path[-1]] = value
    return out


def apply(cfg: Any, changes: dict[str, Any]) -> Any:
    """``cfg`` with ``changes`` (from :func:`overrides`) replaced, nested dataclasses included."""
    return dataclasses.replace(cfg, **{name: apply(getattr(cfg, name), value) if isinstance(value, dict) else value
                                       for name, value in changes.items()})
