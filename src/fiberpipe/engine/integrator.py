"""Time integration of one replica: Adams-Bashforth 2 for the deterministic rates (thesis Eqs. 2.83-2.84), a named
scheme for the Brownian increment, quaternion renormalisation.

An ``Integrator`` turns the rates of one step into increments and says which rate the AB2 history keeps. Schemes
(scene key ``noise``, NOISE_SCHEMES):

* ``ab2`` (the thesis's): AB2 on the whole velocity, noise included, dt (1.5 v_n - 0.5 v_(n-1)) with
  v = v_det + v_B. The Brownian displacement of one step then has 2.5x the Euler variance and is correlated with
  the next one: over m steps the variance is (m + 1.5) 2 D dt instead of m 2 D dt (the mean-square displacement
  read from frames m steps apart is biased by +1.5/m), and the larger single kicks set the contact stability limit.
* ``euler``: AB2 on the deterministic rates only, the Brownian increment Euler-Maruyama, dt v_B = sqrt(2 D dt) xi
  per step, kept out of the history: weakly first-order consistent (Ito; the quaternion renormalisation supplies
  the drift of rotational diffusion on the sphere), the deterministic part stays second order.

Integrators (scene key ``integrator``, INTEGRATORS):

* ``ab2``: the contact forces are deterministic rates like the flow's, in the AB2 history (the thesis's); the
  repulsion's stiffness then sets the step (dt < ~0.036/(a_rep^2 D_perp*), docs/speed_accuracy.md).
* ``split``: an operator split for stiff contacts (docs/simulator.md, "Stiff contacts"). The flow and Jeffery
  rates advance by AB2; the Brownian increment is Euler-Maruyama (noise ``euler``, required); the contact forces
  are those of RigidModel.interactions with the repulsion replaced by its mean over one step of each pair's exact
  normal relaxation (physics.forces.step_mean_repulsion, at a mobility shared among stiff pairs), applied as dt x rate outside
  the history. Weak order 1; the contact part deterministic order 1, the flow part 2.

A further scheme is a new entry of NOISE_SCHEMES / INTEGRATORS here and of the kernels' branch in fiber_integrate
(kernels/rigid.cu).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import space
from ..physics import quaternion

NOISE_SCHEMES = ("ab2", "euler")
NOISE_SCHEME_CODES = {name: k for k, name in enumerate(NOISE_SCHEMES)}
"""Codes of the schemes in the kernels' parameter block (kernels/rigid.cu P_NOISE_SCHEME)."""
INTEGRATORS = ("ab2", "split")
INTEGRATOR_CODES = {name: k for k, name in enumerate(INTEGRATORS)}
"""Codes of the integrators in the kernels' parameter block (kernels/rigid.cu P_INTEGRATOR)."""

AB2_NOISE_VARIANCE_FACTOR = 1.5**2 + 0.5**2
"""Variance of one AB2 Brownian increment dt (1.5 xi_n - 0.5 xi_(n-1)) over the Euler one dt xi_n (2.5)."""


def ab2_increment(rate: np.ndarray, previous: np.ndarray, dt: float, has_history: bool) -> np.ndarray:
    """dt (1.5 x'_n - 0.5 x'_(n-1)), or dt x'_n on the first step."""
    if not has_history:
        return dt * rate
    return dt * (1.5 * rate - 0.5 * previous)


@dataclass(frozen=True)
class Integrator:
    """The step rule: the integrator (INTEGRATORS) and the Brownian increment (NOISE_SCHEMES)."""

    noise: str = "ab2"
    scheme: str = "ab2"

    def __post_init__(self):
        if self.noise not in NOISE_SCHEMES:
            raise ValueError(f"noise scheme must be one of {NOISE_SCHEMES}, got {self.noise!r}")
        if self.scheme not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {self.scheme!r}")
        if self.scheme == "split" and self.noise != "euler":
            raise ValueError("the split integrator takes the Euler-Maruyama Brownian increment (noise 'euler')")

    @property
    def relaxes_contacts(self) -> bool:
        """Contact forces are step means of the pair flows, applied outside the AB2 history (``split``)."""
        return self.scheme == "split"

    @property
    def brownian_variance_factor(self) -> float:
        """Variance of one step's Brownian increment relative to 2 D dt (2.5 for ab2 after the first step, 1 for euler)."""
        return AB2_NOISE_VARIANCE_FACTOR if self.noise == "ab2" else 1.0

    def split(self, flow, contact, brownian):
        """(rate integrated by AB2 and kept as its history, rate added as dt x rate outside the history or None).

        ``ab2`` integrator: the deterministic rate flow + contact, then by the noise scheme: ab2 (deterministic +
        brownian, None), euler (deterministic, brownian), no noise (brownian None) (deterministic, None).
        ``split``: (flow, contact + brownian), or (flow, contact) without noise.
        Backends apply it to velocities and to angular velocities (before the quaternion rate, which is linear in them).
        """
        if self.relaxes_contacts:
            return flow, (contact if brownian is None else contact + brownian)
        deterministic = flow + contact
        if brownian is None:
            return deterministic, None
        if self.noise == "ab2":
            return deterministic + brownian, None
        return deterministic, brownian


