import os

# Keep numba's compiled kernels between test processes (node subprocesses included).
os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.dirname(__file__), "..", ".numba_cache"))
