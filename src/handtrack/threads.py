"""One thread for every pool the tracker can reach: the environment of a one-core run.

Set before a process starts (a batch worker, a benchmark's ``handtrack track``), these
keep OpenMP, OpenBLAS, MKL, numexpr and numba to one thread each; a process that is
already running limits its pools with :func:`handtrack.bench.machine.single_thread`.
"""

__all__ = ["ONE_THREAD_ENV"]

#: The variables and their value.
ONE_THREAD_ENV = {var: "1" for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                                       "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
                                       "NUMBA_NUM_THREADS")}
