"""Chapter 3 generic example: Table 3.1 groupings and the Appendix A.2 numbers (R-01..R-03)."""
import math

import numpy as np
import pytest

from quad_control import generic_ch3 as g3

# docs/thesis.md D-2 (checks/ch3_sim.py): max|e|, overshoot (%)
A2 = {
    "a": (0.0714, 0.0), "c_table": (0.1088, 2.11), "c": (0.0714, 0.0), "d": (0.0714, 0.0),
    "b": (0.1904, 1.58), "g-I": (0.1902, 1.54), "h-I": (0.1903, 1.58),
    "g-II": (0.1920, 3.87), "h-II": (0.1921, 3.84),
}


@pytest.fixture(scope="module")
def results():
    return g3.run_table_3_1()


@pytest.mark.parametrize("name", sorted(A2))
def test_appendix_a2_numbers(results, name):
    emax, ov = A2[name]
    r = results[name]
    assert r.max_error == pytest.approx(emax, abs=6e-5)
    assert 100.0 * r.overshoot() == pytest.approx(ov, abs=6e-3)


def test_groups_coincide_and_are_ordered(results):
    """R-01: a, c, d, e coincide (best); b, f, g-I, h-I coincide; g-II, h-II worst."""
    def spread(names):
        m = [results[n].max_error for n in names]
        return max(m) - min(m), max(m)
    s_blue, m_blue = spread(g3.GROUPS["blue"])
    s_cyan, m_cyan = spread(g3.GROUPS["cyan"])
    s_yel, m_yel = spread(g3.GROUPS["yellow"])
    assert s_blue < 1e-6 and s_cyan < 5e-4 and s_yel < 5e-4
    assert m_blue < 0.5 * m_cyan
    assert m_cyan < min(results[n].max_error for n in g3.GROUPS["yellow"])
    # yellow overshoots more than cyan (more oscillation)
    assert min(results[n].overshoot() for n in g3.GROUPS["yellow"]) > \
        1.5 * max(results[n].overshoot() for n in g3.GROUPS["cyan"])
    # a and e have the same control law when (3.27) holds: identical trajectories
    assert np.max(np.abs(results["a"].x1 - results["e"].x1)) < 1e-9


def test_table_design_c_gains_misprint(results):
    """docs/thesis.md E-34: the printed 10/10 gains do not reproduce design a."""
    assert results["c_table"].max_error > 1.4 * results["a"].max_error
    assert results["c_table"].overshoot() > 0.02


def test_backstepping_terms_negligible(results):
    """R-02 / Fig. 3.11: g1 z1 and g1 (z1 + xi1) are small compared with |u|."""
    for name in ("g-I", "h-I", "g-II", "h-II"):
        r = results[name]
        ratio = np.max(np.abs(r.bs_term)) / np.max(np.abs(r.u))
        assert 0.0 < ratio < 0.01
    # b/f carry no such term
    assert np.max(np.abs(results["b"].bs_term)) == 0.0


def test_tss_ratio():
    """R-03 (3.9)-(3.12): with k1 = w/(2 zeta), k2 = 2 zeta w the cascaded loop is the reference model.

    The gain ratio is k2/k1 = 4 zeta^2 (the thesis prints 4 zeta; both give 4 at zeta = 1)."""
    for zeta in (0.7, 1.0, 1.3):
        w = 10.0
        w0, z, ratio = g3.tss_closed_loop(w / (2 * zeta), 2 * zeta * w)
        assert w0 == pytest.approx(w)
        assert z == pytest.approx(zeta)
        assert ratio == pytest.approx(4 * zeta * zeta)
    assert g3.tss_closed_loop(5.0, 20.0)[2] == pytest.approx(4.0)   # Table 3.1 b/f: zeta = 1, ratio 4


def _nonlinear_plant():
    # x1_dot = g1(x1) x2 with g1 = 1 + 0.5 sin(x1) (never zero), x2_dot = u
    return g3.GenericPlant(g1=lambda x: 1.0 + 0.5 * math.sin(x), dg1=lambda x: 0.5 * math.cos(x))


def test_nonlinear_c_modification_linearises_error_dynamics():
    """(3.19)-(3.21): with g1 state dependent, c (with the term) tracks like the ideal linear loop
    of design a; c0 (without) and d (nonlinear error dynamics 3.24) deviate from it.
    No actuator lag here (tau = dt: u_a = u) so that a and c must match exactly in theory."""
    plant = _nonlinear_plant()
    kw = dict(plant=plant, tau_act=1e-4, t_end=1.5, command=2.0, dt=1e-4)
    ra = g3.simulate("a", **kw)
    rc = g3.simulate("c", **kw)
    rc0 = g3.simulate("c0", gains=g3.TABLE_3_1["c"], **kw)
    rd = g3.simulate("d", **kw)
    dc = np.max(np.abs(rc.x1 - ra.x1))
    dc0 = np.max(np.abs(rc0.x1 - ra.x1))
    dd = np.max(np.abs(rd.x1 - ra.x1))
    assert dc < 0.01 * dc0
    assert dd > 10 * dc


def test_unknown_design_rejected():
    with pytest.raises(ValueError):
        g3.simulate("z")
