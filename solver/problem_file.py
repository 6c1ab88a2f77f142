"""Reading the project's input files (problems, synthesis specs, campaigns) and naming the field of
every error: a file to plain data to a validated model (:func:`load_document`,
:func:`validate_document`), strict YAML and JSON parsing (malformed text and duplicate keys are a
:class:`~solver.errors.ProblemError` with the line and column), and pydantic's validation errors
translated into ``[{"loc": "robot.anchors[2]", "msg": ...}]`` (the validators' own errors,
:class:`InvalidFields`, unwrapped). The problem model itself is solver/problem.py.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from solver.errors import ProblemError

# --- reading a file ----------------------------------------------------------------------------------
M = TypeVar("M", bound=BaseModel)


def load_document(path: str | Path) -> Any:
    """Plain data of a YAML or JSON file (by its name, :func:`format_of`); a file that cannot be
    read or parsed is a ProblemError naming it."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ProblemError.single(f"cannot read file: {reason}", path=str(path)) from None
    return parse_document(text, format_of(path), str(path))


def validate_document(
    model: type[M],
    data: Any,
    path: str | None,
    keys: str,
    errors: Callable[[ValidationError, type[BaseModel]], list[dict[str, str]]] | None = None,
) -> M:
    """``model`` validated from plain data whose top level is a mapping with ``keys`` (named when
    it is not one); every failure becomes one ProblemError naming each field (``errors``:
    :func:`field_errors` unless given)."""
    if not isinstance(data, Mapping):
        got = "nothing (empty document)" if data is None else type(data).__name__
        raise ProblemError.single(f"expected a mapping with keys {keys} at the top level, got {got}", path=path)
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        raise ProblemError((errors or field_errors)(exc, model), path) from None


# --- parsing: malformed text and duplicate keys become ProblemErrors with line and column ---------
def format_of(path: str | Path) -> Literal["yaml", "json"]:
    """JSON for a .json file, YAML (of which JSON is a subset) for anything else."""
    return "json" if Path(path).suffix.lower() == ".json" else "yaml"


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate keys (PyYAML silently keeps the last one)."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    seen: set = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if not isinstance(key, (str, int, float, bool)):
            continue  # unhashable keys are reported by construct_mapping itself
        if key in seen:
            raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _json_pairs(pairs: list[tuple[str, Any]]) -> dict:
    out: dict = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"duplicate key {k!r}")
        out[k] = v
    return out


def parse_document(text: str, fmt: str, path: str | None) -> Any:
    """Plain data from YAML or JSON text; malformed text and duplicate keys are a ProblemError with
    the line and column (the strict readers of every file the project reads: problems, specs,
    campaigns)."""
    if fmt == "json":
        try:
            return json.loads(text, object_pairs_hook=_json_pairs)
        except json.JSONDecodeError as exc:
            msg = f"malformed JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
        except ValueError as exc:
            msg = f"malformed JSON: {exc}"
        raise ProblemError.single(msg, path=path)
    if fmt != "yaml":
        raise ValueError(f"fmt must be 'yaml' or 'json', got {fmt!r}")
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 (a SafeLoader subclass)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        what = exc.problem or exc.context or "syntax error"
        raise ProblemError.single(f"malformed YAML{where}: {what}", path=path) from None
    except yaml.YAMLError as exc:
        raise ProblemError.single(f"malformed YAML: {exc}", path=path) from None


# --- pydantic errors -> {"loc", "msg"} ------------------------------------------------------------
#: The tags of the number-or-list union (``ScalarOrList`` in solver/problem.py): pydantic puts the
#: tag in an error's location, which names the field without it.
UNION_TAGS = ("scalar", "list")


class InvalidFields(ValueError):
    """Raised by model validators (solver/problem.py's and synthesis.spec's) with locs relative to
    the model; unwrapped by :func:`field_errors`."""

    def __init__(self, errors: list[tuple[str, str]]):
        super().__init__("; ".join(f"{loc}: {msg}" for loc, msg in errors))
        self.errors = errors


def check_fields(errors: list[tuple[str, str]]) -> None:
    """Raise :class:`InvalidFields` when a validator found errors ``(loc, msg)``."""
    if errors:
        raise InvalidFields(errors)


def _loc(parts: Sequence[Any]) -> str:
    out = ""
    for i, p in enumerate(parts):
        if isinstance(p, int):
            out += f"[{p}]"
        elif p in UNION_TAGS and i > 0 and isinstance(parts[i - 1], str):
            continue  # the discriminator's tag of a number-or-list field
        else:
            out += f".{p}" if out else str(p)
    return out


def _allowed_keys(root: type[BaseModel], parts: Sequence[Any]) -> list[str]:
    model: Any = root
    for p in parts:
        if isinstance(p, int):
            continue
        field = model.model_fields.get(p)
        ann = getattr(field, "annotation", None)
        args = getattr(ann, "__args__", ())  # list[Model] and Model | None
        ann = next((a for a in (ann, *args) if isinstance(a, type) and issubclass(a, BaseModel)), None)
        if ann is None:
            return []
        model = ann
    return list(model.model_fields)


def field_errors(exc: ValidationError, root: type[BaseModel]) -> list[dict[str, str]]:
    """Pydantic's errors of ``root`` as ``[{"loc": "robot.anchors[2]", "msg": ...}]``: our
    validators' :class:`InvalidFields` unwrapped, unknown keys with the allowed ones, no URLs."""
    out = []
    for e in exc.errors(include_url=False):
        parts, kind = e["loc"], e["type"]
        inner = (e.get("ctx") or {}).get("error")
        if isinstance(inner, InvalidFields):
            prefix = _loc(parts)
            out += [{"loc": f"{prefix}.{loc}" if prefix else loc, "msg": msg} for loc, msg in inner.errors]
            continue
        msg = e["msg"]
        if kind == "extra_forbidden":
            allowed = _allowed_keys(root, parts[:-1])
            msg = "unknown key" + (f" (allowed: {', '.join(allowed)})" if allowed else "")
        elif kind == "missing":
            msg = "required key missing"
        elif kind == "finite_number":
            msg = f"must be a finite number, got {e.get('input')!r}"
        elif kind == "value_error":
            msg = msg.removeprefix("Value error, ")
        out.append({"loc": _loc(parts), "msg": msg})
    return out
