"""One benchmark case of the midpoint scheme in blocks: `python bench/block_case.py NODES DT
BLOCK MEMBERS STEPS N` (1 rank, in process).

Builds the batched scheme of a 2D run (options/n0_2d.opts's blister on NODES^2, noise N on
the path of 8 dt), builds every partition of the blocks (a run keeps them), makes two
warm-up steps (numba's cache), then times STEPS steps of MEMBERS members and prints one
JSON line: ms per member-step, moves a member-step, the fraction of them accepted.
"""

import itertools
import json
import sys
import time

import numpy as np

from tsblister.grid import Grid
from tsblister.lattice import Lattice
from tsblister.model import Blister
from tsblister.options import read_options
from tsblister.steppers.blocks import BlockMidpoint


def main(argv):
    nodes, dt, block, members, steps, N = (int(argv[1]), float(argv[2]), int(argv[3]),
                                           int(argv[4]), int(argv[5]), float(argv[6]))
    import petsc4py
    petsc4py.init([argv[0]])
    from petsc4py import PETSc
    params = read_options({"blister_dim": "2", "blister_N": str(N), "blister_dt": str(dt),
                           "blister_block_size": str(block)})
    opts = PETSc.Options()
    opts["da_grid_x"], opts["da_grid_y"] = nodes, nodes
    grid = Grid.of(PETSc.COMM_SELF, params)
    lattice = Lattice(grid.sizes, grid.spacing, grid.periodic)
    h0 = Blister(grid, params).initial_height().ravel()
    scheme = BlockMidpoint(lattice, params, h0[~lattice.free], dt)
    for offset in itertools.product(range(block), repeat=2):  # a long run's kept partitions
        scheme.blocks.partition(offset)
    who = np.arange(members)
    h = np.tile(h0[lattice.free], (members, 1))
    lin = scheme.linearization(h)
    for n in range(2):
        h, lin, _ = scheme.step(h, lin, *scheme.inputs(who, n >> 3, 3, n & 7))
    tally = np.zeros(3)
    start = time.perf_counter()
    for n in range(2, 2 + steps):
        h, lin, t = scheme.step(h, lin, *scheme.inputs(who, n >> 3, 3, n & 7))
        tally += t.sum(axis=1)
    wall = time.perf_counter() - start
    print(json.dumps({"ms_per_member_step": 1e3 * wall / (steps * members),
                      "moves": tally[0] / (steps * members),
                      "accepted": 1 - tally[1] / tally[0]}), flush=True)


if __name__ == "__main__":
    main(sys.argv)
