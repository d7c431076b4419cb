"""Shear and box schedules of the flexible-fiber runs: never-dried, or dried and rehydrated (thesis Sec. 4.2.2, Eq. 4.6).

Dry-rehydrate (Fig. 4.2), with Phi_min the scene's volume fraction and Phi_max = ratio Phi_min:

    Phi(t) = Phi_min                          0 <= t < t1 and t4 <= t <= t6
             Phi_min alpha^(-10 (t - t1))     t1 <= t < t2        (drying)
             Phi_max                          t2 <= t < t3
             Phi_max beta^(10 (t - t3))       t3 <= t < t4        (rehydration)

Region I (t < t5) is sheared, region II (t5 <= t <= t6) is at rest. The box (all sides scaled alike, so
Phi ~ 1/V) is changed only every ``box_every`` time units (0.1 in Ch. 4), to Phi at that instant. While drying the
fibers' centres of mass (and the Lees-Edwards offset) are moved affinely with the box; while rehydrating only the
box grows and the fibers move by the equations of motion alone.

Eq. 4.6 has two more parameters than it needs: the drying branch reaches ratio = Phi_max/Phi_min after
ln(ratio) / (-10 ln alpha) time units, which the given t2 - t1 may not equal. The branches are therefore clamped
to [Phi_min, Phi_max] (so the curve is continuous; with the thesis's values, t2 - t1 = 278 >= 277.19) and a t2 too
early to reach Phi_max is refused by the scene (likewise t4 for beta).

Never-dried runs (kind ``none``) keep the box; the optional ``rest_from`` stops the shear at that time (the Ch. 4
ND runs shear to t = 1500 and rest to 2000).
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Protocol:
    """A validated schedule. kind 'none' or 'dry_rehydrate'; times in t_s."""

    kind: str
    times: tuple[float, ...] = ()  # t1..t6 (dry_rehydrate)
    alpha: float = 0.9995
    beta: float = 0.9995
    ratio: float = 4.0
    box_every: float = 0.1
    rest_from: float | None = None  # none: shear stops here (None: never)

    @property
    def drying(self) -> bool:
        return self.kind == "dry_rehydrate"

    def phi_ratio(self, t: float) -> float:
        """Phi(t) / Phi_min of Eq. 4.6 (clamped to [1, ratio]); 1 for never-dried runs."""
        if not self.drying:
            return 1.0
        t1, t2, t3, t4, _, _ = self.times
        if t < t1 or t >= t4:
            return 1.0
        if t < t2:
            return min(self.alpha ** (-10.0 * (t - t1)), self.ratio)
        if t < t3:
            return self.ratio
        return max(self.ratio * self.beta ** (10.0 * (t - t3)), 1.0)

    def sheared(self, t: float) -> bool:
        """Region I (t < t5) of the dry-rehydrate schedule, or before ``rest_from``."""
        if self.drying:
            return t < self.times[4]
        return self.rest_from is None or t < self.rest_from

    def box_scale(self, t: float) -> float:
        """Box side / initial side at time t: (Phi_min / Phi(t))^(1/3)."""
        return self.phi_ratio(t) ** (-1.0 / 3.0)

    def largest_box_jump(self, side: float) -> float:
        """The largest growth of a box side of ``side`` (its length at Phi_min) in one rehydration box change; 0 when
        the box never grows.

        Rehydration grows the box with the fibers' centres of mass fixed (see the module's docstring), so each change
        moves every periodic image by the growth at once: two fibers interlocked across a face of the box are pushed
        that far into each other in one step, across an edge sqrt(2) and across a corner sqrt(3) times that far
        (docs/flexible.md, "Box changes"). The changes fall at the multiples of box_every.
        """
        scales = self._change_scales(2)
        return side * max([0.0] + [b - a for a, b in zip(scales, scales[1:])])

    def largest_drying_jump(self, reach: float) -> float:
        """The most one drying box change can move two fibers into each other, for fibers whose centres of mass are at
        most ``reach`` apart when they touch (L + 2 b); 0 when the box never shrinks.

        Drying moves the centres affinely and keeps the shapes, so a change of scale f moves two fibers' centres d
        apart by (1 - f) d towards each other; their gap closes by the part of that along the contact normal, which
        is large for a fiber touching another with its end, or a curved one (docs/flexible.md, "Box changes").
        """
        scales = self._change_scales(0)
        return reach * max([0.0] + [1.0 - b / a for a, b in zip(scales, scales[1:])])

    def _change_scales(self, phase: int) -> list[float]:
        """box_scale at the box changes (the multiples of box_every) that bracket the drying (phase 0: t1..t2) or the
        rehydration (phase 2: t3..t4); none for a never-dried run."""
        if not self.drying:
            return []
        first, last = math.floor(self.times[phase] / self.box_every), math.ceil(self.times[phase + 1] / self.box_every)
        return [self.box_scale(k * self.box_every) for k in range(first, last + 1)]

    def box_update_steps(self, dt: float) -> int:
        """Steps between box changes (0: the box never changes)."""
        return int(round(self.box_every / dt)) if self.drying else 0

    @staticmethod
    def drying_time(alpha: float, ratio: float) -> float:
        """Time for alpha^(-10 t) to reach ``ratio``: ln(ratio) / (-10 ln alpha)."""
        return math.log(ratio) / (-10.0 * math.log(alpha))


NEVER_DRIED = Protocol(kind="none")
