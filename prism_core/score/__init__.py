"""Scoring robot logs with a monitor: V̂ and the decision along a log, as MCAP and PNG."""
