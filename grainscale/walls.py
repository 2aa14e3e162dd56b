"""Four rigid, frictionless walls with servo control (PFC manual, "servo-controlled walls").

Grain-wall contact: linear spring ``F = k_w delta`` with ``delta = r - dist(x, wall)`` plus the normal
dashpot of the contact model (``c = 2 beta sqrt(m k_w)``); frictionless (the usual choice for biaxial and
oedometer samples, so that walls impose principal stresses).

Servo: a stress-controlled wall moves outward with ``v = G (sigma - sigma_target)``,
``G = alpha A / (k_w N_c dt)`` (A the wall length per unit thickness, N_c its contacts, alpha ~ 0.5 < 1 for
stability), clipped to ``max_speed``.  A strain-controlled wall moves with its prescribed velocity.

Only grains within ``r + skin`` of a wall at the last neighbour rebuild are checked (``candidates``); the
simulation rebuilds that list together with the Verlet list.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def wall_forces(pos, vel, radius, mass, cand, wpos, wvel, kw, beta, force, wforce, wcount, out):
    """Adds wall forces on candidate grains; wforce (4,2) = force on each wall; out = [elastic energy,
    dashpot power, max overlap ratio, argmax grain]."""
    eel = 0.0
    pw = 0.0
    mx = 0.0
    arg = -1
    for w in range(4):
        wforce[w, 0] = 0.0
        wforce[w, 1] = 0.0
        wcount[w] = 0
    for q in range(cand.shape[0]):
        i = cand[q]
        r = radius[i]
        for w in range(4):
            ax = 0 if w < 2 else 1
            sgn = 1.0 if (w == 0 or w == 2) else -1.0     # direction the wall pushes the grain
            gap = sgn * (pos[i, ax] - wpos[w])
            ov = r - gap
            if ov <= 0.0:
                continue
            v_in = -sgn * (vel[i, ax] - wvel[w])           # approach speed
            f = kw * ov
            if beta > 0.0:
                cn = 2.0 * beta * math.sqrt(mass[i] * kw)
                f += cn * v_in
                pw += cn * v_in * v_in
            force[i, ax] += sgn * f
            wforce[w, ax] -= sgn * f
            wcount[w] += 1
            eel += 0.5 * kw * ov * ov
            rr = ov / r
            if rr > mx or rr != rr:
                mx = rr
                arg = i
    out[0] = eel
    out[1] = pw
    out[2] = mx
    out[3] = arg


def candidates(pos, radius, wpos, skin) -> np.ndarray:
    """Grains within r + skin of any wall (int64 indices)."""
    x, y = pos[:, 0], pos[:, 1]
    gap = np.minimum.reduce([x - wpos[0], wpos[1] - x, y - wpos[2], wpos[3] - y])
    return np.nonzero(gap - radius < skin)[0].astype(np.int64)


@njit(cache=True)
def servo_wall_velocities(wpos, wvel, wmode, wtarget, walpha, wmaxspeed, kw, wforce, wcount, dt, lengths):
    """Compiled PFC servo for the stress-controlled walls (``wmode == 1``): outward speed G (sigma - target),
    G = alpha A / (k N_c dt), clipped to ``wmaxspeed``; ``lengths`` is (4,) scratch for the wall lengths."""
    lengths[0] = wpos[3] - wpos[2]
    lengths[1] = lengths[0]
    lengths[2] = wpos[1] - wpos[0]
    lengths[3] = lengths[2]
    for w in range(4):
        if wmode[w] == 1:
            ax = 0 if w < 2 else 1
            nrm = -1.0 if (w == 0 or w == 2) else 1.0
            fnorm = wforce[w, ax] * nrm
            sig = fnorm / lengths[w]
            nc = max(wcount[w], 1)
            G = walpha * lengths[w] / (kw * nc * dt)
            v = G * (sig - wtarget[w])
            v = max(-wmaxspeed, min(wmaxspeed, v))
            wvel[w] = v * nrm


def servo(walls, kw, dt) -> None:
    """Set the velocity of the stress-controlled walls from their stress error (PFC servo): the compiled rule
    ``servo_wall_velocities`` on a ``Walls`` object (its ``force`` is the (4, 2) wall force the stress is read
    from, as ``Walls.stress``)."""
    mode = np.array([1 if m == "stress" else 0 for m in walls.mode], np.int64)
    servo_wall_velocities(walls.pos, walls.vel, mode, np.asarray(walls.target_stress, float),
                          float(walls.servo_alpha), float(walls.max_speed), float(kw), walls.force,
                          np.asarray(walls.n_contacts, np.int64), float(dt), np.zeros(4))


def outside(pos, radius, wpos, tol=0.0) -> np.ndarray:
    """Grains whose centre is outside the box (by more than tol)."""
    x, y = pos[:, 0], pos[:, 1]
    return np.nonzero((x < wpos[0] - tol) | (x > wpos[1] + tol) | (y < wpos[2] - tol) | (y > wpos[3] + tol))[0]
