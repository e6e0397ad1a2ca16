"""The solver layer (auvplan/solvers/ipopt.py): Ipopt's C interface against cyipopt on the same
problem, warm starts, evaluation errors, option merging; cold starts in parallel.
"""
import numpy as np
import pytest

from auvplan.config.errors import SolverError
from auvplan.solvers import ipopt, ipopt_c


class HS071:
    """Hock-Schittkowski problem 71 (the Ipopt documentation's example): optimum
    f* = 17.0140173 at x* = (1, 4.7429994, 3.8211503, 1.3794082).
    """

    def __init__(self, hole=None):
        self.hole = hole  # (lo, hi): where lo < x2 < hi the functions are "undefined"
        self.failures = 0
        self.iterations = 0

    def _check(self, x):
        if self.hole is not None and self.hole[0] < x[2] < self.hole[1]:
            self.failures += 1
            raise ipopt.EvaluationError("outside the domain")

    def objective(self, x):
        self._check(x)
        return x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]

    def gradient(self, x):
        return np.array([x[0] * x[3] + x[3] * (x[0] + x[1] + x[2]), x[0] * x[3],
                         x[0] * x[3] + 1.0, x[0] * (x[0] + x[1] + x[2])])

    def constraints(self, x):
        self._check(x)
        return np.array([np.prod(x), np.dot(x, x)])

    def jacobian(self, x):
        return np.concatenate([np.prod(x) / x, 2 * x])

    def jacobianstructure(self):
        return np.repeat([0, 1], 4), np.tile(np.arange(4), 2)

    def hessianstructure(self):
        return np.tril_indices(4)

    def hessian(self, x, lam, f):
        H = f * np.array([[2 * x[3], 0, 0, 0], [x[3], 0, 0, 0], [x[3], 0, 0, 0],
                          [2 * x[0] + x[1] + x[2], x[0], x[0], 0]])
        H += lam[0] * np.array([[0, 0, 0, 0], [x[2] * x[3], 0, 0, 0],
                                [x[1] * x[3], x[0] * x[3], 0, 0],
                                [x[1] * x[2], x[0] * x[2], x[0] * x[1], 0]])
        H += lam[1] * 2 * np.eye(4)
        return H[np.tril_indices(4)]

    def intermediate(self, alg_mod, it, *args):
        self.iterations = it
        return True


BOUNDS = ipopt.Bounds(lb=np.ones(4), ub=np.full(4, 5.0), cl=np.array([25.0, 40.0]),
                      cu=np.array([np.inf, 40.0]))
ARGS = dict(x0=np.array([1.0, 5.0, 5.0, 1.0]), bounds=BOUNDS)
OPTS = {"tol": 1e-10, "print_level": 0, "sb": "yes"}


def test_the_c_interface_is_found_and_matches_cyipopt():
    assert ipopt_c.library() is not None, "libipopt of cyipopt-wheels not found"
    a = ipopt.minimize(HS071(), options=OPTS, **ARGS)
    b = ipopt._minimize_cyipopt(HS071(), options=OPTS, **ARGS)
    assert a.status == b.status == "optimal"
    # reference: the Ipopt documentation's HS071 solution (7 digits given)
    assert a.objective == pytest.approx(17.0140173, abs=1e-6)
    np.testing.assert_allclose(a.x, [1.0, 4.7429994, 3.8211503, 1.3794082], atol=1e-6)
    # the same algorithm on the same callbacks: the same iterates
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.mult_g, b.mult_g, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a.mult_x_L, b.mult_x_L, rtol=1e-9, atol=1e-12)
    # Ipopt relaxes bounds by bound_relax_factor = 1e-8 (relative): 25 -> 2.5e-7
    assert ipopt.violation(a.g, BOUNDS.cl, BOUNDS.cu, a.x, BOUNDS.lb, BOUNDS.ub) < 1e-6


