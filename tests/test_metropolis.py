"""The Metropolis scheme: its model against model.py, the Brownian tree, batches, ranks,
checkpoints, conservation and positivity (the Gibbs test is tests/test_gibbs.py)."""

import h5py
import numpy as np
import pytest
from petsc4py import PETSc

from conftest import ROOT, run_cli
from tsblister.grid import H, P
from tsblister.lattice import Lattice
from tsblister.steppers.metropolis import Metropolis
from tsblister.steppers import blocks
from tsblister.steppers.blocks import BlockMidpoint
from tsblister.steppers.midpoint import Midpoint
from tsblister.model import flux_divergence, ito_drift
from tsblister.noise import face_normals
from tsblister.options import InputError, read_options
from tsblister.steppers.ts import TSStepper

N8 = ["-options_file", ROOT / "options/n8.opts", "-da_grid_x", 41, "-blister_quiet",
      "-blister_nsave", 6, "-blister_save", "linear"]


@pytest.mark.parametrize("dim, bc, spring", [(1, "pinned", 0.0), (1, "periodic", 0.0),
                                             (2, "pinned", 30.0), (2, "periodic", 0.0)])
def test_drift_is_the_model_residual(petsc_options, dim, bc, spring):
    """-A grad E + kT div A of the dense lattice equals div(m grad p) + Ito drift of the TS
    residual (model.py, on the DMDA) at a random positive state: two independent codes."""
    n = 9 if dim == 1 else 6
    petsc_options(da_grid_x=n, da_grid_y=n)
    values = {"dim": dim, "bc": bc, "N": 3.0, "spring": spring, "quiet": 1}
    params = read_options({f"blister_{k}": str(v) for k, v in values.items()})
    sim = TSStepper(PETSc.COMM_SELF, params)
    grid, model = sim.grid, sim.problem
    U = model.initial_state()
    u = grid.owned(U, readonly=False)
    u[..., H] = np.random.default_rng(3).uniform(0.3, 1.4, u[..., H].shape)
    model.make_consistent(U)
    g = grid.ghosted(U, model.local)
    expected = flux_divergence(g[..., H], g[..., P], grid.spacing, model.face_mobility,
                               grid.closed_faces)
    expected = expected + ito_drift(g[..., H], grid.spacing, 3.0, model.skew, grid.closed_faces)
    lattice = Lattice(grid.sizes, grid.spacing, grid.periodic)
    h = grid.owned(U)[..., H].ravel()
    scheme = Metropolis(lattice, params, h[~lattice.free], 1e-6)
    free = h[lattice.free][None, :]
    got = scheme.drift(free, scheme.m(free[:, lattice.lo_free], free[:, lattice.hi_free]))
    want = expected.ravel()[lattice.free]
    np.testing.assert_allclose(got[0], want, rtol=1e-9, atol=1e-9 * np.abs(want).max())


def dense_log_density(scheme, h, z):
    """log q(h -> h + z) of the frozen linear proposal, up to a constant, from dense
    matrices in node space: z ~ N(M^(-1) dt f, kT dt M^(-1) (2 A + dt A L A) M^(-T)) on the
    plane of fixed mass, M = I + dt A L, A = G^T diag(m/dV) G, L the Hessian of E."""
    lat, dt, kT = scheme.lat, scheme.dt, scheme.kT
    G = lat.G.toarray()
    m = scheme.m(h[lat.lo_free], h[lat.hi_free])
    A = G.T @ np.diag(m / lat.dV) @ G
    lap = lat.lap_free.toarray()
    L = lat.dV * (lap.T @ lap + scheme.adhesion[1] * np.eye(lat.n))
    M = np.eye(lat.n) + dt * A @ L
    f = scheme.drift(h[None, :], m[None, :])[0]
    mean = np.linalg.solve(M, dt * f)
    cov = kT * dt * np.linalg.solve(M, np.linalg.solve(M, 2 * A + dt * A @ L @ A).T)
    q, _ = np.linalg.qr(np.hstack([np.ones((lat.n, 1)), np.eye(lat.n)[:, :-1]]))
    P = q[:, 1:]  # the plane of fixed mass
    x, S = P.T @ (z - mean), P.T @ cov @ P
    return -0.5 * x @ np.linalg.solve(S, x) - 0.5 * np.linalg.slogdet(S)[1]


