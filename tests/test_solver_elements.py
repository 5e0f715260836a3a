"""Element kernels: finite-difference checks of every gradient and Hessian, rigid-body
invariance, exact membrane/plate energies for uniform fields."""

import numpy as np
import pytest

from wovenscan.solver import elements as el
from wovenscan.solver import sheet_model
from wovenscan.solver.model import BarSet, HingeSet, Model
from wovenscan.solver.testmeshes import rect_sheet

FD_RTOL = 1e-6  # required relative error of analytic vs central-difference derivatives


def _fd_check(fun, x, h=1e-6):
    """Central differences of (value, grad) -> max relative errors of grad and Hessian."""
    f0, g0, H0 = fun(x)
    n = x.size
    gf = np.zeros(n)
    Hf = np.zeros((n, n))
    for a in range(n):
        xp = x.copy()
        xm = x.copy()
        xp.flat[a] += h
        xm.flat[a] -= h
        fp, gp, _ = fun(xp)
        fm, gm, _ = fun(xm)
        gf[a] = (fp - fm) / (2 * h)
        Hf[a] = (gp - gm) / (2 * h)
    eg = np.abs(gf - g0).max() / max(np.abs(g0).max(), 1e-300)
    eh = np.abs(Hf - H0).max() / max(np.abs(H0).max(), 1e-300)
    return eg, eh


def _hinge_points(theta, rng):
    """Four points (j, k, i, l) with dihedral angle theta, randomly placed and rotated."""
    j = np.zeros(3)
    k = np.array([1.3, 0.0, 0.0])
    i = np.array([0.4, 0.9, 0.0])
    # wing l: rotate the reflection of a wing about the axis by theta
    wl = np.array([0.7, -1.1, 0.0])
    c, s = np.cos(np.pi - theta), np.sin(np.pi - theta)
    R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    l = R @ wl
    P = np.stack([j, k, i, l])
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    a, b, cc, d = q
    Q = np.array([[a*a+b*b-cc*cc-d*d, 2*(b*cc-a*d), 2*(b*d+a*cc)],
                  [2*(b*cc+a*d), a*a-b*b+cc*cc-d*d, 2*(cc*d-a*b)],
                  [2*(b*d-a*cc), 2*(cc*d+a*b), a*a-b*b-cc*cc+d*d]])
    return P @ Q.T + rng.normal(size=3)


def _dihedral_fun(P):
    P = P.reshape(4, 3)
    t, g, H = el.dihedral(*(P[c:c + 1] for c in range(4)))
    return t[0], g[0], H[0]


@pytest.mark.parametrize("theta", [np.pi, np.pi - 1e-7, np.pi + 1e-4, 2.0, 4.5, 0.02, 2 * np.pi - 0.02, 1e-3])
def test_dihedral_derivatives_fd(theta, rng):
    P = _hinge_points(theta, rng)
    t, _, _ = _dihedral_fun(P.reshape(-1))
    # the angle is what we built (up to the θ ↔ 2π−θ orientation of this construction)
    assert min(abs(t - theta), abs(t - (2 * np.pi - theta))) < 1e-9
    h = 1e-7 if theta < 0.05 or theta > 2 * np.pi - 0.05 else 1e-6
    eg, eh = _fd_check(_dihedral_fun, P.reshape(-1), h=h)
    assert eg < FD_RTOL and eh < FD_RTOL


def test_dihedral_random_states_and_merlin_convention(rng):
    X = rng.normal(size=(50, 4, 3))
    t, g, H = el.dihedral(X[:, 0], X[:, 1], X[:, 2], X[:, 3])
    for P, tt in zip(X, t):
        xj, xk, xi, xl = P
        rkj, rij, rkl = xk - xj, xi - xj, xk - xl
        m, n = np.cross(rij, rkj), np.cross(rkj, rkl)
        ref = np.arccos(np.clip(m @ n / np.linalg.norm(m) / np.linalg.norm(n), -1, 1))
        ref = ref if n @ rij >= 0 else 2 * np.pi - ref
        assert abs(tt - ref) < 1e-9
    for P in X[:10]:
        eg, eh = _fd_check(_dihedral_fun, P.reshape(-1))
        assert eg < FD_RTOL and eh < FD_RTOL
    assert np.allclose(H, np.transpose(H, (0, 2, 1)))


