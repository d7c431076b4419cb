"""Formulas only: no state, no I/O. Each function cites the thesis equation it implements.

The CUDA kernels in ``fiberpipe/kernels`` implement the same formulas; parity tests tie them together.
"""
