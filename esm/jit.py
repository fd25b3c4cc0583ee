"""numba conventions shared by the compiled modules (sim kernel, pipeline, guard VM, fitness).

`hot(...)` is `numba.njit(cache=True, ...)` without numba's reference counting (its private
`_nrt=False` flag). Functions on the per-tick path allocate nothing, and with reference counting
every array argument and every view taken costs an atomic increment/decrement pair per call: a
profile of the sim tick showed 20 % of its time in those two instructions. Without it, such a
function must not allocate (numba refuses `np.empty` and friends there), so entry points that
need scratch arrays use plain `numba.njit` and call `hot` functions. Should a numba release drop
the flag, `hot` falls back to plain `njit` (same results, slower) rather than failing to import.

The disk cache is keyed on content. numba keys a cached function on its own source file only, yet
compiled code freezes the globals it reads from other modules (the sim's row layout, signal rows,
opcodes, gain count) and inlines functions from them. So every esm function compiled with
`cache=True` is cached in one folder named by `CACHE_KEY`: a sha256 over the source of every
module in `COMPILED_MODULES` and every esm module they import (`dependency_files()`, found by
parsing their imports), plus the numba, numpy and Python versions. Any edit to any of those files,
or another numba/numpy, picks a fresh folder: nothing stale can be loaded, and no hand-kept
version constant is needed. The folder is `esm/__pycache__/numba-<key>` beside the sources (as
numba's own default), or `$NUMBA_CACHE_DIR/esm/numba-<key>` when that is set, or
`~/.cache/esm/numba-<key>` when the package folder is not writable. Importing this module (every
compiled module does, before it compiles) registers the locator with numba.
"""

from __future__ import annotations

import ast
import hashlib
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

import numba
import numpy as np

PACKAGE_DIR = Path(__file__).resolve().parent
#: modules that define numba-compiled functions (a test checks that none is missing)
COMPILED_MODULES: tuple[str, ...] = (
    "esm.jit", "esm.angles", "esm.engine.tickvm", "esm.fitness.appendix_a", "esm.mission.guardvm",
    "esm.rigs.sim.kernel", "esm.rigs.sim.lanes", "esm.rigs.sim.pipeline", "esm.rigs.sim.rigid_body",
)


def module_file(module: str, package_dir: Path = PACKAGE_DIR) -> Path | None:
    """The source file of esm module `module` under `package_dir` (None: not an esm module)."""
    parts = module.split(".")
    if parts[0] != "esm":
        return None
    base = package_dir.joinpath(*parts[1:])
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def dependency_files(roots: tuple[str, ...] = COMPILED_MODULES, package_dir: Path = PACKAGE_DIR) -> list[Path]:
    """`roots` and every esm module they import at module level, transitively (sorted paths):
    what compiled code can read or inline. `from esm.pkg import mod` counts `mod`, not `pkg`."""
    todo = [f for f in (module_file(m, package_dir) for m in roots) if f is not None]
    seen: set[Path] = set()
    while todo:
        path = todo.pop()
        if path in seen:
            continue
        seen.add(path)
        for node in ast.parse(path.read_text(), str(path)).body:
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [f"{node.module}.{a.name}" if module_file(f"{node.module}.{a.name}", package_dir)
                         else node.module for a in node.names]
            todo += [f for f in (module_file(n, package_dir) for n in names) if f is not None and f not in seen]
    return sorted(seen)


def cache_key(files: list[Path], package_dir: Path = PACKAGE_DIR,
              versions: tuple[str, ...] = (numba.__version__, np.__version__, sys.version)) -> str:
    """sha256 (hex) over each file's path relative to `package_dir` and its bytes, and `versions`."""
    digest = hashlib.sha256()
    for path in files:
        digest.update(str(path.relative_to(package_dir)).encode() + b"\0" + path.read_bytes() + b"\0")
    digest.update("\0".join(versions).encode())
    return digest.hexdigest()


CACHE_KEY = cache_key(dependency_files())


def _cache_dir() -> Path:
    name = f"numba-{CACHE_KEY[:16]}"
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"]) / "esm" / name
    here = PACKAGE_DIR / "__pycache__" / name
    try:
        here.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=here).close()
        return here
    except OSError:
        return Path.home() / ".cache" / "esm" / name


CACHE_DIR = _cache_dir()


def _register_locator() -> bool:
    """Put `ContentKeyedLocator` first in numba's cache locators (False: this numba has no such
    hook; then the whole process caches in CACHE_DIR through numba's NUMBA_CACHE_DIR setting)."""
    try:
        from numba.core.caching import CacheImpl, UserProvidedCacheLocator
    except ImportError:
        numba.config.CACHE_DIR = str(CACHE_DIR)  # type: ignore[attr-defined]
        return False

    class ContentKeyedLocator(UserProvidedCacheLocator):  # type: ignore[misc]
        """Caches esm's compiled functions in CACHE_DIR; the source stamp is CACHE_KEY."""

        def __init__(self, py_func: Any, py_file: str):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = str(CACHE_DIR / self.get_suitable_cache_subpath(py_file))

        def get_source_stamp(self) -> str:
            return CACHE_KEY

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if not Path(py_file).resolve().is_relative_to(PACKAGE_DIR):
                return None  # not esm's: numba's own locators
            self = cls(py_func, py_file)
            try:
                self.ensure_cache_path()
            except OSError:
                return None
            return self

    locators = CacheImpl._locator_classes
    if not any(c.__name__ == "ContentKeyedLocator" for c in locators):
        locators.insert(0, ContentKeyedLocator)
    return True


CONTENT_KEYED = _register_locator()


def _flag_supported() -> bool:
    """numba accepts unknown options at decoration and fails at compile time: ask its CPU
    target's option table instead."""
    try:
        from numba.core.cpu import CPUTargetOptions
    except ImportError:
        return False
    return hasattr(CPUTargetOptions, "_nrt")


_NO_RC: dict[str, Any] = {"_nrt": False} if _flag_supported() else {}


def hot(**options: Any) -> Any:
    """Decorator: `numba.njit(cache=True, **options)` without reference counting."""
    return numba.njit(cache=True, **_NO_RC, **options)  # type: ignore[call-overload]
