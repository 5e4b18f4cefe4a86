"""emulation: the bit-true controller emulator and the cycle-accurate closed loop around it.

* :mod:`~resetfx.emulation.emulate`: the IR's interpreters and its specialised kernels
  (:mod:`~resetfx.emulation.kernel_source` renders them);
* the closed loop: :mod:`~resetfx.emulation.batch` (the API: ``run_batch``, ``simulate``) runs
  :mod:`~resetfx.emulation.kernel` on the arguments laid out by :mod:`~resetfx.emulation.kernel_args`,
  built from :mod:`~resetfx.emulation.loop_blocks`, with the configuration of
  :mod:`~resetfx.emulation.config`, the signals of :mod:`~resetfx.emulation.signals`, the faults of
  :mod:`~resetfx.emulation.faults` and, for float references,
  :mod:`~resetfx.emulation.float_controller`; :mod:`~resetfx.emulation.loop_gain` is its linear
  frequency response.

:mod:`~resetfx.emulation.vector_width` runs first: it asks numba for 512-bit vectors on AVX-512
CPUs before any kernel of the package is defined (numba fixes its target at the first ``@njit``).
"""
from resetfx.emulation import vector_width as _vector_width

_vector_width.configure()