def test_a_warm_start_from_the_solution_takes_few_iterations():
    cold = HS071()
    a = ipopt.minimize(cold, options=OPTS, **ARGS)
    warm = HS071()
    args = dict(ARGS, x0=a.x)
    b = ipopt.minimize(warm, options=ipopt.merge_options(OPTS, True, defaults={}),
                       warm=ipopt.Multipliers.of(a), **args)
    assert b.converged and b.objective == pytest.approx(a.objective, rel=1e-10)
    assert warm.iterations < cold.iterations


def test_an_evaluation_error_shortens_the_step_and_a_bug_is_raised():
    # a hole between the start (x2 = 5) and the optimum (x2* = 3.82): Ipopt is told of
    # each failed evaluation, shortens its steps and still finds the optimum
    problem = HS071(hole=(3.9, 4.2))
    out = ipopt.minimize(problem, options=OPTS, **ARGS)
    assert problem.failures > 0
    assert out.converged and out.objective == pytest.approx(17.0140173, abs=1e-6)

    class Broken(HS071):
        def jacobian(self, x):
            raise ZeroDivisionError("a bug, not an undefined point")

    with pytest.raises(ZeroDivisionError):
        ipopt.minimize(Broken(), options=OPTS, **ARGS)


class Stretched(HS071):
    """HS071 in the variables y = x * u (units of very different size): the same
    problem, with the optimum at y* = x* u and the bound multipliers of y those of x
    divided by u.
    """

    def __init__(self, u):
        super().__init__()
        self.u = np.asarray(u, float)

    def objective(self, y):
        return super().objective(y / self.u)

    def gradient(self, y):
        return super().gradient(y / self.u) / self.u

    def constraints(self, y):
        return super().constraints(y / self.u)

    def jacobian(self, y):
        return super().jacobian(y / self.u) / np.tile(self.u, 2)

    def hessian(self, y, lam, f):
        rows, cols = np.tril_indices(4)
        return super().hessian(y / self.u, lam, f) / (self.u[rows] * self.u[cols])


