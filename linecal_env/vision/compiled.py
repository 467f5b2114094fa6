"""Whether the fine stage runs its compiled kernels (:mod:`linecal_env.vision._kernels`).

The project's one switch for numba (:mod:`linecal_env.kinematics.jit`): numba installed (the
``fast`` extra) and ``LINECAL_NUMBA`` not 0, or ``kinematics_jit.enable``. numba is imported on
the first frame measured, not with the detector, so ``linecal detect --help`` doesn't pay it.
"""

from __future__ import annotations

from types import ModuleType

from linecal_env.kinematics import jit as kinematics_jit

_kernels: ModuleType | None = None  # the kernels module, once imported


def kernels() -> ModuleType | None:
    """:mod:`linecal_env.vision._kernels` while numba's compiled path is on, else None (the
    numpy code)."""
    global _kernels
    if not kinematics_jit.available():
        return None
    if _kernels is None:
        from linecal_env.vision import _kernels as vision_kernels

        _kernels = vision_kernels
    return _kernels
