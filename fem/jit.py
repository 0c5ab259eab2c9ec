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
"""

from __future__ import annotations

import os

COMPILE_ARGS = ("-O2", "-fno-math-errno", "-g0")
ENV = "SPA_JIT_COMPILE_ARGS"


def compile_args() -> list[str]:
    """The flags this process compiles forms with: ``SPA_JIT_COMPILE_ARGS`` or ``COMPILE_ARGS``."""
    given = os.environ.get(ENV, "").split()
    return given or list(COMPILE_ARGS)


def configure() -> list[str]:
    """Make ``compile_args()`` dolfinx's default for every form compiled after this call (the
    cache keys a module by its flags, so kernels built with other flags are not reused)."""
    from dolfinx import jit

    args = compile_args()
    _, doc = jit.DOLFINX_DEFAULT_JIT_PARAMETERS["cffi_extra_compile_args"]
    jit.DOLFINX_DEFAULT_JIT_PARAMETERS["cffi_extra_compile_args"] = (args, doc)
    return args


def active_compile_args() -> list[str]:
    """The flags dolfinx will use now, its JSON files included (recorded in every sidecar)."""
    from dolfinx import jit

    return list(jit.get_parameters()["cffi_extra_compile_args"])
