"""The Python-side wall servo (``walls.servo``) runs the compiled PFC rule on a ``Walls`` object."""
import numpy as np

from grainscale.state import WALL_NORMALS, Walls
from grainscale.walls import servo


def test_servo_moves_stress_walls_by_the_pfc_rule():
    # PFC manual servo: outward speed G (sigma - target), G = alpha L / (k N_c dt), clipped to max_speed; the
    # expected values are that formula written out here (exact to round-off, 1e-12 relative).
    w = Walls.box(0.0, 2.0, 0.0, 1.0)
    w.force[:] = [[-3.0, 0.1], [2.0, -0.2], [0.3, -5.0], [0.0, 1.0]]
    w.n_contacts[:] = [3, 0, 5, 2]
    w.set_stress_control(0, 1.0)
    w.set_stress_control(2, 2.0)
    w.set_stress_control(3, 0.2)
    w.set_velocity(1, 0.25)
    w.max_speed = 1e3
    kw, dt = 1e4, 1e-5
    sig = w.stress()
    L = np.array([w.height, w.height, w.width, w.width])
    expect = w.vel.copy()
    for i in (0, 2, 3):
        G = w.servo_alpha * L[i] / (kw * max(int(w.n_contacts[i]), 1) * dt)
        v = np.clip(G * (sig[i] - w.target_stress[i]), -w.max_speed, w.max_speed)
        expect[i] = v * WALL_NORMALS[i, 0 if i < 2 else 1]
    servo(w, kw, dt)
    assert np.allclose(w.vel, expect, rtol=1e-12, atol=0.0)
    assert w.vel[1] == 0.25             # a velocity-controlled wall keeps its velocity
    # the clip: a tiny max_speed caps every stress-controlled wall
    w.max_speed = 1e-3
    servo(w, kw, dt)
    assert np.all(np.abs(w.vel[[0, 2, 3]]) <= 1e-3 + 1e-18)
