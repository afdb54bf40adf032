"""The spec's JSON Schema, generated from its pydantic models (:class:`problems.spec.Spec`):
published at ``GET /schema/spec.json`` for editors and code generators, and in the OpenAPI
document as ``components/schemas/Spec`` (which ``JobRequest.spec``, ``SweepRequest.spec`` and
``ProblemDetail.spec`` name).

The schema checks a spec's shape only.  A request's spec is still a plain mapping when the API
reads it: :func:`problems.validate` checks shape and meaning in one pass and names every
problem's path (and an expression's column), where pydantic's 422 would stop at the shape.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from problems.spec import Spec

PATH = "/schema/spec.json"
DIALECT = "https://json-schema.org/draft/2020-12/schema"


@lru_cache(maxsize=1)
def spec_schema() -> dict[str, Any]:
    """The standalone document (its definitions under ``$defs``)."""
    schema = Spec.model_json_schema(ref_template="#/$defs/{model}")
    return {"$schema": DIALECT, "title": "costate problem spec", **schema}


def openapi_components() -> dict[str, dict[str, Any]]:
    """``Spec`` and its definitions as OpenAPI components (references rewritten to them)."""
    schema = Spec.model_json_schema(ref_template="#/components/schemas/{model}")
    out = dict(schema.pop("$defs", {}))
    out["Spec"] = schema
    return out


def add_to_openapi(components: dict[str, Any]) -> None:
    """Put the spec's schemas into an OpenAPI document's ``components/schemas``; a name already
    there with another schema is a mistake to see at once, not a silently wrong reference."""
    for name, sub in openapi_components().items():
        if name in components and components[name] != sub:
            raise RuntimeError(f"OpenAPI component '{name}' is both the spec's and another model's")
        components[name] = sub