def test_dihedral_flat_and_valley_sign():
    j, k = np.zeros((1, 3)), np.array([[1.0, 0, 0]])
    i, l = np.array([[0.0, 1, 0]]), np.array([[0.0, -1, 0]])
    assert abs(el.dihedral(j, k, i, l)[0][0] - np.pi) < 1e-15
    # lifting the wing of face (j, k, i) towards its normal (+z) is a valley: θ < π
    i2 = np.array([[0.0, np.cos(0.3), np.sin(0.3)]])
    assert abs(el.dihedral(j, k, i2, l)[0][0] - (np.pi - 0.3)) < 1e-12


@pytest.mark.parametrize("measure", ["engineering", "green"])
def test_bar_and_membrane_groups_fd(measure, rng):
    x = rng.normal(size=(3, 3))
    uv = np.array([[[0.0, 0.0], [1.2, 0.1], [0.3, 0.9]]])
    C, rest = el.cst_matrix(uv, 1000.0, 0.3, 0.2)
    tri = np.array([[0, 1, 2]])

    def fun_tri(xx):
        e, g, H, _ = el.group_energy(xx.reshape(3, 3), tri, np.array([[0, 1], [1, 2], [2, 0]]), rest, C, measure)
        return e[0], g[0], H[0]

    eg, eh = _fd_check(fun_tri, x.reshape(-1))
    assert eg < FD_RTOL and eh < FD_RTOL
    for law in ("linear", "ogden"):
        if law == "ogden" and measure != "green":
            continue

        def fun_bar(xx):
            e, g, H, _ = el.group_energy(xx.reshape(2, 3), np.array([[0, 1]]), np.array([[0, 1]]),
                                         np.array([[1.1]]), np.array([[[50.0]]]), measure,
                                         stress_law=el.bar_law(law))
            return e[0], g[0], H[0]

        eg, eh = _fd_check(fun_bar, x[:2].reshape(-1))
        assert eg < FD_RTOL and eh < FD_RTOL


def test_cst_is_exact_st_venant_kirchhoff(rng):
    """With Green edge strains the CST-coupled bars give exactly ½ A h EᵀQE for any affine map."""
    E, nu, h = 2000.0, 0.3, 0.5
    uv = np.array([[[0.0, 0.0], [2.0, 0.3], [0.5, 1.7]]])
    C, rest = el.cst_matrix(uv, E, nu, h)
    F = np.eye(3, 2) + 0.2 * rng.normal(size=(3, 2))
    x = uv[0] @ F.T
    e, _, _, _ = el.group_energy(x, np.array([[0, 1, 2]]), np.array([[0, 1], [1, 2], [2, 0]]), rest, C, "green")
    G = 0.5 * (F.T @ F - np.eye(2))
    eps = np.array([G[0, 0], G[1, 1], 2 * G[0, 1]])
    Q = E / (1 - nu ** 2) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]])
    d1, d2 = uv[0, 1] - uv[0, 0], uv[0, 2] - uv[0, 0]
    area = 0.5 * abs(d1[0] * d2[1] - d1[1] * d2[0])
    assert e[0] == pytest.approx(0.5 * area * h * eps @ Q @ eps, rel=1e-12)


@pytest.mark.parametrize("law", ["linear", "enhanced", "superlinear"])
def test_hinge_laws_consistent(law):
    th = np.array([0.05, 0.3, 1.0, 2.9, np.pi, 3.6, 5.9, 6.2])
    t0 = np.full_like(th, 2.8)
    k = np.full_like(th, 3.0)
    t1, t2 = np.full_like(th, np.pi / 4), np.full_like(th, 7 * np.pi / 4)
    M, dM, W = el.hinge_law(th, t0, k, law, t1, t2)
    h = 1e-6
    Mp, dMp, Wp = el.hinge_law(th + h, t0, k, law, t1, t2)
    Mm, dMm, Wm = el.hinge_law(th - h, t0, k, law, t1, t2)
    assert np.allclose((Wp - Wm) / (2 * h), M, rtol=1e-6, atol=1e-9)
    if law != "superlinear":  # superlinear's tangent is floored as in MERLIN2
        assert np.allclose((Mp - Mm) / (2 * h), dM, rtol=1e-6, atol=1e-9)
    if law == "enhanced":
        # barriers: energy blows up towards 0 and 2π
        Mb, _, Wb = el.hinge_law(np.array([1e-6, 1e-3, 2 * np.pi - 1e-3, 2 * np.pi - 1e-6]), np.full(4, np.pi),
                                 np.ones(4), law, np.full(4, np.pi / 4), np.full(4, 7 * np.pi / 4))
        assert Mb[0] < -1e5 and Mb[3] > 1e5  # the moment diverges (tan barrier)
        assert Wb[0] > Wb[1] and Wb[3] > Wb[2]


