"""Which of a Cython pure-Python-mode kernel's two modules runs.

A kernel is one ``.py`` file (``propagators.py``); pip compiles the same file to C as a
module of its own beside it (``_propagators``, ``setup.py``). The ``.py`` asks
:func:`twin` for the compiled module and, where there is one, binds its classes or
functions in place of its own.
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

# every kernel's Python, compiled or not: for tests and to rule the kernels out
PURE_PYTHON = os.environ.get("MAVKIN_PURE_PYTHON") == "1"


def twin(name: str, compiled: bool) -> ModuleType | None:
    """``mavkin.kinematics.<name>``, the caller's file compiled, when the caller runs as
    Python (``compiled`` is its ``cython.compiled``) and pip built it; else None. The
    caller binds it unless :data:`PURE_PYTHON`."""
    if compiled:
        return None
    try:
        return importlib.import_module(f"{__package__}.{name}")
    except ImportError:  # built without a C compiler: the Python runs
        return None
