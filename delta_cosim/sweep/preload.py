"""What a sweep task loads on first use, loaded ahead: ``dask worker ... --preload delta_cosim.sweep.preload``.

A ``dask worker`` started by hand is a fresh interpreter: its first sweep task would import the
package and what a run needs (NumPy, CasADi, pydantic, fmpy, ...) and load the compiled metrics
kernel, about half a second of CPU time charged to that task while the other workers run. Given
``--preload delta_cosim.sweep.preload``, Dask calls :func:`dask_setup` as the worker starts, which
does it then. The sweep's own LocalCluster calls :func:`load` before it forks its workers, so they
start with it.
"""
from __future__ import annotations


def load() -> None:
    """Import what a sweep task imports (the co-simulation, the laws, the FMI layer and fmpy, the
    metrics with numpy.fft, the sensor noise's numpy.random) and load the compiled metrics kernel."""
    import fmpy.fmi2  # noqa: F401  (the FMU's binary is loaded with it)
    import fmpy.fmi3  # noqa: F401
    import lxml.etree  # noqa: F401  (fmpy reads the model description with it)
    import numpy.ctypeslib  # noqa: F401  (the FMU instance's buffers)
    import numpy.fft  # noqa: F401
    import numpy.random  # noqa: F401

    from .. import plugins  # noqa: F401
    from ..control import laws, start  # noqa: F401
    from ..cosim import simulate  # noqa: F401
    from ..fmi import model_exchange  # noqa: F401
    from ..metric_kernel import kernel
    from ..metric_windows import measure  # noqa: F401
    from . import artifacts, runner, tasks  # noqa: F401

    kernel()


def dask_setup(worker) -> None:
    """Dask's preload hook, called once as ``worker`` starts: :func:`load`."""
    load()
