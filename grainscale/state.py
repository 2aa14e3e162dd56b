"""State of a 2D DEM of disks, as small dataclasses of struct-of-arrays.

Per unit thickness (2D, plane): a disk of radius r and density rho has mass ``m = rho pi r^2`` (kg/m) and
moment of inertia ``I = m r^2 / 2``.  Positions in m, velocities in m/s, forces in N/m (force per metre of
thickness; written N below as in PFC2D, where the thickness is 1 m).

* ``Grains``: positions, velocities, forces, radius, mass, inertia, rotation, spin, torque, fixed mask.
* ``Walls``: four rigid, frictionless lines x_min, x_max, y_min, y_max; each is strain- (velocity-) or
  stress-controlled by a servo (PFC manual, "servo-mechanism": ``v = G (sigma_measured - sigma_target)``,
  ``G = alpha A / (k_n N_c dt)``, clipped to a maximum speed).
* ``PeriodicCell``: cell matrix ``h`` (columns are the cell vectors), its rate ``hdot``; the velocity
  gradient is ``L = hdot h^-1``.  Grains move with the affine field ``L x`` plus their fluctuating velocity
  (stored in ``Grains.vel``); positions are wrapped into the cell.  Mixed strain/stress control per diagonal
  component.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

WALL_NAMES = ("x_min", "x_max", "y_min", "y_max")
# outward normal of each wall of the box (the direction in which it pushes when it moves out)
WALL_NORMALS = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])


@dataclass
class Grains:
    pos: np.ndarray            # (N, 2) m
    vel: np.ndarray            # (N, 2) m/s (fluctuating part in a periodic cell)
    force: np.ndarray          # (N, 2) N/m, net force of the current step
    radius: np.ndarray         # (N,) m
    mass: np.ndarray           # (N,) kg/m
    inertia: np.ndarray        # (N,) kg m
    theta: np.ndarray          # (N,) rad
    omega: np.ndarray          # (N,) rad/s
    torque: np.ndarray         # (N,) N m / m
    fixed: np.ndarray          # (N,) bool: velocity prescribed (not integrated)

    @classmethod
    def create(cls, pos, radius, density: float = 2650.0, vel=None) -> "Grains":
        """Grains from centres (N,2) and radii (N,) with a solid density (kg/m^3)."""
        pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 2)
        radius = np.ascontiguousarray(radius, dtype=np.float64).reshape(-1)
        n = len(radius)
        if pos.shape[0] != n:
            raise ValueError(f"pos has {pos.shape[0]} rows but radius has {n} entries; expected equal")
        if n and not np.all(radius > 0):
            raise ValueError(f"radius must be > 0 m; got min {radius.min():.3g} m")
        if not (density > 0):
            raise ValueError(f"density = {density} kg/m^3; expected > 0")
        if not np.all(np.isfinite(pos)):
            raise ValueError("pos contains non-finite values; expected finite positions in m")
        mass = density * np.pi * radius ** 2
        v = np.zeros((n, 2)) if vel is None else np.ascontiguousarray(vel, dtype=np.float64).reshape(n, 2).copy()
        return cls(pos=pos.copy(), vel=v, force=np.zeros((n, 2)), radius=radius.copy(), mass=mass,
                   inertia=0.5 * mass * radius ** 2, theta=np.zeros(n), omega=np.zeros(n), torque=np.zeros(n),
                   fixed=np.zeros(n, dtype=np.bool_))

    @property
    def n(self) -> int:
        return len(self.radius)

    def nbytes(self) -> int:
        return sum(getattr(self, f).nbytes for f in self.__dataclass_fields__)

    def state_dict(self) -> dict:
        return {f: getattr(self, f).copy() for f in self.__dataclass_fields__}

    @classmethod
    def from_state_dict(cls, d: dict) -> "Grains":
        return cls(**{f: np.ascontiguousarray(d[f]).copy() for f in cls.__dataclass_fields__})


@dataclass
class Walls:
    """Four rigid frictionless walls.  ``pos`` = [x_min, x_max, y_min, y_max] (m).

    ``mode[w]`` is "velocity" (``vel[w]`` prescribed, m/s, positive = +x/+y), or "stress" (servo towards
    ``target_stress[w]`` in Pa, compression positive).  ``force`` (4, 2) is the force the grains exert on each
    wall in the current step; ``normal_force`` its outward component (positive when grains push the wall out).
    """
    pos: np.ndarray
    vel: np.ndarray = field(default_factory=lambda: np.zeros(4))
    mode: list = field(default_factory=lambda: ["velocity"] * 4)
    target_stress: np.ndarray = field(default_factory=lambda: np.zeros(4))
    servo_alpha: float = 0.5          # PFC relaxation factor of the servo gain
    max_speed: float = 1.0            # m/s, clip of the servo velocity
    stiffness: float | None = None    # wall normal stiffness, N/m (default: the contact kn)
    force: np.ndarray = field(default_factory=lambda: np.zeros((4, 2)))
    n_contacts: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=np.int64))

    def __post_init__(self):
        self.pos = np.asarray(self.pos, dtype=np.float64).copy()
        self.vel = np.asarray(self.vel, dtype=np.float64).copy()
        self.target_stress = np.asarray(self.target_stress, dtype=np.float64).copy()
        self.mode = list(self.mode)
        if self.pos.shape != (4,):
            raise ValueError(f"Walls.pos must be [x_min, x_max, y_min, y_max] (m); got shape {self.pos.shape}")
        if not (self.pos[1] > self.pos[0] and self.pos[3] > self.pos[2]):
            raise ValueError(f"Walls.pos = {self.pos.tolist()} m; expected x_min < x_max and y_min < y_max")
        for m in self.mode:
            if m not in ("velocity", "stress"):
                raise ValueError(f"Walls.mode entry {m!r}; expected 'velocity' or 'stress'")

    @classmethod
    def box(cls, x_min, x_max, y_min, y_max, **kw) -> "Walls":
        return cls(pos=np.array([x_min, x_max, y_min, y_max], dtype=np.float64), **kw)

    @property
    def width(self) -> float:
        return float(self.pos[1] - self.pos[0])

    @property
    def height(self) -> float:
        return float(self.pos[3] - self.pos[2])

    @property
    def area(self) -> float:
        return self.width * self.height

    @property
    def normal_force(self) -> np.ndarray:
        """Outward normal force on each wall (N/m), positive in compression."""
        return np.einsum("wk,wk->w", self.force, WALL_NORMALS)

    def stress(self) -> np.ndarray:
        """Normal stress on each wall (Pa, compression positive): normal force / wall length."""
        L = np.array([self.height, self.height, self.width, self.width])
        return self.normal_force / L

    def set_stress_control(self, wall: int | str, target_pa: float):
        w = WALL_NAMES.index(wall) if isinstance(wall, str) else int(wall)
        self.mode[w] = "stress"
        self.target_stress[w] = float(target_pa)

    def set_velocity(self, wall: int | str, vel_m_s: float):
        w = WALL_NAMES.index(wall) if isinstance(wall, str) else int(wall)
        self.mode[w] = "velocity"
        self.vel[w] = float(vel_m_s)

    def set_strain_rate(self, wall: int | str, rate_1_s: float):
        """Strain control: the wall moves inward (rate > 0 = compression) at ``rate * L / 2``, L the current
        sample size across it (both opposite walls at this rate give a strain rate ``rate``).  The velocity is
        set now; call again to follow a shrinking sample at constant true strain rate."""
        w = WALL_NAMES.index(wall) if isinstance(wall, str) else int(wall)
        L = self.width if w < 2 else self.height
        self.set_velocity(w, -float(rate_1_s) * 0.5 * L * WALL_NORMALS[w, 0 if w < 2 else 1])

    def state_dict(self) -> dict:
        return {"pos": self.pos.copy(), "vel": self.vel.copy(), "target_stress": self.target_stress.copy(),
                "mode": np.array([1 if m == "stress" else 0 for m in self.mode]),
                "servo_alpha": self.servo_alpha, "max_speed": self.max_speed,
                "stiffness": -1.0 if self.stiffness is None else float(self.stiffness),
                "force": self.force.copy()}

    @classmethod
    def from_state_dict(cls, d: dict) -> "Walls":
        st = float(d["stiffness"])
        return cls(pos=np.array(d["pos"]), vel=np.array(d["vel"]), target_stress=np.array(d["target_stress"]),
                   mode=["stress" if int(m) else "velocity" for m in np.asarray(d["mode"])],
                   servo_alpha=float(d["servo_alpha"]), max_speed=float(d["max_speed"]),
                   stiffness=None if st < 0 else st, force=np.array(d["force"]))


def inverse_2x2(h: np.ndarray) -> np.ndarray:
    """Inverse of a 2x2 cell matrix in closed form (a LAPACK call costs ~5 us, several per DEM step): a diagonal
    matrix as ``diag(1/a, 1/d)`` (bit-identical to the LU inverse), otherwise ``[[d, -b], [-c, a]] / det``."""
    a, b = float(h[0, 0]), float(h[0, 1])
    c, d = float(h[1, 0]), float(h[1, 1])
    if b == 0.0 and c == 0.0:
        return np.array([[1.0 / a, 0.0], [0.0, 1.0 / d]])
    det = a * d - b * c
    return np.array([[d / det, -b / det], [-c / det, a / det]])


@dataclass
class PeriodicCell:
    """Periodic deformable cell.  ``h`` (2,2): columns are the two cell vectors (m).  ``hdot``: its rate.

    Stress control: where ``stress_control[i, i]`` is True, ``hdot[i, i]`` is set each step by a servo
    towards ``target_stress[i, i]`` (Pa, compression positive), clipped to ``max_strain_rate`` (1/s).
    Other components of ``hdot`` are prescribed (homogeneous strain control; a simple shear is
    ``hdot[0, 1] != 0``, the Lees-Edwards-like case).
    """
    h: np.ndarray
    hdot: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))
    target_stress: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))
    stress_control: np.ndarray = field(default_factory=lambda: np.zeros((2, 2), dtype=np.bool_))
    max_strain_rate: float = 1.0
    servo_gain: float = 0.5   # relaxation factor: strain increment per step = gain * stress error / modulus
    stress: np.ndarray = field(default_factory=lambda: np.zeros((2, 2)))   # last Love-Weber stress (Pa)

    def __post_init__(self):
        self.h = np.asarray(self.h, dtype=np.float64).reshape(2, 2).copy()
        self.hdot = np.asarray(self.hdot, dtype=np.float64).reshape(2, 2).copy()
        self.target_stress = np.asarray(self.target_stress, dtype=np.float64).reshape(2, 2).copy()
        self.stress_control = np.asarray(self.stress_control, dtype=np.bool_).reshape(2, 2).copy()
        if not np.linalg.det(self.h) > 0:
            raise ValueError(f"PeriodicCell.h = {self.h.tolist()} m; expected a positive determinant")

    @classmethod
    def rectangle(cls, width, height, **kw) -> "PeriodicCell":
        return cls(h=np.array([[width, 0.0], [0.0, height]]), **kw)

    @property
    def area(self) -> float:
        return float(np.linalg.det(self.h))

    @property
    def hinv(self) -> np.ndarray:
        return inverse_2x2(self.h)

    @property
    def velocity_gradient(self) -> np.ndarray:
        return self.hdot @ self.hinv

    def min_image(self, d: np.ndarray) -> np.ndarray:
        """Minimum-image version of separation vectors d (..., 2)."""
        s = d @ self.hinv.T
        s -= np.round(s)
        return s @ self.h.T

    def shift(self, xi: np.ndarray, xj: np.ndarray) -> np.ndarray:
        """Integer image (2,) n such that ``xj + h n - xi`` is the minimum-image separation."""
        s = self.hinv @ (np.asarray(xj) - np.asarray(xi))
        return -np.round(s).astype(np.int64)

    def wrap(self, pos: np.ndarray) -> None:
        s = pos @ self.hinv.T
        s -= np.floor(s)
        pos[:] = s @ self.h.T

    def perpendicular_widths(self) -> np.ndarray:
        """Distances between opposite faces of the cell (m)."""
        A = self.area
        return np.array([A / np.linalg.norm(self.h[:, 1]), A / np.linalg.norm(self.h[:, 0])])

    def state_dict(self) -> dict:
        return {"h": self.h.copy(), "hdot": self.hdot.copy(), "target_stress": self.target_stress.copy(),
                "stress_control": self.stress_control.copy(), "max_strain_rate": self.max_strain_rate,
                "servo_gain": self.servo_gain, "stress": self.stress.copy()}

    @classmethod
    def from_state_dict(cls, d: dict) -> "PeriodicCell":
        return cls(h=np.array(d["h"]), hdot=np.array(d["hdot"]), target_stress=np.array(d["target_stress"]),
                   stress_control=np.array(d["stress_control"]), max_strain_rate=float(d["max_strain_rate"]),
                   servo_gain=float(d["servo_gain"]), stress=np.array(d["stress"]))
