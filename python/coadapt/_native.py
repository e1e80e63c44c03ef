"""Loads the extension ``coadapt._coadapt`` after the MuJoCo library it links to.

The extension names ``libmujoco.so.<version>`` as a dependency. The ``mujoco`` wheel (a
dependency of this package, pinned to that version) ships exactly that file; loading it first
by its path lets the dynamic linker resolve the extension's dependency to it, so no
environment variable is needed and the ``mujoco`` Python bindings, if also imported, share the
same library.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import importlib.util
import os


def _load_libmujoco() -> None:
    spec = importlib.util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("coadapt needs the `mujoco` package (pip install mujoco==3.17.0)")
    version = importlib.metadata.version("mujoco")
    folder = list(spec.submodule_search_locations)[0]
    path = os.path.join(folder, f"libmujoco.so.{version}")
    if not os.path.exists(path):
        raise ImportError(f"the `mujoco` package has no {path}: reinstall mujoco==3.17.0")
    ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)


_load_libmujoco()

try:
    from . import _coadapt as core
except ImportError as e:  # pragma: no cover - only on a mismatched install
    raise ImportError(
        f"{e}; coadapt's extension was built for MuJoCo 3.17.0: pip install mujoco==3.17.0"
    ) from e

__all__ = ["core"]
