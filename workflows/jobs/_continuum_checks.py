"""Scene-level checks of the ``continuum`` job: Biot material consistency told in scene keys, mesh files.

A Biot set is consistent (Wang 2000 sec. 2.7; :meth:`continuum.BiotMaterial.check`) when ``0 < B <= 1`` and
``nu < nu_u < 0.5``, with ``B = alpha M / Ku``, ``Ku = K3D + alpha^2 M``.  The Lame ``lambda`` of the solver's
law is ``K - G`` in plane strain (``K = K2D``) and ``K - 2G/3`` in 3D (``K = K3D``); ``lambda < 0`` means a
drained Poisson ratio ``nu = lambda / (2 (lambda + G)) < 0``.  With a small ``K3D`` the Skempton coefficient
exceeds 1 (``B > 1`` exactly when ``K3D < alpha (1 - alpha) M``), which is how ``K < G`` usually shows.
"""
from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

from workflows.schema import SceneError

log = logging.getLogger("workflows.jobs.continuum_job")

__all__ = ["consistent_material", "mesh_file"]


def consistent_material(mat, keys: dict, where: str, allow_textbook: bool):
    """``mat`` after the consistency check of :meth:`continuum.BiotMaterial.check`, its failures told in scene
    keys.  One rule in every scene: ``[continuum] allow_textbook = true`` admits (with a warning) a published set
    that fails ``B <= 1`` or ``nu < nu_u < 0.5`` with an ordinary frame, lambda >= 0; a failing set with lambda < 0
    (K2D < G in plane strain, K3D < 2G/3 in 3D: a frame with nu < 0, never a textbook soil) is always rejected."""
    from continuum.errors import MaterialError

    try:
        dataclasses.replace(mat, allow_textbook=False).check()
        return mat
    except MaterialError as exc:
        problem = str(exc).removeprefix("impossible Biot material: ").split(" (pass allow_textbook")[0]
        problem = problem.split("; the cause:")[0]
    keys_text = ", ".join(f"{k} = {keys[k]:g}" for k in ("bulk_modulus_pa", "shear_modulus_pa", "biot_alpha",
                                                         "biot_modulus_pa"))
    head = f"impossible Biot material: scene keys {where} {keys_text}"
    if mat.lam < 0:
        law, rule, need = (("plane strain", "K - G", "bulk_modulus_pa >= shear_modulus_pa") if mat.dim == 2 else
                           ("3D", "K - 2G/3", "bulk_modulus_pa >= 2/3 shear_modulus_pa"))
        raise SceneError(f"{where} shear_modulus_pa", keys["shear_modulus_pa"], need, message=(
            f"{head} give {law} lambda = {rule} = {mat.lam:.6g} Pa < 0 because K < {rule[4:]} (drained Poisson "
            f"ratio nu = {mat.nu:.3g} < 0), which breaks the consistency rule {problem}.  Expected {need} "
            "(lambda >= 0, both in Pa); [continuum] allow_textbook = true admits only published sets with "
            "lambda >= 0"))
    if allow_textbook:
        log.warning("%s: %s (admitted by [continuum] allow_textbook = true)", head, problem)
        return mat
    raise SceneError(f"{where} bulk_modulus_pa", keys["bulk_modulus_pa"], "a consistent Biot set", message=(
        f"{head} (lambda = {mat.lam:.6g} Pa): {problem}; set [continuum] allow_textbook = true to admit a "
        "published textbook set that breaks this rule"))


def mesh_file(cfg: dict, origin: str) -> Path:
    """The ``[continuum] mesh`` file of a custom problem, relative paths from the scene file's folder."""
    from workflows.jobs.continuum_job import MESH_SUFFIXES

    p = Path(cfg["mesh"])
    if not p.is_absolute() and not p.exists() and origin and not origin.startswith("builtin:"):
        p = Path(origin).parent / p
    if not p.is_file():
        raise SceneError("[continuum] mesh", cfg["mesh"], "an existing mesh file",
                         message=f"scene key [continuum] mesh = {cfg['mesh']!r}: no such file ({p}); expected a "
                                 "mesh file (" + ", ".join(MESH_SUFFIXES) + ")")
    return p
