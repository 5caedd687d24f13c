"""Import command modules that exist; a module that exists but fails to import still raises."""

import importlib
import importlib.util


def import_present(*names: str) -> None:
    for name in names:
        try:
            spec = importlib.util.find_spec(name)
        except ModuleNotFoundError:  # a parent package is absent
            spec = None
        if spec is not None:
            importlib.import_module(name)
