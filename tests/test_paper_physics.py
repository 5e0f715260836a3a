"""Physics the paper's simulations rest on, checked on coarse meshes (never the paper's numbers).

Already covered in ``tests/test_solver_corner.py`` (not repeated here): Bi4 stays flat
with zero energy; 1 <= K_cont/K_woven <= 8 for Bi3 axial and bending; woven axial
E_stretch > bending E_stretch. Here: the sign of the global Gaussian curvature and the
sector angle by n on the solved shapes, the continuous shell's energy split, stiffness
convergence under mesh refinement, and the Richardson helper of
``pipelines/reproduce_paper.py`` against an analytic sequence.
"""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from wovenscan.geometry import corner_mesh
from wovenscan.solver import linear_stiffness, rest_shape

_PATH = Path(__file__).resolve().parents[1] / "pipelines" / "reproduce_paper.py"
_spec = importlib.util.spec_from_file_location("reproduce_paper", _PATH)
rp = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rp)

H = 6.5  # the coarsest ribbon-aligned grid of the paper's 13 mm ribbons


@pytest.fixture(scope="module", params=[2, 3, 5, pytest.param(6, marks=pytest.mark.slow)])
def solved(request):
    n = request.param
    sheet = corner_mesh(n, h=H)
    r = rest_shape(sheet, n_starts=1)
    return n, sheet, r


def test_sign_of_gaussian_curvature_by_n(solved):
    """Cone-like (K > 0) for n < 4, saddle-like (K < 0) for n > 4, on the solved shape."""
    n, sheet, r = solved
    assert r.converged, r.reason
    x = r.sheet.vertices
    K = rp.quadric_gaussian_curvature(x, sheet.centre, rp.corner_axis(sheet, x), 0.5 * sheet.lbar)
    assert np.sign(K) == np.sign(4 - n)
    assert abs(K) * sheet.lbar ** 2 > 1e-2  # clearly curved, not a flat-sheet round-off


def _angle_sum_strain_bound(sheet, x):
    """First-order bound (deg) on |angle sum at the centre - n*90| from the strains of the
    edges of the faces at the centre: with alpha the development angle at the centre,
    a, b its edges and c the opposite one, d alpha = sum of (d alpha / d ln l) * strain
    with d/d ln a = (b cos a - a)/(b sin a), d/d ln b = (a cos a - b)/(a sin a),
    d/d ln c = c^2/(a b sin a); returns (bound, largest strain of those edges)."""
    fs = np.flatnonzero((sheet.faces == sheet.centre).any(1))
    tot, emax = 0.0, 0.0
    for f in fs:
        k = int(np.argmax(sheet.faces[f] == sheet.centre))
        idx = [sheet.faces[f][(k + j) % 3] for j in range(3)]
        uv = [sheet.face_uv[f][(k + j) % 3] for j in range(3)]
        L = lambda p, q: float(np.linalg.norm(p - q))  # noqa: E731
        a, b, c = L(uv[0], uv[1]), L(uv[0], uv[2]), L(uv[1], uv[2])
        la, lb, lc = L(x[idx[0]], x[idx[1]]), L(x[idx[0]], x[idx[2]]), L(x[idx[1]], x[idx[2]])
        al = np.arccos((a * a + b * b - c * c) / (2 * a * b))
        ea, eb, ec = la / a - 1, lb / b - 1, lc / c - 1
        tot += (abs((b * np.cos(al) - a) / (b * np.sin(al))) * abs(ea)
                + abs((a * np.cos(al) - b) / (a * np.sin(al))) * abs(eb) + c * c / (a * b * np.sin(al)) * abs(ec))
        emax = max(emax, abs(ea), abs(eb), abs(ec))
    return np.degrees(tot), emax


def test_sector_angle_and_angle_defect_by_n(solved):
    """The solved 3D angle sum at the centre is n*90 deg up to the (small) strain of the
    faces there (nearly isometric patches: the membrane is far stiffer than bending), so
    the concentrated angle defect 360 - n*90 has the sign of 4 - n."""
    n, sheet, r = solved
    x = r.sheet.vertices
    s = rp.centre_angle_sum(x, sheet.faces, sheet.centre)
    bound, emax = _angle_sum_strain_bound(sheet, x)
    assert emax < 0.01                          # nearly isometric at the apex
    assert abs(s - 90.0 * n) <= 1.5 * bound + 1e-6  # 1.5: room for the second-order terms
    assert np.sign(360.0 - s) == np.sign(4 - n)


