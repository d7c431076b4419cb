"""Adams-Bashforth 2 with a forward-Euler first step and quaternion renormalisation (thesis Eqs. 2.83-2.84)."""
from __future__ import annotations

import numpy as np

from .. import space
from ..physics import quaternion


def ab2_increment(rate: np.ndarray, previous: np.ndarray, dt: float, has_history: bool) -> np.ndarray:
    """dt (1.5 x'_n - 0.5 x'_(n-1)), or dt x'_n on the first step."""
    if not has_history:
        return dt * rate
    return dt * (1.5 * rate - 0.5 * previous)


def advance_replica(position, quat, velocity, quat_rate, velocity_prev, quat_rate_prev, box, offset, shear_rate, dt, has_history):
    """One step of one replica. Returns (unwrapped_new, wrapped_new, quat_new, offset_new, shift, velocity_history).

    The Lees-Edwards offset is advanced first and positions are wrapped with the new offset; a fibre that
    re-enters through a z face has its stored velocity shifted by -crossings * shear_rate * L_z (in x) so the
    next AB2 step sees a history consistent with its new image (the thesis's code skipped this).
    """
    unwrapped = position + ab2_increment(velocity, velocity_prev, dt, has_history)
    quat_new = quaternion.normalise(quat + ab2_increment(quat_rate, quat_rate_prev, dt, has_history))
    offset_new = space.advance_offset(offset, shear_rate, box, dt)
    wrapped, shift, crossings = space.wrap(unwrapped, box, offset_new)
    history = velocity.copy()
    if shear_rate != 0.0:
        history[:, 0] -= crossings * shear_rate * box[2]
    return unwrapped, wrapped, quat_new, offset_new, shift, history
