"""-blister_dt_doubling_times: a run whose step doubles is the run of each fixed step over
its piece, on the same Brownian path."""

import numpy as np
import pytest
from petsc4py import PETSc

from tsblister.options import read_options
from tsblister.run import integrate
from tsblister.schedule import StepSchedule, save_times
from tsblister.steppers.batched import BatchedStepper

CASES = {
    "2D blocks": {"dim": "2", "da_grid_x": "13", "da_grid_y": "13", "N": "2",
                  "block_size": "4"},
    "1D midpoint": {"da_grid_x": "33", "N": "4"},
    "1D metropolis periodic": {"da_grid_x": "32", "N": "1", "bc": "periodic",
                               "noise_scheme": "metropolis"},
}
DT, TIMES, T_END = 2e-7, (1.6e-6, 3.2e-6), 4.8e-6  # steps of 2e-7, 4e-7 and 8e-7


def params_of(case, **more):
    text = dict(CASES[case], dt=DT, noise_dt=8e-7, t_end=T_END, save="linear", nsave=6)
    text.update(more)
    return read_options({f"blister_{k}": str(v) for k, v in text.items() if k[:3] != "da_"})


@pytest.fixture
def grid_options(petsc_options):
    def set_for(case):
        petsc_options(**{k: v for k, v in CASES[case].items() if k.startswith("da_")})
    return set_for


@pytest.mark.parametrize("case", CASES)
def test_a_doubling_run_is_the_fixed_step_runs_of_its_pieces(case, grid_options):
    """Two members with the step doubled at 1.6e-6 and 3.2e-6 end bitwise where three fixed-
    step runs take them: 2e-7 to 1.6e-6, then 4e-7 from there to 3.2e-6, then 8e-7 to the
    end, each started from the last one's film at its time (so each step is the same node
    of the Brownian tree, with the same draws); the save times are the step ends."""
    grid_options(case)
    doubling = params_of(case, dt_doubling_times="1.6e-6,3.2e-6")
    assert list(save_times(doubling)) == pytest.approx(np.linspace(0.8e-6, T_END, 6))
    whole = BatchedStepper(PETSc.COMM_SELF, doubling)
    whole.start([0, 1])
    whole.advance(lambda: None)
    assert whole.step == 8 + 4 + 2 and whole.time == pytest.approx(T_END)

    h, counts, t0 = None, None, 0.0
    for k, t1 in enumerate(TIMES + (T_END,)):
        piece = BatchedStepper(PETSc.COMM_SELF, params_of(case, dt=DT * 2 ** k, t_end=t1))
        piece.start([0, 1], None if h is None else {
            "attrs": {"step": 0, "t": t0}, "arrays": {"h": h, "counts": counts}})
        piece.advance(lambda: None)
        h, counts, t0 = piece.h, piece.counts, t1
    np.testing.assert_array_equal(whole.h, h)
    np.testing.assert_array_equal(whole.counts, counts)
    assert counts[0].min() > 0 and np.all(h > 0)


def test_the_steps_tile_the_path():
    """The pieces' steps: 2^k units of -blister_dt from the k-th doubling time on, and a
    time between step ends rounds up to the next one."""
    s = StepSchedule({"dt": 1.0, "dt_doubling_times": (4.0, 12.0)})
    assert [s.piece(u) for u in (0, 3, 4, 11, 12, 100)] == [0, 0, 1, 1, 2, 2]
    assert [s.round_up(t) for t in (0.5, 4.0, 4.5, 12.0, 12.5, 16.0)] == \
        [1.0, 4.0, 6.0, 12.0, 16.0, 16.0]


def test_a_run_with_a_doubling_records_its_save_times(grid_options):
    """Through the driver: the rows are at the save times, and a run without the option is
    the run of its first piece."""
    case = "1D midpoint"
    grid_options(case)
    rec = integrate(BatchedStepper(PETSc.COMM_SELF, params_of(
        case, dt_doubling_times="1.6e-6,3.2e-6")))
    np.testing.assert_allclose(rec.rows["t"], np.concatenate([[0], np.linspace(
        0.8e-6, T_END, 6)]), rtol=1e-12)
    fixed = integrate(BatchedStepper(PETSc.COMM_SELF, params_of(case, t_end=1.6e-6, nsave=2)))
    np.testing.assert_array_equal(fixed.rows["R"], rec.rows["R"][:3])
