"""pydantic's structural errors of a spec as issues at JSON paths, in words a spec author can act on."""

from __future__ import annotations

from types import UnionType
from typing import Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel, ValidationError

from . import expressions as ex
from . import spec as spec_module
from .issues import NOT_FINITE, TOO_LARGE, SpecIssue, format_path, kind_of, too_large
from .spec import Integral, Spec


def pydantic_issues(err: ValidationError) -> list[SpecIssue]:
    """pydantic's errors as issues at JSON paths, in words a spec author can act on.

    A value that fails a union (``float | str | Range``) fails once per branch; those
    reports are merged into one ("expected a number or an expression (text), got a list"),
    or dropped when one branch got further (``final: {lowr: 1}`` is a misspelt range, not
    a bad number).
    """
    raw = []
    for e in err.errors(include_url=False):
        loc, unions, _ = _walk(tuple(e["loc"]))
        raw.append((e, loc, unions))
    # Unions where some branch failed below the union's own path.
    deeper: set[tuple[Any, ...]] = set()
    for _, loc, unions in raw:
        for point, _tag in unions:
            if len(loc) > len(point):
                deeper.add(point)
    merged: dict[tuple[Any, ...], list[tuple[dict[str, Any], str]]] = {}
    out: list[SpecIssue | tuple[Any, ...]] = []
    for e, loc, unions in raw:
        at_union = [tag for point, tag in unions if point == loc]
        if at_union:
            if loc in deeper:
                continue  # another branch of this union got further: report that one
            if loc not in merged:
                merged[loc] = []
                out.append(loc)  # placeholder, keeps the document order
            merged[loc].append((e, at_union[-1]))
            continue
        out.append(SpecIssue(_render_path(loc, e), _message(e, loc, tuple(e["loc"]))))
    issues: list[SpecIssue] = []
    seen: set[tuple[str, str]] = set()
    for item in out:
        issue = item if isinstance(item, SpecIssue) else \
            SpecIssue(_render_path(item), _union_message(merged[item]))
        key = (issue.path, issue.message)
        if key not in seen:
            seen.add(key)
            issues.append(issue)
    return issues


def _walk(loc: tuple[Any, ...], root: Any = Spec) -> tuple[tuple[Any, ...], list[tuple[tuple[Any, ...], str]], Any]:
    """Follow a pydantic location through the model: the location without pydantic's
    union-branch and validator tags (a user's key that happens to be called ``float`` or
    ``Range`` stays), the (path, branch tag) of every union passed, and the type reached."""
    out: list[Any] = []
    unions: list[tuple[tuple[Any, ...], str]] = []
    t: Any = root
    for part in loc:
        t = _unwrap_optional(t)
        if isinstance(part, str) and part.startswith("function-"):
            continue
        if _is_union(t):
            branch = _branch(t, part)
            if branch is not None:
                unions.append((tuple(out), part))
                t = branch
                continue
        out.append(part)
        t = _child(t, part)
    return tuple(out), unions, _unwrap_optional(t)


def _model_at(raw_loc: tuple[Any, ...], root: Any = Spec) -> type[BaseModel] | None:
    """The model at a raw pydantic location (union tags pick the branch)."""
    t = _walk(raw_loc, root)[2]
    return t if isinstance(t, type) and issubclass(t, BaseModel) else None


def unknown_field(raw_loc: tuple[Any, ...], root: type[BaseModel] = Spec) -> str:
    """"unknown field" for pydantic's ``extra_forbidden`` at ``raw_loc`` in a ``root`` document,
    with a "did you mean" among the fields of the model it is in (``problm`` -> ``problem``)."""
    model = _model_at(tuple(raw_loc[:-1]), root)
    hint = ex.suggest(str(raw_loc[-1]), _field_names(model)) if model and raw_loc else ""
    return f"unknown field{hint}"


