"""Numba kernels: small ``@njit`` bodies on flat arrays and scalars.

Only modules in this package use ``@njit``; they take arrays and integer indices, never
objects, and fill preallocated outputs.  The JIT flags live in :mod:`._jit`.
"""
