"""The service's Prometheus metrics: jobs by state, queue depth, solve durations, workers, event
streams - rendered by prometheus_client.

The numbers live in the store (shared by every API process and worker), so they are read at scrape
time and handed to a collector (prometheus_client's pattern for values kept elsewhere), in a
registry of this scrape's own: nothing is registered process-wide, so several apps in one process
(the tests) never collide.  The names are those of the hand-written text this replaced; values
are written as prometheus_client writes them (``costate_jobs{state="queued"} 3.0``).
"""

from __future__ import annotations

from typing import Any, Iterator, Mapping

from prometheus_client import CollectorRegistry, generate_latest
from prometheus_client.core import GaugeMetricFamily, HistogramMetricFamily, Metric
from prometheus_client.registry import Collector


class _Snapshot(Collector):
    """One scrape's numbers as metric families."""

    def __init__(self, counts: Mapping[str, int], histogram: tuple[list[tuple[float, int]], int, float],
                 executor_status: Mapping[str, Any], streams: Mapping[str, int] | None):
        self.counts, self.histogram, self.executor_status, self.streams = counts, histogram, executor_status, streams

    def collect(self) -> Iterator[Metric]:
        jobs = GaugeMetricFamily("costate_jobs", "Jobs in the store by state.", labels=["state"])
        for state, n in self.counts.items():
            jobs.add_metric([state], n)
        yield jobs
        yield GaugeMetricFamily("costate_queue_depth", "Jobs waiting for a worker.", value=self.counts.get("queued", 0))
        buckets, count, total = self.histogram  # cumulative bucket counts (Store.duration_histogram)
        yield HistogramMetricFamily("costate_solve_duration_seconds", "Wall time of finished runs (claim to end).",
                                    buckets=[(f"{b:g}", n) for b, n in buckets] + [("+Inf", count)], sum_value=total)
        workers = GaugeMetricFamily("costate_workers", "Worker processes configured and alive.", labels=["state"])
        workers.add_metric(["configured"], self.executor_status.get("workers", 0))
        workers.add_metric(["alive"], self.executor_status.get("alive", 0))
        yield workers
        if self.streams is not None:
            streams = GaugeMetricFamily("costate_event_streams", "Open Server-Sent Event streams, and the pollers "
                                        "feeding them (one per followed job).", labels=["kind"])
            streams.add_metric(["streams"], self.streams.get("streams", 0))
            streams.add_metric(["pollers"], self.streams.get("pollers", 0))
            yield streams


def metrics_text(counts: Mapping[str, int], histogram: tuple[list[tuple[float, int]], int, float],
                 executor_status: Mapping[str, Any], streams: Mapping[str, int] | None = None) -> str:
    """The Prometheus text exposition of one scrape's numbers."""
    registry = CollectorRegistry(auto_describe=False)
    registry.register(_Snapshot(counts, histogram, executor_status, streams))
    return generate_latest(registry).decode("utf-8")
