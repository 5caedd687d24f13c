"""The stoppability monitor and what measures it: training, calibration, metrics, statistics."""