@pytest.mark.parametrize("dim, periodic, spring", [(1, False, 20.0), (1, True, 0.0),
                                                   (2, False, 0.0), (2, True, 0.0)])
def test_acceptance_ratio_is_the_dense_gaussian_one(dim, periodic, spring):
    """The scheme's log acceptance ratio (face moves, Woodbury, banded or dense Cholesky,
    the circulation kernel of G^T marginalized) equals the one from dense Gaussian densities
    in node space, on rough films h in [0.3, 1.5]."""
    n, dt = (9 if dim == 1 else 6), (2e-6 if dim == 1 else 2e-4)
    lattice = Lattice((n,) * dim, (2.0 / (n - 1),) * dim, periodic=periodic)
    params = dict(N=3.0, ito_correction=True, mobility="entropy", vdw=0.0, spring=spring,
                  spring_length=0.5, seed=4)
    h_fixed = np.ones((~lattice.free).sum())
    scheme = Metropolis(lattice, params, h_fixed, dt)
    h = np.random.default_rng(8).uniform(0.3, 1.5, (4, lattice.n))
    lin = scheme.linearization(h)
    xi, zeta, _ = scheme.inputs(np.arange(4), 5, 0, 0)
    y, w = scheme.propose(h, lin, xi, zeta)
    assert y.min() > 0 and np.abs(y - h).max() > 1e-3
    new = scheme.linearization(y)
    got = -(new["E"] - lin["E"]) / scheme.kT + scheme._log_density(new, -w) - \
        scheme._log_density(lin, w)
    want = [-(new["E"][k] - lin["E"][k]) / scheme.kT + dense_log_density(scheme, y[k], h[k] - y[k])
            - dense_log_density(scheme, h[k], y[k] - h[k]) for k in range(4)]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-7)
    assert np.abs(want).max() > 1e-2  # the test is not trivially 0 = 0


def test_2d_member_does_not_depend_on_its_batch():
    """2D pinned, 24^2 nodes (bandwidth 66: LAPACK's blocked banded Cholesky): three steps
    of member 1 alone and in a batch of 3 are bit for bit the same."""
    n = 24
    lattice = Lattice((n, n), (2.0 / (n - 1),) * 2, periodic=False)
    params = dict(N=1.0, ito_correction=True, mobility="entropy", vdw=0.0, spring=0.0,
                  spring_length=0.5, seed=4)
    scheme = Metropolis(lattice, params, np.ones((~lattice.free).sum()), 1e-6)
    assert scheme.cholesky.kd > 64
    h0 = np.ones(lattice.n)
    runs = []
    for members in (np.array([0, 1, 2]), np.array([1])):
        h = np.tile(h0, (len(members), 1))
        lin = scheme.linearization(h)
        for step in range(3):
            h, lin, _ = scheme.step(h, lin, *scheme.inputs(members, step, 0, 0))
        runs.append(h[members == 1][0])
    np.testing.assert_array_equal(runs[0], runs[1])
    assert np.abs(runs[0] - h0).max() > 1e-4


def dense_midpoint_log_q(base, w, params, dt, lattice, h_fixed, faces=slice(None)):
    """log q_base(w) = -|xi|^2/2 + log |det d xi/dw| of the midpoint proposal from dense
    pieces: xi = (w - dt phi_s(hb))/sqrt(2 kT dt m(hb)/dV), hb = base + G^T w/2, phi_s the
    frozen scheme's face drift with half its Ito term, the Jacobian by central differences.
    With `faces`, of the proposal that moves only those faces (w zero elsewhere): xi and
    the Jacobian of those faces alone."""
    with_ito = Metropolis(lattice, params, h_fixed, dt)
    without = Metropolis(lattice, dict(params, ito_correction=False), h_fixed, dt)
    GT, kT = lattice.GT.toarray(), with_ito.kT

    def xi(v):
        hb = (base + 0.5 * GT @ v)[None, :]
        m = with_ito.m(hb[:, lattice.lo_free], hb[:, lattice.hi_free])
        phi = without.face_drift(hb, m)
        if params["ito_correction"]:
            phi = 0.5 * (phi + with_ito.face_drift(hb, m))
        return ((v - dt * phi) / np.sqrt(2 * kT * dt * m / lattice.dV))[0]

    step = 1e-6 * np.abs(w).max()
    J = np.array([(xi(w + step * e) - xi(w - step * e))[faces] / (2 * step)
                  for e in np.eye(w.size)[faces]]).T
    x = xi(w)[faces]
    return -0.5 * x @ x + np.linalg.slogdet(J)[1], x