def _small_model(rng, bending="plate"):
    sh = rect_sheet(3.0, 2.0, 3, 2, thickness=0.1, pattern="alternating")
    mod = sheet_model(sh, material={"E": 1000.0, "nu": 0.3}, bending=bending, strain="green")
    # add a pure bar and an enhanced-law independent hinge to exercise every family
    mod.bars = BarSet(np.array([[0, 11]]), np.array([3.2]), np.array([40.0]), np.array([1.0]), "green", "ogden")
    mod.hinges = HingeSet(np.array([[1, 5, 0, 6]]), np.array([2.5]), np.array([0.7]), law=np.array([1]))
    mod = Model(mod.x0, mod.bars, mod.membranes, mod.hinges, mod.meta, mod.plates)
    x = mod.x0 + 0.15 * rng.normal(size=mod.x0.shape)
    return mod, x


@pytest.mark.parametrize("bending", ["plate", "hinge"])
def test_model_gradient_hessian_fd(bending, rng):
    mod, x = _small_model(rng, bending)

    def fun(xx):
        ev = mod.evaluate(xx.reshape(-1, 3))
        return ev.energy, ev.force, ev.K.toarray()

    eg, eh = _fd_check(fun, x.reshape(-1))
    assert eg < FD_RTOL and eh < FD_RTOL
    ev = mod.evaluate(x, split=True)
    assert np.allclose((ev.K_parts["stretch"] + ev.K_parts["bend"]).toarray(), ev.K.toarray())


def test_rigid_body_motion_zero_force_and_invariance(rng):
    mod, x = _small_model(rng)
    ev0 = mod.evaluate(mod.x0)  # rest state of the sheet part (bar/hinge extras are prestressed)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    a, b, c, d = q
    R = np.array([[a*a+b*b-c*c-d*d, 2*(b*c-a*d), 2*(b*d+a*c)],
                  [2*(b*c+a*d), a*a-b*b+c*c-d*d, 2*(c*d-a*b)],
                  [2*(b*d-a*c), 2*(c*d+a*b), a*a-b*b-c*c+d*d]])
    t = rng.normal(size=3)
    ev = mod.evaluate(x)
    evr = mod.evaluate(x @ R.T + t)
    assert evr.energy == pytest.approx(ev.energy, rel=1e-10)
    assert np.allclose(evr.force.reshape(-1, 3), ev.force.reshape(-1, 3) @ R.T, atol=1e-9 * np.abs(ev.force).max())
    # the flat sheet alone: rest state and its rigid motions carry no force
    sh = rect_sheet(3.0, 2.0, 3, 2, thickness=0.1)
    m2 = sheet_model(sh)
    for xx in (sh.vertices, sh.vertices @ R.T + t):
        e2 = m2.evaluate(xx)
        assert e2.energy < 1e-20 and np.abs(e2.force).max() < 1e-9
    assert np.isfinite(ev0.energy)


@pytest.mark.parametrize("pattern", ["right", "alternating"])
def test_plate_energy_exact_for_constant_curvature(pattern):
    """Interior triangles carry exactly ½ A D[(tr K)² − 2(1−ν) det K] for w = ½ xᵀKx."""
    E, nu, t = 1000.0, 0.3, 0.1
    sh = rect_sheet(6.0, 4.0, 6, 4, thickness=t / 2, pattern=pattern)
    mod = sheet_model(sh, material={"E": E, "nu": nu}, bending="plate")
    D = E * t ** 3 / (12 * (1 - nu ** 2))
    pl = mod.plates
    interior = pl.mask.all(1)
    A = 0.5  # cell area 1 split in two
    for Kc in (np.array([[0.01, 0], [0, 0]]), np.array([[0, 0.01], [0.01, 0]]), np.array([[0.02, 0.005], [0.005, -0.01]])):
        x = sh.vertices.copy()
        xy = x[:, :2]
        Kc = 1e-3 * Kc  # small slopes: the dihedral equals the slope jump to O(slope²)
        x[:, 2] = 0.5 * np.einsum("ni,ij,nj->n", xy, Kc, xy)
        e, _, _, _ = el.coupled_hinge_energy(x, pl.nodes, pl.mask, pl.theta0, pl.C, hessian=False)
        ref = 0.5 * A * D * (np.trace(Kc) ** 2 - 2 * (1 - nu) * np.linalg.det(Kc))
        assert np.allclose(e[interior], ref, rtol=1e-5)


