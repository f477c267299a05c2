"""Layer 0: what every layer may use (numba's cache, one BLAS thread, stack arrays, the allocator's heap)."""
