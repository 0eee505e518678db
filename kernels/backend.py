"""What epdem does differently on Taichi's backends (cpu, cuda, vulkan), decided in one place.

The kernels and the physics are the same on every backend. These choices differ:

* **One-thread serial stepping** (``serial_stepping``): on the CPU a small engine steps on one
  thread, the steps between two rebuilds in one launch (DEMEngine ``serial``), because a launch
  and its parallel loops cost more than the work. Not on a GPU, where one thread is far slower
  than a core and a launch is cheap.
* **CPU worker threads and their pinning** (``cpu_threads``, ``pins_workers``): only the CPU has
  Taichi worker threads to count and to pin (epdem.kernels.runtime).
* **8-byte alignment** (``i32_field``, ``row_padding``): Taichi's SPIR-V backend packs fields
  and struct members with no padding, and addresses an 8-byte value (f64, i64) at its byte
  offset rounded down to a multiple of 8. An f64 behind an odd number of 4-byte values
  therefore overlaps its neighbour: in f64 runs the contact rows' state records overwrote their
  inbox slots, the parallel stepping kernel's 4-byte progress counter the radius of particle 0,
  and a tracked contact's displacement the step counter of the tracked samples. Taichi lays out
  the fields of one SNode tree in an order of its own (not the order of creation), so on Vulkan
  every i32 field of an odd element count is given a tree, a buffer, of its own, and the rows
  carry a pad member: every field and struct then starts 8-byte aligned, as the CPU and CUDA
  (LLVM) align them by themselves.
* **f64** (``f64``): the CPU and CUDA always run it; a Vulkan device only with the
  ``shaderFloat64`` feature, which Taichi's SPIR-V code generator checks when it compiles an f64
  kernel. :func:`probe` compiles and runs one (Mesa's lavapipe has the feature and runs it).
  Without it ``--precision f64`` is refused in one line.
* **the accumulators' float** (``accumulator_float``): the energy ledger, the removed kinetic
  energy and the tracked-contact samples accumulate in f64 on the CPU and CUDA, in the run's
  float on Vulkan (an f32 run there then holds no 8-byte value to align).
* **the partner's force** (``partner_atomics``): each pair contact is evaluated once, by its
  lower-index particle's thread, which must also give the partner its share. On the CPU the
  share is stored in the partner's inbox and summed by the partner's thread (a float atomic is a
  compare-and-swap loop there: 40 % of the pair loop when the engine had them). On a GPU it is
  added to the partner's force atomically, as a GPU adds floats atomically at little cost: no
  inbox is allocated, filled at the rebuild, written for every candidate row and read back, and
  each particle's force is zeroed, then summed atomically (epdem.kernels.engine.contacts).
* **the prefix sums** (``scan_block``, ``serial_scan_totals``; epdem.kernels.engine.neighbours):
  blocks scanned in parallel, one thread a block, then the block totals. On the CPU blocks of 1024
  (a core scans one at memory speed, and the totals are few) and the totals in one serialized
  loop; on a GPU blocks of 64 (a GPU needs many threads) and the totals in log₂ of their count
  parallel passes (Hillis–Steele), so that no rebuild waits on a loop run by a single GPU thread.
* **the branch census** (an i64 count per branch, a CPU benchmark tool) is refused on Vulkan.

The same on every backend, and why:

* **compute graphs**: the parallel engine launches its steps in Taichi compute graphs, which
  Taichi builds on the CPU, CUDA and Vulkan alike.
* **the particle fields**: structure of arrays (one field per quantity) everywhere.
* **the stepping loops' ranges are compiled in** (the particle count n, a launch that must not
  step skips the work inside): a GPU backend runs a loop of runtime length on a grid of fixed
  size (65,536 threads on Taichi's Vulkan backend), which on lavapipe made a step of a
  one-sphere scene cost 13–56 ms (epdem.kernels.engine.integrate).
* **integer atomics only at the top level of a parallel loop**: Mesa's lavapipe (22.3)
  miscompiles an integer atomic in a loop with bounds read from memory nested in another loop
  (the invocation stops running its loops), so the neighbour rebuild takes its counts and slots
  in flat loops (epdem.kernels.engine.neighbours, build_neighbours), and observe reduces each
  particle's largest overlap once per particle (an f64 atomic max is an integer compare-and-swap
  loop there), and a contact that first yields is given its tracking slot after the contact loop,
  at the top level of the particle loop (epdem.kernels.engine.probes, claim_yielding). The
  partners' float atomic adds (partner_atomics) do sit in the loop over a particle's rows:
  lavapipe runs them correctly in f32 and f64 (tests/engine/test_backends.py).
* **the prefix sums are the engine's own** (epdem.kernels.engine.neighbours), since Taichi's parallel
  scan does not run on the CPU.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import taichi as ti


@dataclass(frozen=True)
class Backend:
    arch: str  # "cpu", "cuda" or "vulkan"
    cpu_threads: int | None  # Taichi's CPU worker threads; None on a GPU
    f64: bool  # the device runs f64 arithmetic

    @property
    def serial_stepping(self) -> bool:
        """Whether small engines step on one thread (the serial kernel)."""
        return self.arch == "cpu"

    @property
    def pins_workers(self) -> bool:
        """Whether Taichi's worker threads are pinned to CPUs of their own (epdem.kernels.runtime)."""
        return self.arch == "cpu"

    @property
    def partner_atomics(self) -> bool:
        """Whether a pair's force on its partner is added to the partner's force atomically (a GPU)
        instead of being left in the partner's inbox for its own thread to sum (the CPU)."""
        return self.arch != "cpu"

    @property
    def scan_block(self) -> int:
        """Entries per block of the engine's prefix sums (module doc)."""
        return 1024 if self.arch == "cpu" else 64

    @property
    def serial_scan_totals(self) -> bool:
        """Whether the prefix sums add up their block totals in one serialized loop (the CPU) rather
        than in parallel passes (a GPU)."""
        return self.arch == "cpu"

    @property
    def row_padding(self) -> bool:
        """Whether structs that mix 4- and 8-byte members carry a pad member (module doc)."""
        return self.arch == "vulkan"

    def accumulator_float(self, real):
        """The float of the energy ledger and the tracked-contact samples in a run of float ``real``."""
        return ti.f64 if self.f64 and self.arch != "vulkan" else real

    def i32_field(self, shape, components: int | None = None):
        """An i32 field of ``shape`` (of vectors of ``components`` where given), 8-byte aligned: on
        Vulkan a field whose size is 4 bytes short of a multiple of 8 gets an SNode tree (a buffer)
        of its own, as Taichi lays out the fields of one tree in an order of its own choosing, so
        that no pad placed beside the field is sure to follow it (module doc)."""
        def make(**placed):
            if components:
                return ti.Vector.field(components, ti.i32, **placed)
            return ti.field(ti.i32, **placed)

        axes = (shape,) if isinstance(shape, int) else tuple(shape)
        if self.arch != "vulkan" or (4 * (components or 1) * int(np.prod(axes, dtype=np.int64))) % 8 == 0:
            return make(shape=shape)
        field = make()
        builder = ti.FieldsBuilder()
        if axes:
            builder.dense(ti.axes(*range(len(axes))), axes).place(field)
        else:
            builder.place(field)
        builder.finalize()
        return field

    def precision_refusal(self, precision: str) -> str | None:
        """Why this device cannot run ``precision``, or None where it can."""
        if precision == "f64" and not self.f64:
            return f"the {self.arch} device has no f64 (Vulkan's shaderFloat64 feature): use --precision f32"
        return None


def probe(arch: str) -> Backend:
    """The Backend of the Taichi runtime just initialised on ``arch``."""
    cfg = ti.lang.impl.current_cfg()
    return Backend(arch=arch, cpu_threads=int(cfg.cpu_max_num_threads) if arch == "cpu" else None,
                   f64=arch != "vulkan" or _runs_f64())


def _runs_f64() -> bool:
    """Whether the device compiles and runs an f64 kernel with f64 rounding: Taichi refuses to
    generate SPIR-V for f64 where the device lacks the feature."""
    tiny = 2.0 ** -40  # lost in f32 arithmetic (1 + 2^-40 rounds to 1), kept in f64
    terms = ti.field(ti.f64, shape=2)

    @ti.kernel
    def add():
        terms[0] = terms[0] + terms[1]

    try:
        terms.from_numpy(np.array([1.0, tiny]))
        add()
        return terms.to_numpy()[0] == 1.0 + tiny
    except Exception:  # Taichi's compile-error types differ between its versions
        return False
