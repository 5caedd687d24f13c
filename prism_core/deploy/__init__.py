"""Deploying a monitor on the robot: observation layout, in-graph features, model card (see export.py)."""