def _unwrap_optional(t: Any) -> Any:
    if _is_union(t):
        args = [a for a in get_args(t) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return t


def _is_union(t: Any) -> bool:
    return get_origin(t) in (Union, UnionType)


def _tag(t: Any) -> str:
    if get_origin(t) is Literal:
        return f"literal[{', '.join(repr(a) for a in get_args(t))}]"
    if get_origin(t) is list:
        return f"list[{_tag(get_args(t)[0])}]"
    return getattr(t, "__name__", str(t))


def _branch(t: Any, part: Any) -> Any:
    for arg in get_args(t):
        if isinstance(part, str) and _tag(arg) == part:
            return arg
    return None


def _child(t: Any, part: Any) -> Any:
    """The type found at ``part`` inside type ``t``, or None when unknown."""
    if t is None:
        return None
    origin = get_origin(t)
    if origin is list:
        return get_args(t)[0] if isinstance(part, int) else None
    if origin is dict:
        return get_args(t)[1]
    if isinstance(t, type) and issubclass(t, BaseModel):
        for name, info in t.model_fields.items():
            if part in (name, info.alias):
                return info.annotation
    return None


def _field_names(model: type[BaseModel]) -> list[str]:
    return [f.alias or name for name, f in model.model_fields.items()]


_BRANCH_WORDS = {"float": "a number", "str": "an expression (text)", "list[str]": "a list of names",
                 "list[float]": "a list of numbers"}


def _branch_words(tag: str) -> str:
    if tag in _BRANCH_WORDS:
        return _BRANCH_WORDS[tag]
    if tag.startswith("literal["):
        return tag[len("literal["):-1]
    model = getattr(spec_module, tag, None)
    if isinstance(model, type) and issubclass(model, BaseModel):
        return f"a mapping ({', '.join(_field_names(model))})"
    return tag


def _union_message(errors: list[tuple[dict[str, Any], str]]) -> str:
    if too_large(errors[0][0].get("input")):
        return TOO_LARGE
    for e, _ in errors:
        if e["type"] == "finite_number":  # NaN or infinity where a number belongs
            return NOT_FINITE
    words = []
    for _, tag in errors:
        w = _branch_words(tag)
        if w not in words:
            words.append(w)
    alternatives = words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]
    return f"expected {alternatives}, got {kind_of(errors[0][0].get('input'))}"


def _message(e: dict[str, Any], loc: tuple[Any, ...], raw_loc: tuple[Any, ...]) -> str:
    kind, msg = e["type"], e["msg"]
    if raw_loc and raw_loc[-1] == "[key]" or kind == "invalid_key":
        key = e.get("input")
        yaml = " (YAML reads yes/no/on/off/true/false as booleans: quote the name)" \
            if isinstance(key, bool) else ""
        return f"names (mapping keys) must be text, got {kind_of(key)}{yaml}"
    if kind == "extra_forbidden":
        return unknown_field(raw_loc)
    if kind == "finite_number":
        return NOT_FINITE
    if too_large(e.get("input")):
        return TOO_LARGE
    if kind == "model_type":
        model = _model_at(raw_loc)
        fields = f" ({', '.join(_field_names(model))})" if model else ""
        text = "an expression (text) or " if model is Integral else ""
        return f"expected {text}a mapping{fields}, got {kind_of(e.get('input'))}"
    if kind.endswith("_type") or kind.endswith("_parsing"):
        return f"{msg}, got {kind_of(e.get('input'))}"
    if kind == "value_error" and msg.startswith("Value error, "):
        return msg[len("Value error, "):]
    return msg


def _render_path(loc: tuple[Any, ...], e: dict[str, Any] | None = None) -> str:
    # A mapping key that is not text (YAML's `1: 2` or `on: 1`): the key as written in the
    # document, not as a list index.
    if e is not None and e["type"] == "invalid_key":
        return _join(format_path(loc[:-1]), repr(e.get("input")))
    if loc and loc[-1] == "[key]":
        return _join(format_path(loc[:-2]), repr(e.get("input") if e is not None else loc[-2]))
    return format_path(loc)


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key
