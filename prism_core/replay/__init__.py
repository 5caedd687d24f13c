"""Replays: re-run one label's fallback rollout exactly and render it (MP4, GIF or a PNG strip).

``record`` re-runs the rollout through the labeling engine and checks it reproduces the label;
``render`` turns the recorded states into annotated frames; ``encode`` writes them out;
``mistakes`` picks the monitor's most confident mistakes to replay.
"""
