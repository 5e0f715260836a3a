"""Calibration against closed-form strip results, with observed convergence orders."""

import numpy as np
import pytest

from wovenscan.solver import linear_solve, make_supports, nodal_load, sheet_model
from wovenscan.solver.testmeshes import rect_sheet

E, T = 4900.0, 0.1          # MPa, sheet thickness (mm)
L, W = 100.0, 10.0          # strip length and width (mm)
P = 1e-3                    # N
CLOSED_FORM_RTOL = 0.03     # the requirement at the finest test mesh
MESHES = [10, 20, 40, 80]   # cells along the strip (square cells)


def _strip(nx, nu, pattern="alternating"):
    sh = rect_sheet(L, W, nx, max(1, nx // 10), thickness=T / 2, pattern=pattern)  # continuous: 2·(T/2)
    return sh, sheet_model(sh, material={"E": E, "nu": nu})


def _order(errors):
    h = L / np.array(MESHES, float)
    return np.polyfit(np.log(h), np.log(np.abs(errors)), 1)[0]


@pytest.mark.parametrize("pattern", ["alternating", "right"])
@pytest.mark.parametrize("bending", ["ebst", "plate"])
def test_cantilever_tip_deflection_converges(pattern, bending):
    """PL³/(3EI), EI = E W t³/12 (ν = 0, no anticlastic ambiguity). Clamped: with the shell triangle
    (ebst, the default) the end column fixed and its edge a clamped edge (slope held); with the plate
    element, which has no clamped edge, the first two node columns fixed (a node support alone is a
    hinge), so its error is O(h) (measured −1.9 % at 80 cells; ebst: below 0.01 %)."""
    errs = []
    for nx in MESHES:
        sh = rect_sheet(L, W, nx, max(1, nx // 10), thickness=T / 2, pattern=pattern)
        x = sh.vertices
        end = x[:, 0] < 1e-9
        be = np.array([e for f in sh.faces for e in ((f[0], f[1]), (f[1], f[2]), (f[2], f[0])) if end[list(e)].all()])
        mod = sheet_model(sh, material={"E": E, "nu": 0.0}, bending=bending,
                          clamped_edges=be if bending == "ebst" else None)
        clamp = np.flatnonzero(end if bending == "ebst" else x[:, 0] < L / nx + 1e-9)
        tip = np.flatnonzero(x[:, 0] > L - 1e-9)
        r = linear_solve(mod, make_supports(len(x), clamp=clamp), nodal_load(len(x), tip, [0, 0, P / len(tip)]))
        w = r.u.reshape(-1, 3)[tip, 2].mean()
        errs.append(w / (P * L ** 3 / (3 * E * W * T ** 3 / 12)) - 1.0)
    errs = np.array(errs)
    assert abs(errs[-1]) < CLOSED_FORM_RTOL
    assert np.all(np.diff(np.abs(errs)) < 0)
    assert _order(errs) > 0.9


def test_three_point_bending_converges():
    """48EI/L³ for a simply supported strip with a central line load; O(h²)."""
    errs = []
    for nx in MESHES:
        sh, mod = _strip(nx, 0.0)
        x = sh.vertices
        ends = np.flatnonzero((x[:, 0] < 1e-9) | (x[:, 0] > L - 1e-9))
        mid = np.flatnonzero(np.abs(x[:, 0] - L / 2) < 1e-9)
        sup = make_supports(len(x), fix=[(v, 2) for v in ends] + [(0, 0), (0, 1), (nx, 1)])
        r = linear_solve(mod, sup, nodal_load(len(x), mid, [0, 0, P / len(mid)]))
        w = r.u.reshape(-1, 3)[mid, 2].mean()
        errs.append(w / (P * L ** 3 / (48 * E * W * T ** 3 / 12)) - 1.0)
        assert r.e_stretch < 1e-12  # flat sheet, transverse load: pure bending in linear analysis
    errs = np.array(errs)
    assert abs(errs[-1]) < CLOSED_FORM_RTOL
    assert np.all(np.diff(np.abs(errs)) < 0)
    assert _order(errs) > 1.8


@pytest.mark.parametrize("nu", [0.0, 0.38])
def test_uniaxial_stretch_modulus_and_poisson(nu):
    """Free lateral contraction: u = PL/(E t W), lateral strain −ν ε (Y = E t exact)."""
    sh, mod = _strip(20, nu)
    x = sh.vertices
    left = np.flatnonzero(x[:, 0] < 1e-9)
    right = np.flatnonzero(x[:, 0] > L - 1e-9)
    corner = int(left[np.argmin(x[left, 1])])
    fix = [(v, 0) for v in left] + [(corner, 1)] + [(v, 2) for v in range(len(x))]
    # consistent (trapezoidal) edge load
    wts = np.ones(len(right))
    wts[np.argsort(x[right, 1])[[0, -1]]] = 0.5
    f = nodal_load(len(x), right, np.outer(P * wts / wts.sum(), [1, 0, 0]))
    r = linear_solve(mod, make_supports(len(x), fix=fix), f)
    U = r.u.reshape(-1, 3)
    eps = P / (E * T * W)
    assert U[right, 0] == pytest.approx(np.full(len(right), eps * L), rel=1e-9)
    top = np.flatnonzero(x[:, 1] > W - 1e-9)
    bot = np.flatnonzero(x[:, 1] < 1e-9)
    lateral = (U[top, 1].mean() - U[bot, 1].mean()) / W
    assert lateral == pytest.approx(-nu * eps, rel=1e-9, abs=1e-15)
    assert r.e_stretch == pytest.approx(1.0)
    # work of the load equals the stored energy: ½ fᵀu = U(u) for a linear analysis
    assert 0.5 * r.compliance == pytest.approx(r.energy_stretch + r.energy_bend, rel=1e-10)
