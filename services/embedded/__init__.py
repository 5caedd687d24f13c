"""The embedded runtime: a whole campaign on one machine (SQLite + local worker processes).

It hosts the same prism_core campaign planner and labeling engine the distributed services run;
only the plumbing differs (a process pool instead of RQ, one SQLite file instead of PostgreSQL).
"""
