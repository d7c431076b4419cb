"""Nematic order: Q tensor, order parameter S, director n and biaxiality B (thesis Eqs. 2.136 and 3.22).

Q = <p p> - I/3 (traceless, averaged over fibers). With its eigenvalues q_1 >= q_2 >= q_3 and eigenvectors
n, l, m, a biaxial Q is written

    Q = S (n n - I/3) + B (l l - m m),     S = (3/2) q_1,   B = (q_2 - q_3)/2,

so S = 1 for perfect alignment and S ~ N^(-1/2) for N isotropic random axes; B = 0 for a uniaxial phase.

Correction to the thesis: Eq. 2.136 writes Q = S (n n - I) + B (l l - m m) and Eq. 3.22 writes
<Q> = <p p - I> = S (n n - I); neither is traceless, and "S = largest eigenvalue of Q" would give S = 2/3 for
perfect alignment. The thesis's code (appendix C, Sec. 2.7.10) builds sum(3 p p - I) and divides its largest
eigenvalue by 2N, which is S = (3/2) q_1 as used here.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..physics.order import order_parameter, q_tensor
from .base import FrameAnalysis


def _canonical_sign(v: np.ndarray) -> np.ndarray:
    """Flip eigenvectors (..., 3) so that their largest-magnitude component is positive (n and -n are equal)."""
    k = np.argmax(np.abs(v), axis=-1)
    sign = np.sign(np.take_along_axis(v, k[..., None], axis=-1))
    return v * np.where(sign == 0, 1.0, sign)


def eigen(Q: np.ndarray):
    """Eigenvalues in decreasing order (..., 3) and eigenvectors (..., 3, 3) as rows n, l, m."""
    w, v = np.linalg.eigh(Q)
    w = w[..., ::-1]
    vecs = np.swapaxes(v[..., :, ::-1], -1, -2)
    return w, _canonical_sign(vecs)


def director(p: np.ndarray) -> np.ndarray:
    """The director n (eigenvector of the largest eigenvalue of Q) for p (..., N, 3); returns (..., 3)."""
    return eigen(q_tensor(p))[1][..., 0, :]


def order_parameters(orientation, time=None) -> xr.Dataset:
    """Per-frame S, B, director and Q for fiber axes ``orientation`` (frames, N, 3) or (N, 3).

    Output variables: ``S`` and ``biaxiality`` (frame), ``director`` (frame, spatial), ``Q`` (frame, i, j),
    ``eigenvalues`` (frame, eig), ``time`` (frame) when given.
    """
    p = np.asarray(orientation, dtype=float)
    if p.ndim == 2:
        p = p[None]
    Q = q_tensor(p)
    w, vecs = eigen(Q)
    ds = xr.Dataset(
        {
            "S": (
                "frame",
                order_parameter(w[:, 0]),
                {
                    "units": "1",
                    "long_name": "nematic order parameter",
                    "equation": "S = (3/2) lambda_max(<pp> - I/3) (Eq. 3.22, corrected)",
                },
            ),
            "biaxiality": (
                "frame",
                0.5 * (w[:, 1] - w[:, 2]),
                {"units": "1", "equation": "B = (q_2 - q_3)/2 (Eq. 2.136, corrected)"},
            ),
            "director": (
                ("frame", "spatial"),
                vecs[:, 0, :],
                {"units": "1", "long_name": "director n (sign: largest component > 0)"},
            ),
            "Q": (("frame", "i", "j"), Q, {"units": "1", "equation": "Q = <pp> - I/3"}),
            "eigenvalues": (("frame", "eig"), w, {"units": "1", "long_name": "eigenvalues of Q, decreasing"}),
        },
        coords={"frame": np.arange(p.shape[0]), "spatial": list("xyz")},
        attrs={"analysis": "order", "thesis": "Eqs. 2.136, 3.22; appendix C Sec. 2.7.10"},
    )
    if time is not None:
        ds["time"] = ("frame", np.asarray(time, dtype=float), {"units": "t_s"})
    return ds


class Order(FrameAnalysis):
    """Kind ``order``: ``order_parameters`` of every frame."""

    name = "order"
    description = "Q tensor, S, director, biaxiality per frame (Eq. 3.22)"
    summary = ("S", "biaxiality")
    needs = ("time", "orientation")
    variables = ("orientation",)

    def _frames(self, traj, arrays, frame, time, box):
        return order_parameters(arrays["orientation"], time)