AB2_ALL = Integrator("ab2")


def advance_replica(position, quat, velocity, quat_rate, velocity_prev, quat_rate_prev, box, offset, shear_rate, dt, has_history,
                    euler_velocity=None, euler_quat_rate=None):
    """One step of one replica. Returns (unwrapped_new, wrapped_new, quat_new, offset_new, shift, velocity_history).

    ``velocity`` and ``quat_rate`` advance by AB2 and are the next step's history; ``euler_*`` (the second output of
    Integrator.split, or None) add dt x rate outside the history. The Lees-Edwards offset is advanced first and
    positions are wrapped with the new offset; a fiber that re-enters through a z face has its stored velocity
    shifted by -crossings * shear_rate * L_z (in x) so the next AB2 step sees a history consistent with its new
    image (the thesis's code skipped this).
    """
    dx = ab2_increment(velocity, velocity_prev, dt, has_history)
    dq = ab2_increment(quat_rate, quat_rate_prev, dt, has_history)
    if euler_velocity is not None:
        dx = dx + dt * euler_velocity
    if euler_quat_rate is not None:
        dq = dq + dt * euler_quat_rate
    unwrapped = position + dx
    quat_new = quaternion.normalise(quat + dq)
    offset_new = space.advance_offset(offset, shear_rate, box, dt)
    wrapped, shift, crossings = space.wrap(unwrapped, box, offset_new)
    history = velocity.copy()
    if shear_rate != 0.0:
        history[:, 0] -= crossings * shear_rate * box[2]
    return unwrapped, wrapped, quat_new, offset_new, shift, history


DETERMINISTIC_TURN_LIMIT = 0.5
"""Radians: a fiber axis turned this much in one step by the deterministic rates means a step far too large."""
MAX_TURN_LIMIT = 0.5 * np.pi
"""Radians: no step is trusted to turn an axis by more than a right angle, however large its noise."""
FALSE_ALARM_PER_FIBER_STEP = 1e-9
"""Probability per fiber and step that the Brownian rotation alone exceeds its share of the orientation-jump limit."""


def orientation_jump_limit(rotational_diffusivity: float, dt: float, integrator: Integrator = AB2_ALL,
                           false_alarm: float = FALSE_ALARM_PER_FIBER_STEP) -> float:
    """Largest believable turn of a fiber axis in one step (radians): DETERMINISTIC_TURN_LIMIT + theta_B.

    The two components of one step's Brownian rotation vector normal to the axis are independent Gaussians of
    variance 2 k D_R* dt (k = integrator.brownian_variance_factor: 1 for euler, 2.5 for ab2), so the turn they
    give, theta, has theta^2/(2 k D_R* dt) ~ chi^2 with 2 degrees of freedom and P(theta > t) = exp(-t^2/(4 k D_R* dt)).
    theta_B = sqrt(4 k D_R* dt ln(1/false_alarm)) is exceeded with probability ``false_alarm``; a finite rotation
    turns the axis by at most its angle, and the deterministic and Brownian parts add at most their angles, so a
    step that turns an axis by more than the limit has either a deterministic turn above 0.5 rad or a Brownian tail
    of probability below ``false_alarm``. Without noise the limit is the deterministic 0.5 rad. It is capped at
    MAX_TURN_LIMIT: a step whose Brownian tail alone reaches ~1 rad (k D_R* dt > 0.014) resolves nothing of the
    rotational diffusion, and the check then stops it rather than trusting it.
    """
    theta_b = np.sqrt(4.0 * integrator.brownian_variance_factor * rotational_diffusivity * dt * np.log(1.0 / false_alarm))
    return float(min(DETERMINISTIC_TURN_LIMIT + theta_b, MAX_TURN_LIMIT))


def orientation_jump_cos(limit: float) -> float:
    """cos of the limit (the check is p_old . p_new < cos)."""
    return float(np.cos(limit))
