"""Prometheus metrics (prometheus_client), one registry per process role.

- ``api``: what the coordinator sees: HTTP request durations by route template and status, queue
  depths (Redis LLEN, O(1)), and cluster-wide totals read from the small ``campaign_counters``
  table at scrape time (never from ``labels``).
- ``worker``: what one labeling worker did: labels by outcome, rollouts, chunk durations, label
  latency. Each worker process serves its own registry on a port of its own
  (``prism worker --metrics-port P``: worker k of ``--processes N`` listens on P + k), so nothing
  is shared between processes or hosts and Prometheus sums across targets.
"""
