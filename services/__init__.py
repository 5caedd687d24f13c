"""Adapters around prism_core: SQL store, HTTP coordinator, RQ workers, trainer, embedded runtime."""
