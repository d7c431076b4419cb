"""How large a planned simulation is: the box a scene needs and the fibers that fill it at a volume fraction.

The workflow's planner (workflow/scripts/fiberplan.py) sizes every point with these; the scene validator
(fiberpipe.scene) checks the same image reach. Lengths in units of the fiber radius b (L = 2 r_p b).
"""
from __future__ import annotations

import math

from .physics.geometry import image_reach
from .scene import fiber_volume

BOX_REACH_MARGIN = 1.001
"""A planned box side exceeds twice the image reach by this factor (the validator refuses equality)."""
FILL_MARGIN = 1.0005
"""The planned N is rounded up from phi V / v_fib times this factor, so that rounding never lands below phi."""


def minimum_box_side(aspect_ratio: float, box_min_lengths: float, cutoff: float, skin: float) -> float:
    """The smallest cubic box side of a rigid scene: ``box_min_lengths`` fiber lengths L = 2 r_p, and twice the
    image reach (physics.geometry.image_reach, with BOX_REACH_MARGIN)."""
    length = 2.0 * aspect_ratio
    return max(box_min_lengths * length, 2.0 * image_reach(length, cutoff, skin) * BOX_REACH_MARGIN)


def fibers_to_fill(volume_fraction: float, side: float, aspect_ratio: float, n_min: int = 1) -> int:
    """N fibers of aspect ratio r_p that fill a cubic box of ``side`` to at least ``volume_fraction`` (phi = N v_fib
    / V, Eq. 2.121), at least ``n_min``."""
    return max(math.ceil(volume_fraction * side**3 / fiber_volume(aspect_ratio) * FILL_MARGIN), int(n_min))


def volume_fraction_of_number_density(aspect_ratio: float, nL3: float) -> float:
    """phi of the number density nL^3 (Eq. 2.122, L = 2 r_p b): phi = n v_fib (Eq. 2.121)."""
    return nL3 * fiber_volume(aspect_ratio) / (2.0 * aspect_ratio) ** 3
