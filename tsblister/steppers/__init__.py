"""The steppers: how the members of a run advance, behind one small interface that the
driver (run.py) uses.

ts.TSStepper: one member at a time in PETSc TS (the deterministic runs and the TS noise
schemes: explicit, implicit, ts_midpoint), spread over the ranks of its communicator.
batched.BatchedStepper: B members at a time in (members, free nodes) arrays on a
lattice.Lattice, each rank its own members, with the frozen-mobility Metropolis step
(metropolis.py, any grid) or the implicit-midpoint Metropolis step (midpoint.py, 1D
pinned, compiled).

A stepper has

  grid, comm       the Grid of its nodes; the mpi4py communicator of its collectives
  kind             what it is, in its checkpoints ("ts", "metropolis", "midpoint")
  shared           True: every rank of comm holds the same members, and rank 0 of comm
                   reports them; False: each rank holds and reports its own
  keeps_history    True when a checkpoint must restart a multistep history
  rounds()         this rank's realizations, one array per round
  start(members, state=None)   begin a round (state: this rank's part of a checkpoint)
  advance(after_step)          step the round to t_end, calling after_step() after each step
  time, step, finished, at_boundary()   where the round is; whether it may stop there
  heights(t)       (members, [ny,] nx) at save time t on the reporting ranks, else None
  interventions()  {name in INTERVENTIONS: array over members}, cumulative
  state()          {"attrs": scalars, "arrays": arrays} of this rank's part, for a
                   checkpoint (None on a rank that does not report)
  restart_history(), progress(), describe()
The collective ones (heights, interventions, state) are called on every rank of comm.
"""

INTERVENTIONS = ("limited_faces", "snes_failures", "step_rejections", "rejections", "nonpositive",
                 "moves")
BATCHED = ("metropolis", "midpoint")  # noise schemes of BatchedStepper


def batched(params):
    """Whether the run's options take the BatchedStepper (a noisy run of a batched scheme)."""
    return params["N"] > 0 and params["noise_scheme"] in BATCHED


def make_stepper(comm, params, group=(0, 1)):
    """The stepper of the run's options on the PETSc communicator `comm` (TS: one of
    `group` = (index, count) ensemble groups)."""
    if batched(params):
        from .batched import BatchedStepper
        return BatchedStepper(comm, params)
    from .ts import TSStepper
    return TSStepper(comm, params, group)
