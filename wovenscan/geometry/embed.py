"""Initial 3D embeddings of a corner's development: generalized cones ``x = r * gamma(theta)``.

A corner's development is a plane sector of total angle ``Theta = n*pi/2`` around the
centre, in polar coordinates ``(r, theta)``. For any curve ``gamma`` on the unit sphere
whose length is ``Theta``, parametrized by arc length, the map
``(r, theta) -> r * gamma(theta)`` is an isometry of the development onto a developable
cone with apex at the centre (radial lines stay straight and keep their length; the
circle of radius r keeps its length ``r*Theta``). We use

- ``n < 4``: a circle of latitude (a right circular cone, opening towards -z),
  ``gamma = normalize(cos phi, sin phi, -c)`` with ``2*pi/sqrt(1+c^2) = Theta``;
- ``n = 4``: the equator (the flat sheet);
- ``n > 4``: a k-fold wave around the equator,
  ``gamma = normalize(cos phi, sin phi, A*(sin(k phi) + eps*sin((k+1) phi + psi)))``
  with ``A`` solved so the length is ``Theta`` (the "wavy saddle"); ``eps`` is the
  symmetry-breaking amplitude and ``psi`` a seeded phase.

So the smooth surface is exactly isometric to the development for every n; a triangle
mesh placed on it has exact radial edges and chord errors O(h^2 * curvature) elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import GeometryError, InputError

# 8-point Gauss-Legendre rule on [-1, 1]
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_N_PANELS = 2048


@dataclass(frozen=True)
class ConeCurve:
    """A closed curve on the unit sphere of length ``Theta``, parametrized by ``phi``.

    ``gamma(phi) = p(phi)/|p(phi)|`` with ``p = (cos phi, sin phi, z(phi))`` and
    ``z(phi) = -c + A*(sin(k*phi) + eps*sin((k+1)*phi + psi))``.
    """

    kind: str
    theta_total: float
    c: float = 0.0
    A: float = 0.0
    k: int = 0
    eps: float = 0.0
    psi: float = 0.0

    # -- the curve -------------------------------------------------------------------
    def _z(self, phi):
        z = np.full_like(phi, -self.c)
        if self.A:
            z = z + self.A * (np.sin(self.k * phi) + self.eps * np.sin((self.k + 1) * phi + self.psi))
        return z

    def _dz(self, phi):
        if not self.A:
            return np.zeros_like(phi)
        k = self.k
        return self.A * (k * np.cos(k * phi) + self.eps * (k + 1) * np.cos((k + 1) * phi + self.psi))

    def gamma(self, phi) -> np.ndarray:
        """``(..., 3)`` points on the unit sphere."""
        phi = np.asarray(phi, dtype=np.float64)
        p = np.stack([np.cos(phi), np.sin(phi), self._z(phi)], axis=-1)
        return p / np.linalg.norm(p, axis=-1, keepdims=True)

    def speed(self, phi) -> np.ndarray:
        """``|d gamma / d phi|``."""
        # |d/dphi (p/|p|)| with p = (cos, sin, z):  sqrt(1 + z^2 + z'^2) / (1 + z^2)
        phi = np.asarray(phi, dtype=np.float64)
        z = self._z(phi)
        dz = self._dz(phi)
        q = 1.0 + z * z
        return np.sqrt(q + dz * dz) / q

    def arclength(self, phi0, phi1) -> np.ndarray:
        """Length of the curve between ``phi0`` and ``phi1`` (8-point Gauss-Legendre;
        exact to rounding when ``|phi1 - phi0|`` is one panel)."""
        phi0 = np.asarray(phi0, dtype=np.float64)
        phi1 = np.asarray(phi1, dtype=np.float64)
        half = 0.5 * (phi1 - phi0)
        mid = 0.5 * (phi1 + phi0)
        nodes = mid[..., None] + half[..., None] * _GL_X
        return half * (self.speed(nodes) @ _GL_W)

    def _panels(self):
        edges = np.linspace(0.0, 2 * math.pi, _N_PANELS + 1)
        seg = self.arclength(edges[:-1], edges[1:])
        return edges, np.concatenate([[0.0], np.cumsum(seg)])

    def length(self) -> float:
        return float(self._panels()[1][-1])

    # -- arc-length parametrization ---------------------------------------------------
    def phi_of_theta(self, theta) -> np.ndarray:
        """Invert the arc length: ``phi`` with ``s(phi) = theta`` (theta taken mod Theta)."""
        theta = np.mod(np.asarray(theta, dtype=np.float64), self.theta_total)
        if self.A == 0.0:  # constant speed: closed form
            return theta * (2 * math.pi / self.theta_total)
        edges, S = self._panels()
        scale = self.theta_total / S[-1]  # absorbs the (rounding-level) length mismatch
        Ss = S * scale
        j = np.clip(np.searchsorted(Ss, theta, side="right") - 1, 0, _N_PANELS - 1)
        # cubic Hermite guess (d phi / d theta = 1 / speed known at the panel edges): error
        # ~ (panel width)^4 (< 1e-9 rad); one Newton step on the exact arc length then
        # reaches rounding (quadratic convergence)
        dth = Ss[j + 1] - Ss[j]
        t = (theta - Ss[j]) / dth
        m = 1.0 / (self.speed(edges) * scale)
        t2, t3 = t * t, t * t * t
        phi = ((2 * t3 - 3 * t2 + 1) * edges[j] + (t3 - 2 * t2 + t) * dth * m[j]
               + (-2 * t3 + 3 * t2) * edges[j + 1] + (t3 - t2) * dth * m[j + 1])
        f = (S[j] + self.arclength(edges[j], phi)) * scale - theta
        return phi - f / (self.speed(phi) * scale)

    def theta_of_phi(self, phi) -> np.ndarray:
        """Arc length from ``phi = 0`` (the inverse of :meth:`phi_of_theta`)."""
        phi = np.asarray(phi, dtype=np.float64)
        if self.A == 0.0:
            return phi * (self.theta_total / (2 * math.pi))
        edges, S = self._panels()
        j = np.clip(np.searchsorted(edges, phi, side="right") - 1, 0, _N_PANELS - 1)
        return (S[j] + self.arclength(edges[j], phi)) * (self.theta_total / S[-1])

    def as_dict(self) -> dict:
        return {"kind": self.kind, "sector_angle_deg": math.degrees(self.theta_total),
                "c": self.c, "wave_amplitude": self.A, "k": self.k,
                "symmetry_breaking": self.eps, "phase": self.psi}


def default_saddle_k(n: int) -> int:
    """Number of waves of the default saddle start: 2 for Bi5/Bi6, 3 for Bi7/Bi8."""
    return 2 if n <= 6 else 3


def cone_curve(n: int, *, embedding: str = "auto", saddle_k=None, amplitude=None,
               seed: int = 0) -> ConeCurve:
    """The spherical curve of the initial embedding of a Bi_n corner.

    Parameters
    ----------
    n : int
    embedding : {"auto", "cone", "flat", "saddle"}
        "auto" picks cone (n < 4), flat (n = 4) or saddle (n > 4).
    saddle_k : int, optional
        Number of waves of the saddle (default :func:`default_saddle_k`).
    amplitude : float, optional
        Symmetry-breaking amplitude ``eps`` of the (k+1)-wave relative to the k-wave
        (saddle only; default 0.05; 0 keeps the exact k-fold symmetry).
    seed : int
        Seeds the phase ``psi`` of the symmetry-breaking wave.
    """
    theta = n * math.pi / 2
    kinds = {"cone": n < 4, "flat": n == 4, "saddle": n > 4}
    if embedding == "auto":
        embedding = "cone" if n < 4 else ("flat" if n == 4 else "saddle")
    if embedding not in kinds:
        raise InputError(f"embedding: unknown value {embedding!r}; choose from auto, cone, "
                         f"flat, saddle, folded")
    if not kinds[embedding]:
        need = "n < 4" if embedding == "cone" else ("n = 4" if embedding == "flat" else "n > 4")
        raise GeometryError(f"embedding: {embedding!r} needs {need} (sector angle "
                            f"{n * 90} deg for Bi{n}); use embedding='auto'")
    if embedding == "cone":
        c = math.sqrt((2 * math.pi / theta) ** 2 - 1.0)
        return ConeCurve(kind="cone", theta_total=theta, c=c)
    if embedding == "flat":
        return ConeCurve(kind="flat", theta_total=theta)
    k = default_saddle_k(n) if saddle_k is None else int(saddle_k)
    if k < 1:
        raise InputError(f"saddle_k: must be a positive integer, got {saddle_k!r}")
    eps = 0.05 if amplitude is None else float(amplitude)
    if not np.isfinite(eps) or abs(eps) >= 1:
        raise InputError(f"amplitude: symmetry-breaking amplitude must satisfy |amplitude| < 1, "
                         f"got {amplitude!r}")
    psi = float(np.random.default_rng(seed).uniform(0.0, 2 * math.pi)) if eps else 0.0

    def excess(A):
        return ConeCurve("saddle", theta, A=A, k=k, eps=eps, psi=psi).length() - theta

    hi = 1.0
    while excess(hi) < 0:
        hi *= 4.0
        if hi > 1e6:
            raise GeometryError(f"saddle_k: a {k}-fold wave cannot carry the {n * 90} deg "
                                f"sector of Bi{n}; use saddle_k >= {n // 4 + 1}")
    from scipy.optimize import brentq

    A = brentq(excess, 0.0, hi, xtol=1e-15, rtol=1e-15, maxiter=200)
    return ConeCurve(kind="saddle", theta_total=theta, A=float(A), k=k, eps=eps, psi=psi)


def embed_polar(r, theta, curve: ConeCurve) -> np.ndarray:
    """``(m, 3)`` points ``r * gamma(phi(theta))`` of development polar coordinates."""
    r = np.asarray(r, dtype=np.float64)
    phi = curve.phi_of_theta(theta)
    return r[:, None] * curve.gamma(phi)
