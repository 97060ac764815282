"""CasADi functions compiled to C, in the background, cached on disk by the hash of their code.

CasADi evaluates an ``SX`` function in its virtual machine, a few nanoseconds per instruction:
the compiled least-squares solve of :mod:`estimator.casadi_backend` (16,000 instructions for
three grasps) then costs about 50 µs, most of a ``method="casadi"`` estimate. The same function
generated as C (``casadi.CodeGenerator``) and compiled by the system's C compiler runs several
times faster. :func:`compiled` returns that twin when it is ready and otherwise starts building
it in a background thread, once per process, so that no call waits for the compiler (the
estimator keeps using the virtual machine until then):

- the shared library is kept in :func:`cache_dir` under the SHA-256 of its C code (and the
  compiler command), so a process finds what an earlier one compiled; a file is written under
  a temporary name and renamed, so processes compiling at once do not collide;
- no compiler, a failed compilation or a library that does not load leave the virtual machine
  in use (logged once); ``REGRASP_CASADI_COMPILE=0`` switches compilation off.

The C code is compiled without floating-point contraction (``-ffp-contract=off``): the
compiled function performs the operations of the virtual machine in the same order, so the
two agree to rounding (tests compare them).
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import casadi as ca

__all__ = ["cache_dir", "compiled", "wait_compiled"]

_log = logging.getLogger(__name__)
#: The compiler command (the C file and the output are appended).
_FLAGS = ("-O1", "-ffp-contract=off", "-fPIC", "-shared")
#: Seconds a compilation may take before it is abandoned.
_TIMEOUT = 600.0

_lock = threading.Lock()
_ready: dict[str, ca.Function | None] = {}
_threads: dict[str, threading.Thread] = {}


def cache_dir() -> Path:
    """Where compiled functions are kept.

    ``$REGRASP_CACHE_DIR/casadi``, else the user cache directory (``$XDG_CACHE_HOME`` or
    ``~/.cache``) under ``bimanual-regrasp/casadi``.
    """
    root = os.environ.get("REGRASP_CACHE_DIR")
    if root:
        return Path(root) / "casadi"
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "bimanual-regrasp" / "casadi"


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def _build(name: str, source: str, target: Path, compiler: str) -> None:
    """Compile ``source`` to ``target`` (atomically) and publish it; log and give up on failure."""
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        # Compile in the system's temporary directory, so that a process that exits mid-way
        # leaves nothing in the cache; then copy beside the target and rename (atomic).
        with tempfile.TemporaryDirectory(prefix="regrasp-casadi-") as tmp:
            c_file = Path(tmp) / f"{name}.c"
            c_file.write_text(source, encoding="utf-8")
            so_file = Path(tmp) / f"{name}.so"
            subprocess.run([compiler, *_FLAGS, str(c_file), "-o", str(so_file)], check=True,
                           capture_output=True, timeout=_TIMEOUT)
            partial = target.with_name(f"{target.name}.{os.getpid()}.partial")
            shutil.copyfile(so_file, partial)
            os.replace(partial, target)
        function = ca.external(name, str(target))
    except (OSError, subprocess.SubprocessError, RuntimeError) as exc:
        _log.info("CasADi function %s not compiled (%s: %s); its virtual machine stays in use",
                  name, type(exc).__name__, exc)
        return
    with _lock:
        _ready[name] = function


def compiled(f: ca.Function) -> ca.Function | None:
    """The compiled twin of ``f`` if it is ready, else ``None`` (and its build is started).

    The first call for a function name generates its C code (tens of milliseconds), loads the
    cached library if there is one, or starts the compiler in a background thread.
    """
    name = f.name()
    if name in _ready:
        return _ready[name]
    with _lock:
        if name in _ready or name in _threads:
            return _ready.get(name)
        disabled = os.environ.get("REGRASP_CASADI_COMPILE", "1") == "0"
        compiler = None if disabled else _compiler()
        if compiler is None:
            _ready[name] = None
            return None
        generator = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        generator.add(f)
        source = generator.dump()
        digest = hashlib.sha256(
            "\0".join([source, ca.__version__, *_FLAGS, os.path.basename(compiler)])
            .encode("utf-8")).hexdigest()[:20]
        target = cache_dir() / f"{name}-{digest}.so"
        if target.exists():
            try:
                _ready[name] = ca.external(name, str(target))
                return _ready[name]
            except RuntimeError as exc:  # a damaged file: compile it again
                _log.info("cached %s does not load (%s): compiling again", target, exc)
        thread = threading.Thread(target=_build, args=(name, source, target, compiler),
                                  name=f"compile-{name}", daemon=True)
        _threads[name] = thread
        thread.start()
        return None


def wait_compiled(f: ca.Function, timeout: float | None = None) -> ca.Function | None:
    """:func:`compiled`, waiting for a build in progress (benchmarks and tests)."""
    result = compiled(f)
    thread = _threads.get(f.name())
    if result is None and thread is not None:
        thread.join(timeout)
        result = _ready.get(f.name())
    return result