def test_flat_bi4_angle_sum_and_zero_curvature():
    sheet = corner_mesh(4, h=H)
    x = sheet.vertices
    assert rp.centre_angle_sum(x, sheet.faces, sheet.centre) == pytest.approx(360.0, abs=1e-9)
    assert abs(rp.quadric_gaussian_curvature(x, sheet.centre, rp.corner_axis(sheet, x),
                                             0.5 * sheet.lbar)) < 1e-12
    hgt, wid = rp.height_width(x, rp.corner_axis(sheet, x))
    assert hgt < 1e-9 * wid


def test_quadric_curvature_of_analytic_surfaces():
    """Independent truths: sphere of radius R (K = 1/R^2) and z = (x^2 - y^2)/(2R) (K = -1/R^2)."""
    g = np.linspace(-10, 10, 41)
    X, Y = np.meshgrid(g, g)
    X, Y = X.ravel(), Y.ravel()
    R = 50.0
    sph = np.stack([X, Y, R - np.sqrt(R * R - X * X - Y * Y)], axis=1)
    c = int(np.argmin(X * X + Y * Y))
    assert rp.quadric_gaussian_curvature(sph, c, [0, 0, 1.0], 3.0) == pytest.approx(1 / R ** 2, rel=2e-2)
    sad = np.stack([X, Y, (X * X - Y * Y) / (2 * R)], axis=1)
    assert rp.quadric_gaussian_curvature(sad, c, [0, 0, 1.0], 8.0) == pytest.approx(-1 / R ** 2, rel=1e-9)


def test_continuous_shell_axial_stretches_more_than_bending():
    sheet = corner_mesh(3, h=H, woven=False)
    rest = rest_shape(sheet)
    ax = linear_stiffness(sheet, load="axial", rest=rest)
    be = linear_stiffness(sheet, load="bending", rest=rest)
    assert ax.e_stretch > be.e_stretch
    assert ax.e_stretch > 0.5  # axial compression of a cone is membrane-dominated


@pytest.mark.parametrize("woven", [True, False])
def test_bending_stiffness_converges_under_refinement(woven):
    """Lateral-bending K_0 of a small Bi3 (26 mm patches, two 13 mm ribbons per group) at
    h = 3.25, 1.625, 0.8125 mm, loaded by a pressure disc and clamped by jaws of a fixed
    physical radius (5.2 mm, resolved on every level): successive differences shrink and
    the Richardson error estimate is small (the discretisation converges to a limit set
    by the regions, not by h)."""
    ks = []
    hs = (3.25, 1.625, 0.8125)
    for h in hs:
        sheet = corner_mesh(3, h=h, woven=woven, patch_lengths=26.0, ribbons={"count": 2, "width": 13.0})
        rest = rest_shape(sheet)
        assert rest.converged, rest.reason
        r = linear_stiffness(sheet, load="bending", rest=rest, load_radius=5.2, support_radius=5.2)
        assert r.load_model == "disc" and len(r.load_nodes) > 1
        ks.append(r.k0)
    d1, d2 = abs(ks[0] - ks[1]), abs(ks[1] - ks[2])
    assert d2 < 0.8 * d1
    assert rp.richardson(list(hs), ks)["error"] < 0.1 * ks[-1]


def test_richardson_recovers_order_and_limit():
    hs = [4.0, 2.0, 1.0]
    q = [3.0 + 0.7 * h ** 2 for h in hs]
    est = rp.richardson(hs, q)
    assert est["order"] == pytest.approx(2.0, rel=1e-12)
    assert est["order_source"] == "observed"
    assert est["extrapolated"] == pytest.approx(3.0, rel=1e-12)
    assert est["error"] == pytest.approx(0.7, rel=1e-12)  # |Q(1) - Q*|
    two = rp.richardson([2.0, 1.0], [5.0, 4.0])
    assert two["order_source"] == "assumed" and two["error"] == pytest.approx(1.0)
    osc = rp.richardson(hs, [1.0, 2.0, 1.5])
    assert osc["order_source"] == "non-monotone" and osc["error"] == pytest.approx(1.0)
    assert math.isnan(rp.richardson([1.0], [2.0])["error"])