# ------------------------------------------------------------ numba kernels = numpy reference
KERNEL_RTOL = 1e-12  # numba kernels vs the numpy reference (same formulas, round-off only)


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def _kernel_models(rng):
    from wovenscan.solver.inputs import merlin_n5b8

    out = [_small_model(rng, "plate"), _small_model(rng, "hinge")]
    sh = rect_sheet(3.0, 2.0, 3, 2, thickness=0.1)
    m = sheet_model(sh, material={"E": 1000.0, "nu": 0.3}, strain="engineering")
    out.append((m, m.x0 + 0.1 * rng.normal(size=m.x0.shape)))
    # MERLIN2-style: Ogden bars, super-linear bending and enhanced-law folds
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.3], [0, 1, 0.3], [1, 2, 0], [0, 2, 0]], float)
    mm = merlin_n5b8(V, [np.array([0, 1, 2, 3]), np.array([3, 2, 4, 5])], E=1e3, nu=0.3, t=0.25)
    out.append((mm, mm.x0 + 0.2 * rng.normal(size=mm.x0.shape)))
    return out


@pytest.mark.parametrize("geometric", [True, False])
def test_numba_kernels_equal_numpy_reference(geometric, rng):
    for mod, x in _kernel_models(rng):
        a = mod.evaluate(x, split=True, geometric=geometric, backend="numpy")
        b = mod.evaluate(x, split=True, geometric=geometric, backend="numba")
        assert _rel(b.energy, a.energy) < KERNEL_RTOL
        for k in a.parts:
            assert abs(a.parts[k] - b.parts[k]) <= KERNEL_RTOL * max(abs(a.energy), 1e-300)
        assert _rel(b.force, a.force) < KERNEL_RTOL
        assert _rel(b.K.toarray(), a.K.toarray()) < KERNEL_RTOL
        for part in ("stretch", "bend"):
            assert np.abs(b.K_parts[part].toarray() - a.K_parts[part].toarray()).max() \
                <= KERNEL_RTOL * np.abs(a.K.toarray()).max()
        if a.theta is not None:
            assert _rel(b.theta, a.theta) < KERNEL_RTOL
        c = mod.evaluate(x, stiffness=False, backend="numba")
        assert c.K is None and _rel(c.force, a.force) < KERNEL_RTOL
    with pytest.raises(Exception, match="backend"):
        mod.evaluate(x, backend="fortran")


@pytest.mark.parametrize("theta", [0.02, np.pi - 1e-9, np.pi, 2.5, 2 * np.pi - 0.02])
@pytest.mark.parametrize("law", [0, 1, 2])
def test_numba_hinge_near_flat_and_folded(theta, law, rng):
    """One hinge near flat / fully folded: numba = numpy, and finite differences pass."""
    pts = _hinge_points(theta, rng)
    mod = Model(pts, hinges=HingeSet(np.array([[0, 1, 2, 3]]), np.array([np.pi - 0.3]), np.array([2.0]),
                                     law=np.array([law])))
    a = mod.evaluate(pts, backend="numpy")
    b = mod.evaluate(pts, backend="numba")
    # (this construction gives θ or 2π − θ depending on the wing order)
    assert min(abs(b.theta[0] - theta), abs(b.theta[0] - (2 * np.pi - theta))) < 1e-9
    assert b.theta[0] == pytest.approx(a.theta[0], abs=1e-13)
    assert _rel(b.force, a.force) < KERNEL_RTOL and _rel(b.K.toarray(), a.K.toarray()) < KERNEL_RTOL

    def fun(xx):
        ev = mod.evaluate(xx.reshape(-1, 3), backend="numba")
        return ev.energy, ev.force, ev.K.toarray()

    if law != 2:  # the super-linear law's tangent is floored (not exact) near Δθ = 0 by design
        eg, eh = _fd_check(fun, pts.reshape(-1))
        assert eg < FD_RTOL and eh < FD_RTOL


def test_kernel_argument_cache_follows_replaced_arrays(rng):
    """The numba path caches converted element arrays; replacing one must be seen."""
    mod, x = _small_model(rng, "hinge")
    e1 = mod.evaluate(x, stiffness=False).parts
    mod.bars.C = mod.bars.C * 2.0
    mod.hinges.k = mod.hinges.k * 3.0
    e2 = mod.evaluate(x, stiffness=False).parts
    ref = mod.evaluate(x, stiffness=False, backend="numpy").parts
    assert e2["bars"] == pytest.approx(2.0 * e1["bars"], rel=1e-12)
    assert e2["hinges"] == pytest.approx(3.0 * e1["hinges"], rel=1e-12)
    assert e2["bars"] == pytest.approx(ref["bars"], rel=1e-12)
