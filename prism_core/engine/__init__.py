"""The labeling engine: trajectories, domain randomization, fallback rollouts and their labels."""
