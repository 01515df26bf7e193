"""numba's on-disk cache for this package's compiled kernels, stamped with all of its sources.

numba stamps a cached function with its own source file only (a content hash since numba 0.6x; the
file's mtime before).  A compiled entry point has its callees from the other modules compiled into it:
``min_power._solve`` and ``vector_thrust._allocate`` hold stage 1 and the interior point, so an edit of
partition_newton.py alone left the cached entry points running the previous stage 1 (found when a
change of stage 1 changed no result until the cache was deleted).  :class:`PackageStampLocator`
stamps every kernel of this package with one hash of all the package's sources, so an edit of any of
them recompiles them all once.  It is tried before numba's own locators and takes only this package's
functions with a writable ``__pycache__``; elsewhere (a read-only install) numba's user-wide cache
keeps numba's per-file stamp, which is right for an install that is not edited.

Imported first by the package's ``__init__`` (a dispatcher picks its locator when it is decorated).
Uses numba's cache-locator classes (``numba.core.caching``), the extension point numba's own
locators share.
"""
from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from numba.core import caching

PACKAGE = Path(__file__).resolve().parent
_IN_TREE = getattr(caching, "InTreeCacheLocator", None) or caching._InTreeCacheLocator
_IMPL = getattr(caching, "CacheImpl", None) or caching._CacheImpl          # the names before numba 0.6x


def sources_stamp(directory: Path) -> bytes:
    """sha256 over the names and bytes of every ``*.py`` file in ``directory``, in name order."""
    digest = hashlib.sha256()
    for path in sorted(directory.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.digest()


class PackageStampLocator(_IN_TREE):
    """numba's in-tree locator (``__pycache__`` beside the module), stamped with the whole package."""

    @classmethod
    def from_function(cls, py_func, py_file):
        if Path(py_file).resolve().parent != PACKAGE:
            return None
        return super().from_function(py_func, py_file)

    def get_source_stamp(self):
        return _package_stamp()


@functools.lru_cache(maxsize=1)
def _package_stamp() -> bytes:
    """The package's stamp, hashed once a process (every kernel's dispatcher asks for it on import)."""
    return sources_stamp(PACKAGE)


if PackageStampLocator not in _IMPL._locator_classes:
    _IMPL._locator_classes.insert(0, PackageStampLocator)
