"""/metrics' text (service.metrics, by prometheus_client) read back by prometheus_client's parser:
the names, labels and values of the hand-written text it replaced."""

from __future__ import annotations

from prometheus_client.parser import text_string_to_metric_families

from service.metrics import metrics_text


def _samples(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    return {(s.name, tuple(sorted(s.labels.items()))): s.value
            for family in text_string_to_metric_families(text) for s in family.samples}


def test_every_metric_with_its_labels_and_values():
    text = metrics_text({"queued": 3, "running": 1, "succeeded": 6}, ([(1.0, 2), (10.0, 5), (60.0, 6)], 6, 33.5),
                        {"workers": 2, "alive": 1}, {"streams": 4, "pollers": 2})
    got = _samples(text)
    assert got[("costate_jobs", (("state", "queued"),))] == 3 and got[("costate_jobs", (("state", "succeeded"),))] == 6
    assert got[("costate_queue_depth", ())] == 3
    assert [got[("costate_solve_duration_seconds_bucket", (("le", le),))] for le in ("1", "10", "60", "+Inf")] == \
        [2, 5, 6, 6]
    assert got[("costate_solve_duration_seconds_count", ())] == 6
    assert got[("costate_solve_duration_seconds_sum", ())] == 33.5
    assert got[("costate_workers", (("state", "alive"),))] == 1
    assert got[("costate_workers", (("state", "configured"),))] == 2
    assert got[("costate_event_streams", (("kind", "pollers"),))] == 2
    assert "# TYPE costate_solve_duration_seconds histogram" in text


def test_scrapes_are_independent():
    """Each scrape has a registry of its own: two apps in one process (the tests) never collide,
    and a state gone from the store is gone from the text."""
    first = metrics_text({"queued": 1, "failed": 2}, ([], 0, 0.0), {"workers": 1, "alive": 1})
    second = metrics_text({"queued": 0}, ([], 0, 0.0), {"workers": 1, "alive": 1})
    assert 'state="failed"' in first and 'state="failed"' not in second
    assert "costate_event_streams" not in second  # no stream counts given
