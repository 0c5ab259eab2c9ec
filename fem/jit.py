"""The C compiler flags of the JIT-compiled forms.

dolfinx 0.5 compiles every form and expression with ``-O2 -g0``.  The element kernels of these
hyperelastic laws call ``pow``, ``exp``, ``log`` and ``sqrt`` at every quadrature point.  Under
C's default math semantics each call may set ``errno``, so GCC keeps them as library calls
and does not vectorize the loops around them.  ``-fno-math-errno`` lifts only that rule.  It
changes no rounding: ``sqrt`` is correctly rounded whether inlined or not, and the other
functions stay the same library calls.

Measured (``make bench``, results/bench/jit.json; first by hand on 8-10-16 free at 4 mm, 1 rank):
the tangent's assembly 1.3-1.9x faster, the residual's 2.2-2.8x, and both bitwise equal to the
-O2 kernels.  Not taken:

* ``-O3``: no faster than -O2 here, and equal to it bitwise;
* ``-march=native``: a kernel built on one CPU can fault on another that shares the cache
  directory, as the nodes of a cluster do (the flags, not the CPU, name the cached module);
* ``-ffast-math``: it reassociates sums (the residual moved by 3e-13 relative) and assumes
  no NaN or infinity, which the solver's checks of a diverging state rely on.

``SPA_JIT_COMPILE_ARGS`` (space-separated flags) replaces them, e.g. ``"-O2 -g0"`` for dolfinx's
own, the baseline of the benchmark.  A ``dolfinx_jit_parameters.json`` (dolfinx's own
mechanism, in the working directory or ``~/.config/dolfinx``) still overrides both.

The time spent compiling is counted (``compiled()``), so that a benchmark can tell it from
the solve.  A scene whose kernels are not in the cache yet compiles them on its first run,
which costs 20-45 s on this machine: the free fast's baseline process took 120.9 s cold and
77.5 s warm.
Only a cache miss compiles.  A hit loads the module, which counts nothing here.
"""

from __future__ import annotations

import os
import time
from typing import Any

COMPILE_ARGS = ("-O2", "-fno-math-errno", "-g0")
ENV = "SPA_JIT_COMPILE_ARGS"


def compile_args() -> list[str]:
    """The flags this process compiles forms with: ``SPA_JIT_COMPILE_ARGS`` or ``COMPILE_ARGS``."""
    given = os.environ.get(ENV, "").split()
    return given or list(COMPILE_ARGS)


_COMPILED = {"s": 0.0, "modules": 0}


def compiled() -> dict[str, float]:
    """This process's compile time (s) and the number of modules it compiled so far, on cache
    misses (a run's own: the difference over the run).
    In parallel only rank 0 compiles, and the other ranks wait for it (dolfinx's
    ``mpi_jit_decorator``)."""
    return {"jit_compile_s": _COMPILED["s"], "jit_compiled_modules": _COMPILED["modules"]}


def _count_compiles() -> None:
    """Time FFCx's C build of a module.  ``compile_forms``, ``compile_expressions`` and
    ``compile_elements`` call it only where the cache has no module for the signature."""
    import ffcx.codegeneration.jit as ffcx_jit

    inner = ffcx_jit._compile_objects
    if getattr(inner, "counted", False):
        return

    def counted(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            _COMPILED["s"] += time.perf_counter() - t0
            _COMPILED["modules"] += 1

    counted.counted = True  # type: ignore[attr-defined]
    ffcx_jit._compile_objects = counted


def configure() -> list[str]:
    """Make ``compile_args()`` dolfinx's default for every form compiled after this call (the
    cache keys a module by its flags, so kernels built with other flags are not reused), and
    count the compiles (``compiled()``)."""
    from dolfinx import jit

    _count_compiles()
    args = compile_args()
    _, doc = jit.DOLFINX_DEFAULT_JIT_PARAMETERS["cffi_extra_compile_args"]
    jit.DOLFINX_DEFAULT_JIT_PARAMETERS["cffi_extra_compile_args"] = (args, doc)
    return args


def active_compile_args() -> list[str]:
    """The flags dolfinx will use now, its JSON files included (recorded in every sidecar)."""
    from dolfinx import jit

    return list(jit.get_parameters()["cffi_extra_compile_args"])
