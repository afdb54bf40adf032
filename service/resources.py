"""The service's resources as the API shows them: a job (with its links) and the reference
library's problems and closed-loop cases."""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Any, Mapping

from problems import library


def iso(ts: float | None) -> str | None:
    if ts is None:
        return None
    return datetime.fromtimestamp(ts, timezone.utc).isoformat().replace("+00:00", "Z")


def links(job_id: str) -> dict[str, str]:
    base = f"/jobs/{job_id}"
    return {"self": base, "spec": f"{base}/spec", "solution": f"{base}/solution",
            "live_solution": f"{base}/solution?partial=true",
            "events": f"{base}/events", "log": f"{base}/log", "cancel": f"{base}/cancel",
            "viewer": f"{base}/viewer/", "delete": base}


def resource(job: Mapping[str, Any]) -> dict[str, Any]:
    """The job as the API shows it."""
    loop = job.get("closed_loop")
    return {
        "id": job["id"], "problem": job["problem"], "kind": "solve" if loop is None else "closed-loop",
        "source": job["source"], "status": job["status"], "priority": job["priority"],
        "parameters": job["parameters"], "options": job["options"] or {}, "closed_loop": loop,
        "warm_start": job.get("warm_start"),
        "created_at": iso(job["created_at"]), "updated_at": iso(job["updated_at"]),
        "started_at": iso(job["started_at"]), "finished_at": iso(job["finished_at"]),
        "attempts": job["attempts"], "cancel_requested": job["cancel_requested"],
        "progress": job["progress"] or {}, "result": job["result"], "error": job["error"],
        "links": {**links(job["id"]), **({"sweep": f"/sweeps/{job['sweep_id']}"} if job.get("sweep_id") else {})},
    }


def problem_summary(name: str, *, with_spec: bool = False) -> dict[str, Any]:
    spec = library.get(name)
    meta = spec.metadata
    out = {
        "name": name, "title": meta.title, "description": meta.description, "source": meta.source,
        "tags": list(meta.tags), "phases": [p.name for p in spec.phases],
        "parameters": {k: p.model_dump(mode="json", exclude_none=True) for k, p in spec.parameters.items()},
        "references": [r.model_dump(mode="json", exclude_none=True) for r in meta.references],
        "link": f"/problems/{name}",
    }
    if with_spec:
        out["spec"] = spec.model_dump(mode="json", by_alias=True, exclude_none=True)
    return out


def case_summary(name: str) -> dict[str, Any]:
    case = library.closed_loop_case(name)
    return {"name": name, **{k: case.get(k) for k in ("title", "description", "problem") if case.get(k)},
            **{k: case.get(k) or {} for k in ("parameters", "options", "closed_loop")}}