@pytest.mark.parametrize("vdw, spring, ito", [(0.0, 0.0, True), (0.5, 0.0, True),
                                              (0.0, 20.0, True), (0.0, 0.0, False)])
def test_midpoint_acceptance_is_the_dense_one(vdw, spring, ito):
    """The midpoint scheme's move solves its implicit equation, and its log acceptance ratio
    (analytic banded Jacobian, the compiled banded LU) equals the one from dense pieces, on rough
    films h in [0.3, 1.5] at a stiffness where the mobility moves within a step."""
    n, dt = 13, 2e-6
    lattice = Lattice((n,), (2.0 / (n - 1),), periodic=False)
    params = dict(N=3.0, ito_correction=ito, mobility="entropy", vdw=vdw, spring=spring,
                  spring_length=0.5, seed=4)
    scheme = Midpoint(lattice, params, np.ones(2), dt)
    h = np.random.default_rng(8).uniform(0.3, 1.5, (4, lattice.n))
    xi, _, _ = scheme.inputs(np.arange(4), 5, 0, 0)
    w, solved = scheme.solve(h, xi, np.zeros_like(xi))
    assert solved.all()
    y = h + (lattice.GT @ w.T).T
    got, _ = scheme.log_acceptance(h, scheme.energy(h), w)
    want = []
    for k in range(4):
        forward, x = dense_midpoint_log_q(h[k], w[k], params, dt, lattice, np.ones(2))
        np.testing.assert_allclose(x, xi[k], rtol=0, atol=1e-9)
        reverse, _ = dense_midpoint_log_q(y[k], -w[k], params, dt, lattice, np.ones(2))
        dE = scheme.energy(y[k:k + 1])[0] - scheme.energy(h[k:k + 1])[0]
        want.append(-dE / scheme.kT + reverse - forward)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)
    assert np.abs(want).max() > 1e-2 and np.abs(y - h).max() > 1e-2


def block_log_ratio(scheme, row, target, block):
    """blocks.block_move of `block` from the film `row` (in place), always accepted where it
    can be: (outcome, log acceptance ratio, the face moves)."""
    b, L, Q = scheme.blocks, scheme.blocks.L, scheme.blocks.Q
    w = np.empty(block.faces.size)
    outcome, log_alpha = blocks.block_move(
        row, target, -np.inf, block.nodes, block.la, block.lb, block.dxf, block.K, block.rows,
        L.indptr, L.indices, L.data, Q.indptr, Q.indices, Q.data, b.bvec, b.c, block.L_rows,
        scheme.scalars[0], scheme.flags, scheme.NEWTON_STEPS, scheme.NEWTON_TOL,
        scheme.RETURN_TOL, w)
    return outcome, log_alpha, w


@pytest.mark.parametrize("sizes, periodic, pick", [
    ((17,), False, (4, 9)), ((17,), False, (0, 5)), ((17,), False, (9, 14)),
    ((9, 9), False, "patch"), ((8, 8), True, "patch")])
