"""The library's private machinery: compiled kernels (numba, with an on-disk cache), the threads that
share a kernel's work, and SciPy imported at its first use. Nothing here is public API."""