@pytest.mark.parametrize("hessian", ["exact", "limited-memory"])
def test_x_scale_solves_in_the_given_units_and_answers_in_the_original_ones(hessian):
    u = np.array([1e3, 1.0, 1e-2, 10.0])
    opts = dict(OPTS, hessian_approximation=hessian)
    ref = ipopt.minimize(HS071(), options=opts, **ARGS)
    args = dict(x0=ARGS["x0"] * u, bounds=ipopt.Bounds(BOUNDS.lb * u, BOUNDS.ub * u,
                                                        BOUNDS.cl, BOUNDS.cu))
    out = ipopt.minimize(Stretched(u), options=opts, x_scale=u, **args)
    assert ref.status == out.status == "optimal"
    # in w = y / u Ipopt sees HS071 itself: the same iterates up to rounding
    np.testing.assert_allclose(out.x / u, ref.x, rtol=1e-8)
    np.testing.assert_allclose(out.mult_g, ref.mult_g, rtol=1e-6)
    np.testing.assert_allclose(out.mult_x_L * u, ref.mult_x_L, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(out.mult_x_U * u, ref.mult_x_U, rtol=1e-6, atol=1e-12)
    assert out.objective == pytest.approx(17.0140173, abs=1e-6)
    with pytest.raises(ValueError, match="x_scale"):
        ipopt.minimize(HS071(), options=opts, x_scale=np.array([1.0, 0.0, 1.0, 1.0]),
                       **ARGS)


def test_option_merge_order_and_bad_options():
    opts = ipopt.merge_options({"tol": 1e-3, "mu_init": 0.5}, warm_start=True, drop=("sb",))
    assert opts["tol"] == 1e-3 and opts["mu_init"] == 0.5      # the user's last
    assert opts["warm_start_init_point"] == "yes" and "sb" not in opts
    assert ipopt.merge_options({})["tol"] == ipopt.DEFAULT_OPTIONS["tol"]
    with pytest.raises(ValueError, match="no_such_option"):
        ipopt.minimize(HS071(), options={"no_such_option": 1, **OPTS}, **ARGS)
    assert ipopt.from_return_code(-1) == ("Maximum_Iterations_Exceeded", "not_converged")
    assert ipopt.from_return_code(12345) == ("Internal_Error", "error")


def test_cold_starts_in_parallel_end_as_in_one_process():
    from conftest import CONFIGS

    from auvplan.config.loader import load_mission, with_overrides
    from auvplan.methods.nlp.method import solve_nlp
    from auvplan.numerics import parallel

    if parallel.workers(2, 4) < 2:
        pytest.skip("no fork here")
    mission = load_mission(CONFIGS / "paper_mission.yaml")
    runs = [solve_nlp(mission, with_overrides(mission.nlp, refine=(60,), jobs=j))
            for j in (1, 2)]
    one, two = ([(s.name, s.status, s.final_time, s.iterations) for s in r.levels[0].starts]
                for r in runs)
    assert one == two and len(one) >= 4
    np.testing.assert_array_equal(runs[0].control, runs[1].control)


@pytest.mark.parametrize("name,needs", [("libipopt.so.3.12.13", "3.12.13"),
                                        ("libipopt-custom.so", None)])
def test_a_library_of_another_ipopt_is_refused_in_one_line(monkeypatch, tmp_path, name,
                                                           needs):
    """The C binding's prototypes are Ipopt 3.14's: an older library (or one whose
    version cannot be told) is refused before it is called with the wrong types.
    """
    lib = tmp_path / name
    lib.write_bytes(b"")
    monkeypatch.setenv("AUVPLAN_IPOPT_LIBRARY", str(lib))
    monkeypatch.setattr(ipopt_c, "_LIB", [])
    with pytest.raises(SolverError) as info:
        ipopt_c.library()
    message = str(info.value)
    assert "\n" not in message and "needs Ipopt >= 3.14" in message
    assert (f"is Ipopt {needs}" in message) if needs else "cannot tell" in message


def test_the_wheel_library_is_of_a_fitting_ipopt():
    """The library loaded without cyipopt (its folder's MUMPS and BLAS first) tells the
    version cyipopt's extension was built against (GetIpoptVersion).
    """
    import cyipopt

    assert tuple(cyipopt.IPOPT_VERSION)[:2] >= ipopt_c.MIN_VERSION
    assert ipopt_c.library() is not None
    assert ipopt_c.version() == tuple(cyipopt.IPOPT_VERSION)[:3]


def test_the_factor_workspace_stays_with_the_process(tmp_path):
    """MUMPS allocates its workspace for every factorisation and frees it after; with
    glibc's top pad (ipopt.HEAP_TOP_PAD) the next factorisation reuses that memory
    instead of page-faulting it back from the kernel. Counted, not timed: the minor
    page faults of a second solve of the paper's NLP at N = 600, 20 iterations from one
    start (one process each; the whole solve: 1.5 thousand against 254 thousand), with
    the pad and with glibc's default; the same iterate either way.
    """
    import ctypes
    import subprocess
    import sys

    if not hasattr(ctypes.CDLL(None), "mallopt"):
        pytest.skip("no glibc mallopt here")
    code = ("import sys, resource\n"
            "import auvplan.solvers.ipopt as ip\n"
            "if sys.argv[1] == 'off':\n"
            "    ip.HEAP_TOP_PAD = None\n"
            "from auvplan.config.loader import load_mission, with_overrides\n"
            "from auvplan.methods.nlp.method import solve_nlp\n"
            "m = load_mission('paper')\n"
            "st = with_overrides(m.nlp, refine=(600,), jobs=1, starts=('tilt+-+',),\n"
            "                    ipopt={'max_iter': 20})\n"
            "solve_nlp(m, st)\n"
            "f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
            "r = solve_nlp(m, st)\n"
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0, "
            "repr(r.final_time), r.levels[0].iterations)\n")
    out = {}
    for mode in ("on", "off"):
        run = subprocess.run([sys.executable, "-c", code, mode], capture_output=True,
                             text=True, check=True, cwd=tmp_path)
        faults, T, iterations = run.stdout.split()
        out[mode] = (int(faults), T, iterations)
    assert out["on"][1:] == out["off"][1:]
    assert out["on"][0] * 20 < out["off"][0], out
