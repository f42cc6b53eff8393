"""The calibration's uncertainty, carried by the rig, and its propagation into measurements.

A refractive calibration stores the covariance of its global parameters in the rig's metadata
(``parameter_covariance``: ``names`` and ``matrix``, SI units; see calibration.refractive). Any
measured quantity q(rig) then gets sigma^2 = J C J^T, with J = dq/dparameters from central
differences: each parameter moved by +- its own sigma (the measurement is linear over that range).
Parameter names: per camera its port's ``FREE`` parameters (a flat port: ``left.tilt_a``,
``left.tilt_b`` (normal (a, b, 1) / |(a, b, 1)|), ``left.interface_distance_m``; a dome:
``left.centre_x_m`` .. ``left.centre_z_m``), the same for ``right``; a shared interface's
``interface.tilt_a``, ``interface.tilt_b``, ``interface.distance_m``; ``n_water``, ``rig.rx`` ..
``rig.rz`` (rotation vector of R, rad), ``rig.tx_m`` .. ``rig.tz_m``, ``left.fx`` .. ``left.k3`` and
``right.fx`` .. ``right.k3``. Nothing here depends on the port type: each port moves its own
parameters (``free_values`` / ``with_free``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import HousingGeometryError, RigFileError
from ..geometry.camera import PinholeCamera
from ..geometry.dome import DomePort
from ..geometry.interface import FlatInterface
from ..geometry.ports import FlatPort
from ..geometry.poses import axis_angle_from_rotation, rotation_from_axis_angle
from ..geometry.refractive import RefractiveCamera
from ..geometry.rig import StereoRig

#: names in rig files written before the port distance had one name everywhere
LEGACY_NAMES = {"left.d_m": "left.interface_distance_m", "right.d_m": "right.interface_distance_m"}
#: the calibration's parameter names per camera (``left.<name>``, ``right.<name>``), in its order
INTRINSICS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")
PORT_PARAMETERS = tuple(dict.fromkeys(FlatPort.FREE + DomePort.FREE))
#: every parameter name :func:`perturbed` knows
PARAMETERS = ("n_water", *(f"rig.{k}" for k in ("rx", "ry", "rz", "tx_m", "ty_m", "tz_m")),
              *(f"{side}.{k}" for side in ("left", "right") for k in PORT_PARAMETERS + INTRINSICS),
              *(f"interface.{k}" for k in FlatInterface.FREE))


def calibration_covariance(rig: StereoRig) -> tuple[list, np.ndarray] | None:
    """(names, covariance (P, P)) stored with the rig, or None (no calibration covariance)."""
    data = rig.metadata.get("parameter_covariance")
    if data is None:
        return None
    try:
        names, C = list(data["names"]), np.array(data["matrix"], dtype=float)
    except (KeyError, TypeError, ValueError, OverflowError):
        raise RigFileError("metadata.parameter_covariance: expected names and a square matrix") from None
    names = [LEGACY_NAMES.get(n, n) if isinstance(n, str) else n for n in names]
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown:
        raise RigFileError(f"metadata.parameter_covariance: unknown parameter name {unknown[0]!r} (known: n_water, "
                           f"rig.rx .. rig.tz_m, interface.{'/'.join(FlatInterface.FREE)}, left. or right. + "
                           f"{', '.join(PORT_PARAMETERS + INTRINSICS)})")
    if C.shape != (len(names), len(names)) or not np.all(np.isfinite(C)):
        raise RigFileError(f"metadata.parameter_covariance: a {len(names)}x{len(names)} finite matrix expected, "
                           f"got shape {C.shape}")
    return names, C


def _camera_with(cam: RefractiveCamera, key: str, delta: float) -> RefractiveCamera:
    if key in INTRINSICS:
        K = cam.pinhole.K.copy()
        dist = cam.pinhole.dist.copy()
        where = {"fx": (0, 0), "fy": (1, 1), "cx": (0, 2), "cy": (1, 2)}
        if key in where:
            K[where[key]] += delta
        else:
            dist[{"k1": 0, "k2": 1, "p1": 2, "p2": 3, "k3": 4}[key]] += delta
        return replace(cam, pinhole=PinholeCamera(K=K, image_size=cam.pinhole.image_size, dist=dist))
    port = cam.port
    if port is None or key not in port.FREE:
        raise RigFileError(f"parameter {key}: the camera has no port with it "
                           f"({'no port' if port is None else port.kind + ' port: ' + ', '.join(port.FREE)})")
    return replace(cam, port=moved(port, key, delta))


def moved(part, key: str, delta: float):
    """A port or interface with its free parameter ``key`` moved by ``delta``."""
    values = part.free_values()
    values[part.FREE.index(key)] += delta
    return part.with_free(values)


def perturbed(rig: StereoRig, name: str, delta: float) -> StereoRig:
    """``rig`` with the parameter ``name`` (see the module docstring) moved by ``delta``."""

    if name == "n_water":
        if rig.interface is not None:
            return replace(rig, interface=replace(rig.interface, n_water=rig.interface.n_water + delta))
        cams = [replace(c, port=replace(c.port, n_water=c.port.n_water + delta)) if c.port else c
                for c in (rig.left, rig.right)]
        return replace(rig, left=cams[0], right=cams[1])
    if name.startswith("interface."):
        if rig.interface is None:
            raise RigFileError(f"parameter {name}: the rig has no shared interface")
        return replace(rig, interface=moved(rig.interface, name[len("interface."):], delta))
    if name.startswith("rig."):
        key = name[4:]
        if key in ("rx", "ry", "rz"):
            v = axis_angle_from_rotation(rig.R)
            v["xyz".index(key[1])] += delta
            return replace(rig, R=rotation_from_axis_angle(v))
        T = rig.T.copy()
        T["xyz".index(key[1])] += delta
        return replace(rig, T=T)
    side, _, key = name.partition(".")
    if side not in ("left", "right"):
        raise RigFileError(f"unknown calibration parameter {name!r}")
    return replace(rig, **{side: _camera_with(getattr(rig, side), key, delta)})


def calibration_sigma(rig: StereoRig, quantity) -> np.ndarray | None:
    """Standard deviation (same shape as ``quantity(rig)``) of ``quantity`` from the calibration's
    covariance, or None where the rig carries none."""
    cov = calibration_covariance(rig)
    if cov is None:
        return None
    names, C = cov
    sig = np.sqrt(np.clip(np.diag(C), 0.0, None))
    base = np.asarray(quantity(rig), dtype=float)
    J = np.zeros(base.shape + (len(names),))
    for j, (name, s) in enumerate(zip(names, sig)):
        if s == 0.0:
            continue
        for step in (s, s / 10):  # a step of a whole sigma may leave the valid housings (a dome centre
            try:                  # beyond its inner radius): the derivative is then taken closer in
                plus = np.asarray(quantity(perturbed(rig, name, step)), dtype=float)
                minus = np.asarray(quantity(perturbed(rig, name, -step)), dtype=float)
                break
            except HousingGeometryError:
                if step != s:
                    raise
        J[..., j] = (plus - minus) / (2 * step)
    return np.sqrt(np.einsum("...i,ij,...j->...", J, C, J))