def test_block_move_is_the_dense_conditional_one(sizes, periodic, pick):
    """A block's move (-blister_block_size: only its faces move) solves its equation on its
    faces and leaves the rest of the film, and its log acceptance ratio equals the dense
    one of the proposal that moves those faces only (their noise, the Jacobian in their
    moves): 1D inside the film and at either pinned end, a 2D pinned and a 2D periodic
    patch, with van der Waals."""
    lattice = Lattice(sizes, tuple(2.0 / (n - 1) for n in sizes), periodic=periodic)
    params = dict(N=3.0, ito_correction=True, mobility="entropy", vdw=0.5, spring=0.0,
                  spring_length=0.5, seed=4, block_size=3)
    dt = 2e-6 if len(sizes) == 1 else 2e-5
    fixed = np.ones((~lattice.free).sum())
    scheme = BlockMidpoint(lattice, params, fixed, dt)
    if pick == "patch":
        block = max((blk for group in scheme.blocks.groups((1, 1)) for blk in group),
                    key=lambda blk: blk.faces.size)
    else:
        block = blocks.Block(lattice, np.arange(*pick), scheme.blocks.L, scheme.blocks.Q)
    h = np.random.default_rng(8).uniform(0.6, 1.4, (3, lattice.n))
    xi, _, _ = scheme.inputs(np.arange(3), 5, 0, 0)
    GT = lattice.GT.toarray()
    for k in range(3):
        row = h[k].copy()
        outcome, got, move = block_log_ratio(scheme, row, xi[k, block.faces], block)
        assert outcome == blocks.ACCEPTED
        w = np.zeros(lattice.lo.size)
        w[block.faces] = move
        np.testing.assert_allclose(h[k] + GT @ w, row, rtol=0, atol=1e-13)
        forward, x = dense_midpoint_log_q(h[k], w, params, dt, lattice, fixed, block.faces)
        np.testing.assert_allclose(x, xi[k, block.faces], rtol=0, atol=1e-8)
        reverse, _ = dense_midpoint_log_q(row, -w, params, dt, lattice, fixed, block.faces)
        dE = scheme.energy(row[None])[0] - scheme.energy(h[k:k + 1])[0]
        want = -dE / scheme.kT + reverse - forward
        assert abs(got - want) < 1e-5 and abs(want) > 1e-3


def test_midpoint_rejects_a_move_the_reverse_solve_does_not_return():
    """The exactness check is wired in: the moves are accepted only because the reverse
    solve from y returns to -w (it starts from 0, so a skipped solve would reject them), and
    with a return tolerance that nothing meets every move is rejected."""
    lattice = Lattice((13,), (2.0 / 12,), periodic=False)
    params = dict(N=2.0, ito_correction=True, mobility="entropy", vdw=0.0, spring=0.0,
                  spring_length=0.5, seed=4)
    scheme = Midpoint(lattice, params, np.ones(2), 1e-6)
    h = np.ones((6, lattice.n))
    xi, _, u = scheme.inputs(np.arange(6), 0, 0, 0)
    _, _, tally = scheme.step(h, scheme.linearization(h), xi, None, u)
    assert (tally[0] == 1).all() and tally[1].sum() <= 1
    scheme.RETURN_TOL = -1.0
    _, _, tally = scheme.step(h, scheme.linearization(h), xi, None, u)
    assert (tally[2] == 0).all() and (tally[1] == 1).all()


def test_midpoint_member_does_not_depend_on_its_batch():
    """options/n8.opts's grid: ten midpoint steps of member 1 alone and in a batch of 3 (one
    stacked LU) are bit for bit the same, and the reverse solve returns to the start."""
    lattice = Lattice((41,), (0.05,), periodic=False)
    params = dict(N=8.0, ito_correction=True, mobility="entropy", vdw=0.0, spring=0.0,
                  spring_length=0.5, seed=4)
    scheme = Midpoint(lattice, params, np.full(2, 0.01), 1e-6)
    x = np.linspace(-1, 1, 41)[lattice.free]
    h0 = 0.01 + np.maximum(1 - x ** 2 / 0.25, 0.0)
    runs = []
    for members in (np.array([0, 1, 2]), np.array([1])):
        h = np.tile(h0, (len(members), 1))
        lin = scheme.linearization(h)
        accepted = 0
        for step in range(10):
            h, lin, tally = scheme.step(h, lin, *scheme.inputs(members, step, 0, 0))
            accepted += 1 - tally[1][members == 1][0]
        runs.append(h[members == 1][0])
    np.testing.assert_array_equal(runs[0], runs[1])
    assert accepted >= 8 and np.abs(runs[0] - h0).max() > 1e-4


def test_midpoint_refuses_a_grid_it_cannot_run(tmp_path):
    """2D (or periodic) has face moves that move no mass: one line, exit 2, no file."""
    out = tmp_path / "m.h5"
    r = run_cli("-blister_dim", 2, "-da_grid_x", 9, "-da_grid_y", 9, "-blister_N", 1,
                "-blister_noise_scheme", "midpoint", "-blister_dt", 1e-8, "-blister_t_end",
                1e-7, "-blister_output", out)
    assert r.returncode == 2 and not out.exists()
    assert r.stderr.strip().count("\n") == 0 and "-blister_noise_scheme midpoint" in r.stderr


