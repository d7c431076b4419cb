"""Counter-based Gaussian noise: Philox4x32-10 keyed by (seed, replica), counted by (fiber, step, block).

Every Brownian number is a pure function of (seed, replica, step, fiber, component), so a resumed run draws
exactly the numbers an uninterrupted one would, and the CUDA kernels (kernels/philox.cuh) can produce the very
same stream for parity tests. Uniforms are (x + 0.5) / 2^32 from each 32-bit word; normals come from the
Box-Muller transform in float64. Reference: Salmon et al., "Parallel random numbers: as easy as 1, 2, 3" (SC11).
"""
from __future__ import annotations

import numpy as np

_M0 = np.uint64(0xD2511F53)
_M1 = np.uint64(0xCD9E8D57)
_W0 = np.uint32(0x9E3779B9)
_W1 = np.uint32(0xBB67AE85)
_LO = np.uint64(0xFFFFFFFF)
_SHIFT = np.uint64(32)
ROUNDS = 10
TWO_PI = 2.0 * np.pi


def philox4x32(counter: np.ndarray, key: tuple[int, int]) -> np.ndarray:
    """Philox4x32-10 of counters (..., 4) uint32 under a 2-word key; returns (..., 4) uint32."""
    c = [counter[..., i].astype(np.uint64) for i in range(4)]
    k0 = np.uint32(key[0] & 0xFFFFFFFF)
    k1 = np.uint32(key[1] & 0xFFFFFFFF)
    for r in range(ROUNDS):
        p0 = _M0 * c[0]
        p1 = _M1 * c[2]
        hi0, lo0 = p0 >> _SHIFT, p0 & _LO
        hi1, lo1 = p1 >> _SHIFT, p1 & _LO
        c = [hi1 ^ c[1] ^ np.uint64(k0), lo1, hi0 ^ c[3] ^ np.uint64(k1), lo0]
        if r < ROUNDS - 1:
            k0 = np.uint32((int(k0) + int(_W0)) & 0xFFFFFFFF)
            k1 = np.uint32((int(k1) + int(_W1)) & 0xFFFFFFFF)
    return np.stack([x.astype(np.uint32) for x in c], axis=-1)


def box_muller(words: np.ndarray) -> np.ndarray:
    """Four uint32 words (..., 4) -> four independent N(0, 1) numbers (..., 4)."""
    u = (words.astype(np.float64) + 0.5) * (1.0 / 4294967296.0)
    radius_a = np.sqrt(-2.0 * np.log(u[..., 0]))
    radius_b = np.sqrt(-2.0 * np.log(u[..., 2]))
    return np.stack(
        [
            radius_a * np.cos(TWO_PI * u[..., 1]),
            radius_a * np.sin(TWO_PI * u[..., 1]),
            radius_b * np.cos(TWO_PI * u[..., 3]),
            radius_b * np.sin(TWO_PI * u[..., 3]),
        ],
        axis=-1,
    )


def brownian_normals(seed: int, replica: int, step: int, n_fibers: int, n_blocks: int = 2) -> np.ndarray:
    """Standard normals for one step of one replica: shape (n_fibers, 4 * n_blocks).

    Counter = (fiber, step mod 2^32, step div 2^32, block); key = (seed, replica). The rigid model uses the
    first six columns: sigma_F (0:3) and sigma_T (3:6) of Eqs. 2.74-2.77.
    """
    fibers = np.arange(n_fibers, dtype=np.uint32)
    counter = np.zeros((n_fibers, n_blocks, 4), dtype=np.uint32)
    counter[..., 0] = fibers[:, None]
    counter[..., 1] = np.uint32(step & 0xFFFFFFFF)
    counter[..., 2] = np.uint32((step >> 32) & 0xFFFFFFFF)
    counter[..., 3] = np.arange(n_blocks, dtype=np.uint32)[None, :]
    return box_muller(philox4x32(counter, (seed, replica))).reshape(n_fibers, 4 * n_blocks)
