"""The engine's prefix sums (epdem.kernels.engine.neighbours.make_exclusive_scan) against numpy's
cumulative sum, with the block totals added serially (the CPU's) and in parallel Hillis–Steele
passes (a GPU's), for sizes that leave the last block full, short, or the only one, and block
counts that end the passes in either buffer."""
import numpy as np
import pytest


@pytest.mark.parametrize("parallel_totals", [False, True], ids=["serial-totals", "parallel-totals"])
@pytest.mark.parametrize("size, block", [(1, 64), (64, 64), (1000, 64), (4097, 16), (1500, 4)])
def test_the_blocked_scan_is_numpys_exclusive_cumulative_sum(size, block, parallel_totals):
    import taichi as ti

    from epdem.kernels import runtime
    from epdem.kernels.engine.neighbours import make_exclusive_scan

    runtime.init()
    blocks = (size + block - 1) // block
    count = ti.field(ti.i32, shape=size)
    start = ti.field(ti.i32, shape=size + 1)
    totals, offsets = ti.field(ti.i32, shape=blocks), ti.field(ti.i32, shape=blocks + 1)
    swap = ti.field(ti.i32, shape=blocks) if parallel_totals else None
    scan = make_exclusive_scan(size, block, totals, offsets, swap)

    @ti.kernel
    def run():
        scan(count, start)

    values = np.random.default_rng(size + block).integers(0, 40, size).astype(np.int32)
    count.from_numpy(values)
    start.fill(-7)
    run()
    expected = np.concatenate([[0], np.cumsum(values)])
    np.testing.assert_array_equal(start.to_numpy(), expected)