def test_brownian_tree_halves_sum_to_the_whole():
    """The increment over dt is the sum of its two dt/2 halves (and so on down), and every
    level's normals are standard and independent of the level above."""
    lower, comp = np.arange(5000), np.zeros(5000, int)
    members = np.array([0, 3])
    whole = face_normals(9, members, 17, 0, 0, lower, comp)
    halves = [face_normals(9, members, 17, 1, k, lower, comp) for k in (0, 1)]
    quarters = [face_normals(9, members, 17, 2, k, lower, comp) for k in range(4)]
    np.testing.assert_allclose(whole, (halves[0] + halves[1]) / np.sqrt(2), atol=1e-12)
    np.testing.assert_allclose(halves[1], (quarters[2] + quarters[3]) / np.sqrt(2), atol=1e-12)
    for z in halves + quarters:
        assert abs(z.mean()) < 0.03 and abs(z.std() - 1) < 0.03
    assert abs(np.corrcoef(halves[0][0], halves[1][0])[0, 1]) < 0.03  # the bridge is free
    assert abs(np.corrcoef(whole[0], halves[0][0])[0, 1] - np.sqrt(0.5)) < 0.03


def run(tmp_path, name, *args, ranks=1):
    out = tmp_path / f"{name}.h5"
    r = run_cli(*N8, *args, "-blister_output", out, ranks=ranks)
    assert r.returncode == 0, r.stderr
    return h5py.File(out, "r")


def test_batch_members_equal_single_runs(tmp_path):
    """Member k of a batch of 3 (and of batches of 2 + 1) is a single run of realization k,
    to round-off (4e-14 measured) and with the same accepted steps."""
    common = ("-blister_t_end", 2e-5, "-blister_realizations", 3)
    batch = run(tmp_path, "batch", *common, "-blister_batch", 3)
    split = run(tmp_path, "split", *common, "-blister_batch", 2)
    e = batch["ensemble"]
    assert e["R"].shape == (3, 7)
    for key in ("R", "H", "mass", "rejections"):
        np.testing.assert_allclose(split["ensemble"][key][:], e[key][:], rtol=1e-9, err_msg=key)
    for k in range(3):
        one = run(tmp_path, f"one{k}", "-blister_t_end", 2e-5, "-blister_realization_first", k,
                  "-blister_realizations", 1)
        np.testing.assert_allclose(one["diagnostics/R"][:], e["R"][k], rtol=1e-9)
        np.testing.assert_array_equal(one["interventions/rejections"][:], e["rejections"][k])
    assert np.abs(e["R"][0] - e["R"][1]).max() > 1e-4  # own streams


@pytest.mark.mpi
def test_two_ranks_share_the_members(tmp_path):
    common = ("-blister_t_end", 2e-5, "-blister_realizations", 5, "-blister_batch", 2)
    one = run(tmp_path, "one", *common)
    two = run(tmp_path, "two", *common, ranks=2)
    for key in ("R", "H", "mass", "rejections", "h_mean"):
        np.testing.assert_allclose(two["ensemble"][key][:], one["ensemble"][key][:], rtol=1e-9,
                                   err_msg=key)


@pytest.mark.parametrize("ranks", [1, pytest.param(2, marks=pytest.mark.mpi)])
def test_stop_and_restart_continue_every_member_bitwise(tmp_path, ranks):
    """A run stopped mid-batch (and between batches) and restarted from its checkpoint
    repeats the uninterrupted run bit for bit, for every member."""
    common = ("-blister_t_end", 2e-5, "-blister_realizations", 4, "-blister_batch", 1,
              "-blister_checkpoint_steps", 40)
    ref = run(tmp_path, "ref", *common, ranks=ranks)
    out, ck = tmp_path / "run.h5", tmp_path / "run.ckpt"
    r = run_cli(*N8, *common, "-blister_checkpoint", ck, "-blister_stop_at", 1.2e-5,
                "-blister_output", out, ranks=ranks)
    assert r.returncode == 0 and "stopped at t=1.200000e-05" in r.stderr, r.stderr
    r = run_cli(*N8, *common, "-blister_checkpoint", ck, "-blister_restart", ck,
                "-blister_output", out, ranks=ranks)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["status"] == "finished" and f.attrs["restarts"] == 1
        for key in ("R", "H", "mass", "rejections", "h_mean"):
            np.testing.assert_array_equal(f["ensemble"][key][:], ref["ensemble"][key][:],
                                          err_msg=key)


