"""The CPU features numpy dispatches to here: ``python tests/numpy_features.py avx512``.

Prints, space-separated, the AVX-512 features numpy has dispatchable code for and this CPU has
(``X86_V4 AVX512_ICL`` on numpy 2.4, ``AVX512F AVX512_SKX ...`` on numpy 1.x), the value of
``NPY_DISABLE_CPU_FEATURES`` that makes numpy run its other code paths; nothing on a CPU without
AVX-512. ``.ci/run`` uses it to run the native-kernel tests a second time with them switched off.
"""

from __future__ import annotations

import sys

import numpy as np


def avx512_features() -> list[str]:
    """numpy's dispatch targets that are AVX-512 (or x86-64-v4) and that this CPU supports."""
    core = getattr(np, "_core", None) or np.core  # numpy 2 and numpy 1
    umath = core._multiarray_umath
    found = umath.__cpu_features__
    return [f for f in umath.__cpu_dispatch__ if ("AVX512" in f or f == "X86_V4") and found.get(f)]


if __name__ == "__main__":
    if sys.argv[1:] != ["avx512"]:
        sys.exit("usage: python tests/numpy_features.py avx512")
    print(" ".join(avx512_features()))
