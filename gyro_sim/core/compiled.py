"""How the core is compiled: the ``kernel`` decorator, the small products every law uses, small-angle series.

Every law of the loop is an ``@kernel`` function (numba ``njit``, ``fastmath`` off, cached on
disk): the nodes call it once per message, the pure loop and the batch run compiled loops
over it, so all of them compute the same bits.

The products pin one floating-point formula each, the one OpenBLAS's Haswell/Zen kernels use
for numpy's ``@`` on these shapes (so the compiled core reproduces the numpy core's bits on
such a CPU, and computes those bits on every CPU):

- 2×2 and 4×2 matrix times vector: ``fma(m0, v0, m1·v1)``;
- 4×4 matrix times vector: ``(m0·v0 + m2·v2) + (m1·v1 + m3·v3)``;
- matrix times matrix: ``fma(a_{i,p−1}, b_{p−1,j}, … fma(a_{i1}, b_{1j}, a_{i0}·b_{0j}))``.

The compiled code is cached on disk under ``CACHE_DIR``: ``<NUMBA_CACHE_DIR, or the directory above
the packages if writable (the venv's site-packages, the source tree), else <tmp>>/gyro_loop-numba/
<digest of the sources>``. numba checks only the file that defines a function, and the small kernels
are inlined into the ones that call them: the digest of every file of the math layers makes an edit
anywhere recompile everything that may contain it. A cold compile of the whole core takes tens of
seconds, a cached start-up about one.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numba import types
from numba.extending import intrinsic
from numpy.typing import NDArray

F = TypeVar("F", bound=Callable[..., Any])


MATH_DIRS = ("gyro_sim/core", "gyro_sim/loop", "gyro_controller", "gyro_estimator")
"""The packages that hold kernels (and what they inline), relative to the directory above the packages."""


def cache_dir(root: Path) -> Path:
    """Where the compiled kernels of the packages under ``root`` go (see the module docstring)."""
    digest = hashlib.sha256()
    for directory in MATH_DIRS:
        for path in sorted((root / directory).glob("*.py")):
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
    base = os.environ.get("NUMBA_CACHE_DIR") or (str(root) if os.access(root, os.W_OK | os.X_OK)
                                                 else tempfile.gettempdir())
    return Path(base) / "gyro_loop-numba" / digest.hexdigest()[:16]


CACHE_DIR = cache_dir(Path(__file__).resolve().parents[2])
numba.config.CACHE_DIR = str(CACHE_DIR)  # type: ignore[attr-defined]

State = tuple[float, float, float, float]
"""x = (x, y, ẋ, ẏ) as a kernel holds it in registers (a tuple, not an array: stores to arrays in a loop
may alias, and the compiler then reloads every value on the step's serial chain)."""
Theta = tuple[float, float, float, float, float, float, float, float, float]
"""θ = (D_xx, D_xy, D_yy, K_xx, K_xy, K_yy, Ω_z, d̄_x, d̄_y) as a tuple."""


def kernel(fn: F) -> F:
    """Compile ``fn`` in nopython mode (no fast-math: IEEE results, no reassociation), cached on disk."""
    return cast(F, numba.njit(cache=True, fastmath=False, nogil=True)(fn))


def inline_kernel(fn: F) -> F:
    """``kernel``, and inlined into the kernels that call it (a call passing arrays costs their reference counts).

    A kernel of scalars and tuples only is a plain ``kernel``: LLVM inlines its calls all the same, while numba's
    inlining copies and retypes its body at every call site (six such helpers cost ~15 % of the compile).
    """
    return cast(F, numba.njit(cache=True, fastmath=False, nogil=True, inline="always")(fn))


def _fma_typing(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.fma(*args)

    return sig, codegen


_fma: Any = intrinsic(_fma_typing)


SMALL_ANGLE = 1e-2
"""Below this [rad] ``cos_sin`` and ``tan_ratio`` sum their series (to < 1e-21 relative) instead of calling libm."""


@kernel
def cos_sin(a: float) -> tuple[float, float]:
    """(cos a, sin a); a small angle (law ftr's ω̂h/2 ≈ 5e-4) by its Taylor series instead of two libm calls."""
    if abs(a) >= SMALL_ANGLE:
        return math.cos(a), math.sin(a)
    a2 = a * a
    return (1.0 - a2 * (0.5 - a2 * (1.0 / 24.0 - a2 / 720.0)),
            a - a * a2 * (1.0 / 6.0 - a2 * (1.0 / 120.0 - a2 / 5040.0)))


@kernel
def tan_ratio(a: float) -> float:
    """tan(a)/a (1 at a = 0); a small angle by its series."""
    if abs(a) >= SMALL_ANGLE:
        return math.tan(a) / a
    a2 = a * a
    return 1.0 + a2 * (1.0 / 3.0 + a2 * (2.0 / 15.0 + a2 * (17.0 / 315.0 + a2 * 62.0 / 2835.0)))


@kernel
def fma(a: float, b: float, c: float) -> float:
    """a·b + c with one rounding (the CPU's fused multiply-add)."""
    result: float = _fma(a, b, c)
    return result


@inline_kernel
def matvec2(m: NDArray[np.float64], v0: float, v1: float) -> tuple[float, float]:
    """M v for a 2×2 M and v = (v0, v1)."""
    return fma(m[0, 0], v0, m[0, 1] * v1), fma(m[1, 0], v0, m[1, 1] * v1)


@kernel
def matmul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """A B for small matrices (the fused chain of the module docstring)."""
    n, p = a.shape
    m = b.shape[1]
    out = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            s = a[i, 0] * b[0, j]
            for k in range(1, p):
                s = fma(a[i, k], b[k, j], s)
            out[i, j] = s
    return out
