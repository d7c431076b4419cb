"""Engine state: plain arrays with a leading replica axis (R, N, ...), R = 1 by default."""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..physics import quaternion


class ArrayState:
    """Shared behaviour of the engine states (rigid ``State``, flexible ``FlexibleState``): dataclasses of
    arrays with a leading replica axis plus the scalars ``step`` and ``has_history``."""

    @property
    def orientation(self) -> np.ndarray:
        """Unit axes p (R, N, 3) from the quaternions (Eq. 2.41)."""
        return quaternion.axis(self.quaternion)

    @property
    def unwrapped_position(self) -> np.ndarray:
        return self.position - self.unwrap_shift

    @property
    def n_replicas(self) -> int:
        return self.position.shape[0]

    def copy(self):
        return type(self)(**{f.name: (np.array(v, copy=True) if isinstance(v, np.ndarray) else v)
                             for f in fields(self) for v in [getattr(self, f.name)]})

    def select(self, replicas: list[int]):
        """The state of the replicas ``replicas`` only (copies, in that order)."""
        index = np.asarray(replicas, dtype=int)
        return type(self)(**{f.name: (np.array(v[index]) if isinstance(v, np.ndarray) else v)
                             for f in fields(self) for v in [getattr(self, f.name)]})

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Flat mapping for checkpoints (np.savez)."""
        return {f.name: np.asarray(getattr(self, f.name)) for f in fields(self)}

    @classmethod
    def from_arrays(cls, arrays):
        """Inverse of to_arrays; fields with a default may be missing (checkpoints of older versions)."""
        kwargs = {}
        for f in fields(cls):
            if f.name not in arrays:
                continue
            value = np.asarray(arrays[f.name])
            if f.name == "step":
                value = int(value)
            elif f.name == "has_history":
                value = bool(value)
            else:
                value = np.array(value, dtype=float)
            kwargs[f.name] = value
        return cls(**kwargs)


@dataclass
class State(ArrayState):
    """Everything needed to continue a run exactly (positions, frames, Adams-Bashforth history, box).

    Shapes: R replicas of N fibers. ``position`` holds wrapped centres; ``unwrap_shift`` the accumulated shift
    added by wrapping, so unwrapped centres are position - unwrap_shift. ``velocity_prev`` and
    ``quaternion_rate_prev`` are the previous step's rates for AB2 (Eqs. 2.83-2.84); ``has_history`` is
    False before the first (Euler) step. In the inertial model (mass > 0) ``velocity_prev`` and
    ``angular_velocity`` are the fibers' current translational and angular velocities.
    """

    position: np.ndarray  # (R, N, 3)
    quaternion: np.ndarray  # (R, N, 4)
    velocity_prev: np.ndarray  # (R, N, 3)
    quaternion_rate_prev: np.ndarray  # (R, N, 4)
    unwrap_shift: np.ndarray  # (R, N, 3)
    box: np.ndarray  # (R, 3)
    le_offset: np.ndarray  # (R,)
    strain: np.ndarray  # (R,)
    step: int = 0
    has_history: bool = False
    angular_velocity: np.ndarray | None = None  # (R, N, 3), the inertial model's state (appendix A)

    def __post_init__(self):
        if self.angular_velocity is None:
            self.angular_velocity = np.zeros_like(self.position)

    @property
    def n_fibers(self) -> int:
        return self.position.shape[1]

    @classmethod
    def fresh(cls, position: np.ndarray, quat: np.ndarray, box: np.ndarray) -> "State":
        """A state at step 0 without history. position (R, N, 3), quat (R, N, 4), box (R, 3)."""
        R, N, _ = position.shape
        return cls(
            position=np.array(position, dtype=float),
            quaternion=quaternion.normalise(np.array(quat, dtype=float)),
            velocity_prev=np.zeros((R, N, 3)),
            quaternion_rate_prev=np.zeros((R, N, 4)),
            unwrap_shift=np.zeros((R, N, 3)),
            box=np.array(box, dtype=float).reshape(R, 3),
            le_offset=np.zeros(R),
            strain=np.zeros(R),
        )