def test_restart_refuses_another_model(tmp_path):
    """Every option whose role (options.ROLES) is model, stream or schedule, and the step of
    a noisy run, is the checkpoint's identity: changing one is refused with one line, and
    the output is not touched."""
    ck, out = tmp_path / "run.ckpt", tmp_path / "run.h5"
    common = ("-blister_t_end", 2e-5, "-blister_realizations", 1, "-blister_checkpoint", ck,
              "-blister_output", out)
    assert run_cli(*N8, *common, "-blister_stop_at", 1e-5).returncode == 0
    before = out.read_bytes()
    for flag, value, needle in [("-blister_spring", 100, "-blister_spring is 100.0 here but 0.0"),
                                ("-blister_ito_correction", "false", "-blister_ito_correction"),
                                ("-blister_noise_dt", 5e-7, "-blister_noise_dt"),
                                ("-blister_dt", 1.5625e-8, "-blister_dt"),
                                ("-blister_nsave", 7, "-blister_nsave")]:
        r = run_cli(*N8, *common, "-blister_restart", ck, flag, value)
        assert r.returncode == 2 and needle in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
    assert out.read_bytes() == before


def test_every_option_says_what_it_is_to_a_restart():
    """An option cannot be declared without its role, so none can be left out of the
    checkpoint identity by forgetting it."""
    from tsblister.checkpoint import IDENTITY
    from tsblister.options import OPTIONS, Option

    with pytest.raises(TypeError):
        Option("new", "real", 0.0, "a new option without a role")
    assert {"dim", "N", "seed", "spring", "vdw", "ito_correction", "t_end"} <= set(IDENTITY)
    assert not {"output", "quiet", "checkpoint", "restart", "stop_at"} & set(IDENTITY)
    assert all(o.role for o in OPTIONS)


def test_n8_conserves_mass_and_stays_positive(tmp_path):
    """N = 8, eps = 0.01: 2000 Metropolis steps of 1e-6; no truncation, rejections counted."""
    f = run(tmp_path, "long", "-blister_realizations", 2, "-blister_t_end", 2e-3, "-blister_dt", 1e-6,
            "-blister_snapshot_every", 1)
    e = f["ensemble"]
    mass = e["mass"][:]
    assert np.abs(mass / mass[:, :1] - 1).max() < 1e-12
    assert f["snapshots/h"][:].min() > 0
    rejected = e["rejections"][:]
    assert np.all(np.diff(rejected, axis=1) >= 0) and rejected[:, -1].min() > 0
    assert f["interventions/limited_faces"][:].max() == 0
    print(f"N=8: {rejected[:, -1]} rejections of 2000 steps, mass error "
          f"{np.abs(mass / mass[:, :1] - 1).max():.1e}, min h {f['snapshots/h'][:].min():.2e}")


@pytest.mark.parametrize("given, want, block", [
    ({}, "midpoint", 0), ({"blister_bc": "periodic"}, "metropolis", 0),
    ({"blister_dim": "2"}, "midpoint", 4), ({"blister_dim": "2", "blister_block_size": "6"},
                                            "midpoint", 6),
    ({"blister_bc": "periodic", "blister_block_size": "5"}, "midpoint", 5),
    ({"blister_noise_scheme": "metropolis"}, "metropolis", 0)])
def test_auto_takes_the_midpoint_scheme_where_it_runs(given, want, block):
    """auto: the whole-film midpoint scheme in 1D pinned, metropolis in 1D periodic, the
    midpoint scheme in blocks (of 4 unless given) in 2D or wherever a block size is given."""
    params = read_options(given)
    assert (params["noise_scheme"], params["block_size"]) == (want, block)


def test_blocks_refuse_a_scheme_without_them():
    with pytest.raises(InputError, match="-blister_block_size: only -blister_noise_scheme "
                                         "midpoint moves blocks"):
        read_options({"blister_dim": "2", "blister_block_size": "4",
                      "blister_noise_scheme": "ts_midpoint"})
