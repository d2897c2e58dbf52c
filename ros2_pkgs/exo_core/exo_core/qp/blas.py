"""BLAS threading for the recruitment hot path.

The solver's matrix products are small (6 x 3,000 by 3,000 x 6; m x m with m ~ 30). OpenBLAS
still splits some of them over its threads, and on a shared two-core machine a helper thread
waiting for a time slice stalls a 1 ms solve by one scheduler quantum (~4-5 ms): that, not the
algorithm, set the solve-time p99 (measured: ~5 ms outliers at 1 Newton step with two BLAS
threads, none with one). Processes that run the recruitment per frame call this once.
"""

from threadpoolctl import threadpool_limits


def limit_blas_threads(threads: int = 1) -> None:
    """Cap the BLAS libraries loaded so far at `threads` threads, for the rest of the process."""
    threadpool_limits(limits=threads, user_api="blas")
