"""Periodic deformable cell: homogeneous strain or stress control through the cell matrix h.

Grains move with ``x' = v + L x``, ``L = hdot h^-1`` (v is the fluctuating velocity); the cell vectors follow
``h' = hdot``.  Pair separations use the minimum image ``d = h (s - round(s))``, ``s = h^-1 (x_j - x_i)``; the
relative velocity of an image pair includes the affine part ``L d`` (this is what makes a sheared cell a
Lees-Edwards-like boundary: images across the top face move with the shear rate times the cell height).

Stress control of a diagonal component i (mixed control; others keep their prescribed rate): the strain
increment per step is ``gain (sigma_ii - target_ii) / k_n`` (expansion when the measured compression exceeds
the target), i.e. ``hdot_ii = that * h_ii / dt``, clipped to ``max_strain_rate``.  sigma is the Love-Weber
stress of the cell (compression positive).
"""
from __future__ import annotations

import numpy as np


def advance_cell(cell, dt) -> None:
    cell.h = cell.h + cell.hdot * dt


def servo_cell(cell, stress, kn, dt) -> None:
    for i in range(2):
        if not cell.stress_control[i, i]:
            continue
        de = cell.servo_gain * (stress[i, i] - cell.target_stress[i, i]) / kn
        rate = np.clip(de / dt, -cell.max_strain_rate, cell.max_strain_rate)
        cell.hdot[i, i] = rate * cell.h[i, i]
