"""Reuse of built models and NLPs across solves of the same structure.

Derivative generation dominates a first solve; everything that only changes
numbers (parameter values, bounds, boundary values, guesses, mesh fractions,
scales) is an NLP parameter or a bound, so a solve that differs only in those
finds its NLP here.  The key is the spec with those numeric fields removed.

A process that forks solve processes (the service's fork server) may hold built
models for the solves it forks: :func:`recipes` says what a solve built (to be
built again there from the spec), :func:`scope` keeps the models of one scope
(the service's tenant) from ever serving another's solve, :func:`forget` drops
one structure, and :data:`stats` counts what was built and what reused.
"""

from __future__ import annotations

import hashlib
import json
from collections import OrderedDict
from typing import Any

from problems.spec import Spec

from .model import Model, Relaxation, build_model
from .transcription import Transcription

#: Spec fields that only hold numbers handed to the NLP at solve time.
NUMERIC_FIELDS = {"lower", "upper", "initial", "final", "guess", "equals", "default", "t0", "tf",
                  "scale", "tolerance", "metadata", "view", "options", "mesh", "description", "unit",
                  "choices", "title", "labels"}
MAX_MODELS = 16
MAX_TRANSCRIPTIONS = 48

_models: OrderedDict[tuple[str, str, str], Model] = OrderedDict()
_transcriptions: OrderedDict[tuple[int, tuple], Transcription] = OrderedDict()
#: the scope of the models looked up now (part of their key): "" unless :func:`set_scope` says otherwise
_scope = ""
#: what was built and what found here, since the process began (a forked solve: since its fork)
stats = {"models_built": 0, "models_reused": 0, "transcriptions_built": 0, "transcriptions_reused": 0}


def spec_hash(spec: Spec) -> str:
    text = json.dumps(spec.model_dump(mode="json", by_alias=True), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


#: Spec fields that map names (chosen by the user) to items: a name there is never a field to strip
#: (a table, constant or state called 'scale' or 'guess' keeps its data in the key).
NAME_MAPS = {"tables", "constants", "parameters", "static_parameters", "expressions", "models", "states",
             "controls", "dynamics", "path", "integrals", "events"}


def _strip(node: Any, names: bool = False) -> Any:
    if isinstance(node, dict):
        if names:
            return {k: _strip(v) for k, v in node.items()}
        return {k: _strip(v, k in NAME_MAPS) for k, v in node.items() if k not in NUMERIC_FIELDS}
    if isinstance(node, list):
        return [_strip(v) for v in node]
    return node


def structure_key(spec: Spec) -> str:
    data = _strip(spec.model_dump(mode="json", by_alias=True))
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def scope() -> str:
    """The scope models are looked up in now (:func:`set_scope`)."""
    return _scope


def set_scope(name: str) -> None:
    """Look models up in this scope from now on (a solve process sets its tenant's before solving)."""
    global _scope
    _scope = name


def model(spec: Spec, relaxation: Relaxation) -> Model:
    key = (_scope, structure_key(spec), relaxation)
    m = _models.get(key)
    if m is None:
        m = build_model(spec, relaxation)
        _models[key] = m
        stats["models_built"] += 1
        while len(_models) > MAX_MODELS:
            _forget_model(_models.popitem(last=False)[1])
    else:
        _models.move_to_end(key)
        stats["models_reused"] += 1
        m.spec = spec  # bounds and guesses are read from the newest spec
    return m


def transcription(m: Model, degrees: list[list[int]], regularization: float = 0.0) -> Transcription:
    """The NLP of ``m`` on meshes of these per-phase degrees, with this control regularization
    (IPOPT instances per option set inside)."""
    key = (id(m), tuple(tuple(d) for d in degrees), float(regularization))
    tr = _transcriptions.get(key)
    if tr is None:
        tr = Transcription(m, degrees, regularization)
        _transcriptions[key] = tr
        stats["transcriptions_built"] += 1
        while len(_transcriptions) > MAX_TRANSCRIPTIONS:
            _transcriptions.popitem(last=False)
    else:
        _transcriptions.move_to_end(key)
        stats["transcriptions_reused"] += 1
    return tr


def _forget_model(m: Model) -> None:
    for key in [k for k in _transcriptions if k[0] == id(m)]:
        del _transcriptions[key]


def held() -> list[tuple[str, str, str]]:
    """The keys (scope, structure, relaxation) of the models held, oldest first."""
    return list(_models)


def forget(key: tuple[str, str, str]) -> None:
    """Drop one model and its NLPs (a bound on what a process holds)."""
    m = _models.pop(key, None)
    if m is not None:
        _forget_model(m)


def recipes() -> list[dict[str, Any]]:
    """The models of the current scope and their NLPs, as plain data another process can
    build again with :func:`build_recipe`: each model's spec and relaxation, and per NLP its
    meshes' degrees, regularization and IPOPT option sets."""
    out = []
    for key, m in _models.items():
        if key[0] != _scope:
            continue
        nlps = [{"degrees": [list(d) for d in k[1]], "regularization": k[2], "ipopt": list(tr._solvers)}
                for k, tr in _transcriptions.items() if k[0] == id(m)]
        out.append({"scope": key[0], "relaxation": key[2], "spec": m.spec.model_dump(mode="json", by_alias=True),
                    "nlps": nlps})
    return out


def build_recipe(recipe: dict[str, Any]) -> tuple[str, str, str]:
    """Build what :func:`recipes` described (its spec validated again); the model's key."""
    from problems import validate

    spec = validate(recipe["spec"])
    set_scope(str(recipe.get("scope", "")))
    try:
        m = model(spec, recipe["relaxation"])
        for nlp in recipe.get("nlps", []):
            tr = transcription(m, nlp["degrees"], float(nlp.get("regularization", 0.0)))
            for option_set in nlp.get("ipopt", []):
                watch = option_set.endswith(" watch")
                tr.prepare(json.loads(option_set[:-len(" watch")] if watch else option_set), watch=watch)
        return (_scope, structure_key(spec), recipe["relaxation"])
    finally:
        set_scope("")


def clear() -> None:
    _models.clear()
    _transcriptions.clear()
