"""Headless Rerun recording of an epdem run (``.rrd`` file, never a viewer).

One :class:`Recorder` owns an explicit :class:`rerun.RecordingStream` (not the
global one) whose only sink is a file (``RecordingStream.save``).  Nothing is
spawned or served; open the result later with ``rerun run.rrd``.

Rerun's file sink only logs a failed write (then its flush may time out and its
disconnect hang), so it writes into a pipe, which a thread copies into the file
(:class:`epdem.output_file.StreamCopy`): the first failed write (a full disk) is
kept as an OutputError, :attr:`Recorder.failure`, raised by
:meth:`Recorder.check` and at :meth:`Recorder.close`; the pipe is drained on,
so logging never blocks on a dead file.  :meth:`Recorder.flush` waits until
everything logged is in the file.

What is logged (entity paths)
-----------------------------
``walls/<name>``                 static wall geometry, as its wall type draws
                                 it (epdem.kernels.walls): Mesh3D for a surface
                                 (a plane, a rectangle, an orifice plate),
                                 LineStrips3D for lines (a cylinder, a cone);
                                 ``walls/<name>/edges`` holds the outline of
                                 meshed walls (and the hole of an orifice). A
                                 moving wall's entity gets a Transform3D per
                                 frame (:meth:`Recorder.log_wall_pose`): the
                                 drawing at t = 0 moved and turned to where
                                 the wall is.
``particles``                    Points3D per frame, coloured by speed
                                 (viridis, running-max scale) or by material id.
``series/<name>``                rr.Scalars per frame; names declared in the
                                 constructor get a static rr.SeriesLines label.
``contacts/<k>/P|Q|q_star``      rr.Scalars (SI: N, N, dimensionless).
``contacts/<k>/normal_loop``     LineStrips2D, P [N] against overlap δn [µm].
``contacts/<k>/tangential_loop`` LineStrips2D, Q [N] against tangential
                                 displacement δ [µm].  (Units of the 2-D plots
                                 are configurable and always written in the
                                 strip label and the view name; the scalar
                                 series stay SI.)  Both loop entities carry a
                                 static ``Transform3D(scale=[1, -1, 1])``: the
                                 2-D view's y axis points down, so this makes
                                 positive force point up while the stored
                                 strip points keep their true sign.

Timelines: ``step`` (sequence) and ``sim_time`` (duration, seconds), both set
by :meth:`Recorder.set_time`.  A blueprint (3-D view of particles + walls as
the main view, a time-series view of ``series/**``, one tab per tracked contact
with the two loops and the P/Q and q* series) is sent with the recording.

Particles: radii are logged only when they change (first frame, then whenever
the array differs from the cached one); a monodisperse radii array is logged
as a single splatted value.  Rerun's latest-at semantics carry them to later
frames.  They are deliberately *not* logged ``static=True``: static data
always wins over temporal data of the same component, so a later change
(insertion of a different size class) could never be shown.  Colours are
``(N, 4)`` uint8 arrays from a 256-entry lookup table; colours by material are
re-logged only when the ids change.  Measured here (CPU, rerun 0.41.0): 20,000
particles take ~0.6 ms of Python per frame coloured by speed and ~0.2 ms by
material, and add ~290 kB / ~240 kB per frame to the file (100 particles:
~1.5 kB).  Scalar samples (``series/*`` and ``contacts/<k>/P|Q|q_star``) are
buffered and written with ``send_columns``: one ``rr.log(rr.Scalars)`` costs
~100 µs, a buffered sample ~2 µs.

View it: ``rerun run.rrd``; headless screenshot: ``Xvfb :99 &`` then
``DISPLAY=:99 rerun --port auto --screenshot-to shot.png --window-size
1280x720 run.rrd`` (needs a Vulkan driver, e.g. mesa-vulkan-drivers).

File finalisation and interruption (measured with rerun-sdk 0.41.0)
-------------------------------------------------------------------
* ``RecordingStream.save(path)`` (``write_footer=True`` by default) streams
  chunks to the file as the batcher flushes them (default ChunkBatcherConfig:
  every 200 ms or 2 MiB), and
  writes the RRD *footer* (a manifest of all chunks) only when the file sink is
  closed: on ``RecordingStream.disconnect()``, when the stream is dropped, or
  by rerun's own ``atexit`` shutdown hook at a normal interpreter exit.
  ``flush()`` alone pushes the pending chunks but writes no footer.
* ``rerun rrd verify`` checks footers by default (``--check-footers=true``): a
  file whose footer was never written fails with "Missing RRD footer / no RRD
  manifests", although its chunks are readable (``verify
  --check-footers=false`` passes, the viewer loads it as a "legacy" RRD, and
  ``rerun rrd optimize bad.rrd -o good.rrd`` rewrites it with a footer).
* SIGTERM with the default disposition kills the interpreter without running
  ``finally:`` blocks or ``atexit`` hooks: no footer, and whatever was still in
  the batcher (up to ~200 ms of data) plus this module's scalar buffer (up to
  0.25 s, see :meth:`Recorder.log_scalars`) and any not-yet-re-logged loop
  points are lost; everything before is in the file.  SIGKILL behaves the
  same and cannot be helped.  An unhandled exception, ``sys.exit`` or Ctrl-C
  (KeyboardInterrupt) run ``finally:``/``with`` blocks and ``atexit``, so the
  file is complete.
* Therefore: use the Recorder as a context manager (or ``try/finally:
  rec.close()``) and, for SIGTERM, install a handler that calls
  :meth:`Recorder.close` -- :func:`close_on_signals` does that (close, then
  chain to the previous handler or raise ``SystemExit(128 + signum)``).  The
  Recorder also registers an ``atexit`` hook so the contact loops are flushed
  on a normal exit even without an explicit close().
* ``close()`` is idempotent and safe at any point: before any frame, twice,
  re-entered from a signal handler that interrupted a ``log_*`` call (the
  inner call returns at once; every ``log_*`` call after close is a no-op), or
  from ``atexit``.  Once closed, the stream is disconnected; rerun ignores
  data logged to it afterwards (the file is not touched).

:func:`verify_rrd` runs ``rerun rrd verify`` in a subprocess and returns the
entity paths of the recording store (read with ``rerun.chunk.RrdReader``,
falling back to parsing ``rerun rrd print``).
"""

from __future__ import annotations

import atexit
import functools
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import warnings
import weakref
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from epdem.kernels.walls import wall_geometry
from epdem.kernels.walls.drawing import WallMesh

from .errors import OutputError
from .output_file import StreamCopy

__all__ = ["Recorder", "verify_rrd", "close_on_signals", "rerun_cli"]

# --------------------------------------------------------------------------
# colours
# --------------------------------------------------------------------------

# viridis sampled at i/9 (matplotlib's published hex stops)
_VIRIDIS_STOPS = np.array(
    [
        [0x44, 0x01, 0x54], [0x48, 0x28, 0x78], [0x3E, 0x49, 0x89], [0x31, 0x68, 0x8E],
        [0x26, 0x82, 0x8E], [0x1F, 0x9E, 0x89], [0x35, 0xB7, 0x79], [0x6E, 0xCE, 0x58],
        [0xB5, 0xDE, 0x2B], [0xFD, 0xE7, 0x25],
    ],
    dtype=np.float64,
)


def _build_lut(stops: np.ndarray, n: int = 256) -> np.ndarray:
    x = np.linspace(0.0, 1.0, len(stops))
    t = np.linspace(0.0, 1.0, n)
    lut = np.empty((n, 4), dtype=np.uint8)
    for c in range(3):
        lut[:, c] = np.round(np.interp(t, x, stops[:, c])).astype(np.uint8)
    lut[:, 3] = 255
    return lut


SPEED_LUT = _build_lut(_VIRIDIS_STOPS)  # (256, 4) uint8

# tab10 palette for material ids (id % 10)
MATERIAL_PALETTE = np.array(
    [
        [0x1F, 0x77, 0xB4, 255], [0xFF, 0x7F, 0x0E, 255], [0x2C, 0xA0, 0x2C, 255],
        [0xD6, 0x27, 0x28, 255], [0x94, 0x67, 0xBD, 255], [0x8C, 0x56, 0x4B, 255],
        [0xE3, 0x77, 0xC2, 255], [0x7F, 0x7F, 0x7F, 255], [0xBC, 0xBD, 0x22, 255],
        [0x17, 0xBE, 0xCF, 255],
    ],
    dtype=np.uint8,
)

_DEFAULT_PARTICLE_COLOR = np.array([[190, 190, 200, 255]], dtype=np.uint8)
_WALL_FILL = (150, 170, 200, 70)  # semi-transparent
_WALL_LINE = (210, 215, 225, 255)
_LINE_RADIUS_UI = -1.0  # negative radius = UI points in Rerun

_LENGTH_UNITS = {"m": 1.0, "mm": 1e3, "um": 1e6, "µm": 1e6, "nm": 1e9}
_FORCE_UNITS = {"N": 1.0, "kN": 1e-3, "mN": 1e3, "uN": 1e6, "µN": 1e6}
_UNIT_DISPLAY = {"um": "µm", "uN": "µN"}

_SCALAR_FLUSH_SECONDS = 0.25  # wall-clock latency of buffered scalar samples
_SCALAR_FLUSH_SAMPLES = 8192


# --------------------------------------------------------------------------
# small helpers
# --------------------------------------------------------------------------


def _entity(*parts: str) -> str:
    """Entity path from raw name parts; each part may itself contain '/'."""
    pieces: list[str] = []
    for p in parts:
        for q in str(p).split("/"):
            if q:
                pieces.append(rr.escape_entity_path_part(q))
    return "/".join(pieces)


def _timed(method):
    """Accumulate wall time spent in public methods; no-op once closed."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        if self._closed or self._closing:
            return None
        t0 = time.perf_counter()
        try:
            return method(self, *args, **kwargs)
        finally:
            self._log_seconds += time.perf_counter() - t0

    return wrapper


class _Loop:
    """Geometrically growing (n, 2) float32 buffer of loop points."""

    __slots__ = ("buf", "n", "pending")

    def __init__(self, capacity: int = 256) -> None:
        self.buf = np.empty((capacity, 2), dtype=np.float32)
        self.n = 0
        self.pending = 0  # calls since the strip was last logged

    def append(self, x: float, y: float) -> None:
        n = self.n
        if n == self.buf.shape[0]:
            new = np.empty((2 * n, 2), dtype=np.float32)
            new[:n] = self.buf[:n]
            self.buf = new  # swap before writing: a signal-handler close() sees a consistent buffer
        self.buf[n, 0] = x
        self.buf[n, 1] = y
        self.n = n + 1
        self.pending += 1

    def points(self) -> np.ndarray:
        return self.buf[: self.n]


def _atexit_close(ref: weakref.ReferenceType) -> None:
    rec = ref()
    if rec is not None:
        try:
            rec.close()
        except Exception:  # pragma: no cover - never let atexit raise
            pass


# --------------------------------------------------------------------------
# Recorder
# --------------------------------------------------------------------------


class Recorder:
    """Write one epdem run to a ``.rrd`` file (see the module docstring).

    Parameters
    ----------
    path: output ``.rrd`` file (parent folders are created).
    application_id: Rerun application id (blueprints are keyed on it).
    scene_name: recording name shown in the viewer (optional).
    tracked_contacts: number of contacts logged with :meth:`log_contact`
        (indices ``0 .. tracked_contacts-1``); each gets a blueprint tab.
    series: names of scalar series logged with :meth:`log_scalars`; each gets a
        static ``SeriesLines`` label.  Undeclared names can still be logged.
    loop_every: re-log each contact's growing loop strip at most every this
        many :meth:`log_contact` calls (the full loop is always flushed at
        :meth:`close`).  Each re-log stores the whole strip, so the file grows
        as O(n²/loop_every) in the number n of logged contact samples.
    loop_length_unit / loop_force_unit: units of the 2-D loop plots only
        (``m, mm, um, nm`` / ``N, kN, mN, uN``); scalar series stay SI.
    up_axis: ``"x"``, ``"y"`` or ``"z"``: world up direction for the 3-D view.
    speed_max: fixed top of the speed colour scale [m/s]; default: running max.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        application_id: str = "epdem",
        scene_name: str = "",
        tracked_contacts: int = 0,
        series: Sequence[str] = (),
        loop_every: int = 1,
        loop_length_unit: str = "um",
        loop_force_unit: str = "N",
        up_axis: str = "z",
        speed_max: float | None = None,
    ) -> None:
        t0 = time.perf_counter()
        self._closed = False
        self._closing = False
        self._log_seconds = 0.0
        self._result: dict | None = None

        if int(tracked_contacts) != tracked_contacts or tracked_contacts < 0:
            raise ValueError(f"tracked_contacts must be a non-negative integer, got {tracked_contacts!r}")
        if int(loop_every) != loop_every or loop_every < 1:
            raise ValueError(f"loop_every must be an integer >= 1, got {loop_every!r}")
        if loop_length_unit not in _LENGTH_UNITS:
            raise ValueError(f"loop_length_unit must be one of {sorted(_LENGTH_UNITS)}, got {loop_length_unit!r}")
        if loop_force_unit not in _FORCE_UNITS:
            raise ValueError(f"loop_force_unit must be one of {sorted(_FORCE_UNITS)}, got {loop_force_unit!r}")
        up = up_axis.lstrip("+").lower()
        if up not in ("x", "y", "z"):
            raise ValueError(f"up_axis must be 'x', 'y' or 'z', got {up_axis!r}")
        if isinstance(series, str):
            series = (series,)
        if speed_max is not None and not (math.isfinite(speed_max) and speed_max > 0):
            raise ValueError(f"speed_max must be a positive number, got {speed_max!r}")

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tracked_contacts = int(tracked_contacts)
        self.series = tuple(str(s) for s in series)
        self.loop_every = int(loop_every)
        self._len_scale = _LENGTH_UNITS[loop_length_unit]
        self._force_scale = _FORCE_UNITS[loop_force_unit]
        self._len_unit = _UNIT_DISPLAY.get(loop_length_unit, loop_length_unit)
        self._force_unit = _UNIT_DISPLAY.get(loop_force_unit, loop_force_unit)
        self._fixed_speed_max = None if speed_max is None else float(speed_max)

        # caches
        self._speed_max = 0.0
        self._radii_cache: np.ndarray | None = None
        self._ids_cache: np.ndarray | None = None
        self._colors_cache: np.ndarray | None = None  # material colours only
        self._colors_key: tuple | None = None
        self._walls_logged: set[str] = set()
        self._contact_labels: dict[int, str] = {}
        self._loops: dict[tuple[int, str], _Loop] = {}
        self._frames = 0
        self._step: int | None = None
        self._time_s: float | None = None
        self._scalar_buf: dict[str, list[tuple[int, float, float]]] = {}
        self._scalar_pending = 0
        self._scalar_flushed_at = time.perf_counter()

        self._rec = rr.RecordingStream(application_id, make_default=False, make_thread_default=False)
        self._copy = StreamCopy(self.path)  # OutputError (one line) if the file cannot be created
        try:
            self._rec.save(self._copy.sink)
        finally:
            self._copy.writer_opened()
        if scene_name:
            self._rec.send_recording_name(scene_name)
        self._rec.send_blueprint(self._blueprint(), make_active=True, make_default=True)

        coords = {"x": rr.ViewCoordinates.RIGHT_HAND_X_UP, "y": rr.ViewCoordinates.RIGHT_HAND_Y_UP,
                  "z": rr.ViewCoordinates.RIGHT_HAND_Z_UP}[up]
        self._rec.log("/", coords, static=True)
        for name in self.series:
            self._rec.log(_entity("series", name), rr.SeriesLines(names=name), static=True)
        for k in range(self.tracked_contacts):
            self._log_contact_styles(k, "")
            for loop in ("normal_loop", "tangential_loop"):
                self._rec.log(f"contacts/{k}/{loop}", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)

        self._atexit_cb = functools.partial(_atexit_close, weakref.ref(self))
        atexit.register(self._atexit_cb)
        self._log_seconds += time.perf_counter() - t0

    # ----------------------------------------------------------- blueprint
    def _blueprint(self) -> rrb.Blueprint:
        # one time-series view per group of series ("energy/kinetic" is in group "energy"), so that
        # quantities of very different scales (counts, joules, kilograms) get their own axes
        groups: dict[str, list[str]] = {}
        for name in self.series:
            groups.setdefault(name.split("/")[0] if "/" in name else "", []).append(name)
        if len(groups) > 1:
            series_view: Any = rrb.Vertical(*[
                rrb.TimeSeriesView(name=group or "series", origin="/series",
                                   contents=[f"+ /series/{n}" for n in names]) for group, names in groups.items()])
        else:
            series_view = rrb.TimeSeriesView(name="Series", origin="/series")
        overview = rrb.Horizontal(
            rrb.Spatial3DView(name="Particles & walls", origin="/", contents=["+ /particles/**", "+ /walls/**"]),
            series_view,
            column_shares=[3, 2],
            name="Overview",
        )
        tabs: list[Any] = [overview]
        lu, fu = self._len_unit, self._force_unit
        for k in range(self.tracked_contacts):
            tabs.append(
                rrb.Grid(
                    rrb.Spatial2DView(name=f"contact {k}: P [{fu}] vs δn [{lu}]", origin=f"/contacts/{k}",
                                      contents=["+ $origin/normal_loop/**"]),
                    rrb.Spatial2DView(name=f"contact {k}: Q [{fu}] vs δ [{lu}]", origin=f"/contacts/{k}",
                                      contents=["+ $origin/tangential_loop/**"]),
                    rrb.TimeSeriesView(name=f"contact {k}: P, Q [N]", origin=f"/contacts/{k}",
                                       contents=["+ $origin/P", "+ $origin/Q"]),
                    rrb.TimeSeriesView(name=f"contact {k}: q*", origin=f"/contacts/{k}",
                                       contents=["+ $origin/q_star"]),
                    grid_columns=2,
                    name=f"Contact {k}",
                )
            )
        root = rrb.Tabs(*tabs, active_tab=0) if len(tabs) > 1 else overview
        return rrb.Blueprint(
            root,
            rrb.BlueprintPanel(expanded=False),
            rrb.SelectionPanel(expanded=False),
            rrb.TimePanel(expanded=True, timeline="sim_time", play_state="following"),
        )

    def _log_contact_styles(self, k: int, label: str) -> None:
        """Static series names and loop-strip style (re-logged when the label changes)."""
        suffix = f" ({label})" if label else ""
        rec = self._rec
        rec.log(f"contacts/{k}/P", rr.SeriesLines(names=f"P [N]{suffix}"), static=True)
        rec.log(f"contacts/{k}/Q", rr.SeriesLines(names=f"Q [N]{suffix}"), static=True)
        rec.log(f"contacts/{k}/q_star", rr.SeriesLines(names=f"q*{suffix}"), static=True)
        fu, lu = self._force_unit, self._len_unit
        styles = (
            ("normal_loop", f"P [{fu}] vs δn [{lu}]", (230, 120, 40, 255)),
            ("tangential_loop", f"Q [{fu}] vs δ [{lu}]", (60, 160, 230, 255)),
        )
        for loop_name, what, color in styles:
            rec.log(
                f"contacts/{k}/{loop_name}",
                rr.LineStrips2D.from_fields(radii=[_LINE_RADIUS_UI], colors=[color],
                                            labels=[f"contact {k}: {what}{suffix}"]),
                static=True,
            )
        self._contact_labels[k] = label

    # ----------------------------------------------------------- walls
    @_timed
    def log_walls(self, walls: Sequence[dict]) -> None:
        """Log static wall geometry (metres) under ``walls/<name>``.

        Meant to be called once; calling again with the same name replaces
        that wall (static data is overwritten).  Duplicate names within one
        call get ``_2``, ``_3`` ... suffixes.  All dicts are validated before
        anything is logged.
        """
        used: set[str] = set()
        built: list[tuple[str, list[tuple[str, Any]]]] = []
        for i, w in enumerate(walls):
            if not isinstance(w, Mapping):
                raise ValueError(f"wall #{i}: expected a dict, got {type(w).__name__}")
            kind = w.get("type")
            name = str(w.get("name") or f"{kind}_{i}")
            base = name
            j = 1
            while name in used:
                j += 1
                name = f"{base}_{j}"
            used.add(name)
            built.append((name, _wall_archetypes(w, f"wall {base!r}")))  # validates everything first
        for name, items in built:
            ent = _entity("walls", name)
            for sub, arch in items:
                self._rec.log(f"{ent}/{sub}" if sub else ent, arch, static=True)
            self._walls_logged.add(name)

    @_timed
    def log_wall_pose(self, name: str, rotation: np.ndarray, translation: np.ndarray) -> None:
        """Where wall ``name`` (logged by log_walls) is at the current time: its drawing's point X
        at ``rotation`` X + ``translation``."""
        self._rec.log(_entity("walls", name), rr.Transform3D(
            translation=np.asarray(translation, np.float32), mat3x3=np.asarray(rotation, np.float32)))

    # ----------------------------------------------------------- time
    @_timed
    def set_time(self, step: int, time_s: float) -> None:
        """Set timelines ``step`` (sequence) and ``sim_time`` (duration, s)."""
        step = int(step)
        time_s = float(time_s)
        self._rec.set_time("step", sequence=step)
        self._rec.set_time("sim_time", duration=time_s)
        self._step, self._time_s = step, time_s

    # ----------------------------------------------------------- particles
    @_timed
    def log_particles(
        self,
        positions: np.ndarray,
        radii: np.ndarray,
        *,
        speeds: np.ndarray | None = None,
        material_ids: np.ndarray | None = None,
        ids: np.ndarray | None = None,
        color_by: str = "speed",
    ) -> None:
        """Log one frame of particles as ``particles`` (Points3D).

        ``positions`` (N, 3) m; ``radii`` (N,) or scalar, m; ``speeds`` (N,)
        m/s or velocities (N, 3); ``material_ids`` (N,) ints; ``ids`` (N,)
        stable particle ids (logged as the ``particle_id`` component when they
        change).  ``color_by``: ``"speed"`` or ``"material"``.
        """
        pos = np.asarray(positions, dtype=np.float32)
        if pos.ndim != 2 or pos.shape[1] != 3:
            raise ValueError(f"positions must have shape (N, 3), got {pos.shape}")
        n = pos.shape[0]
        if color_by not in ("speed", "material"):
            raise ValueError(f"color_by must be 'speed' or 'material', got {color_by!r}")

        fields: dict[str, Any] = {"positions": pos}

        # radii: only when changed; monodisperse -> one splatted value
        r = np.asarray(radii, dtype=np.float32).reshape(-1)
        if r.size not in (1, n):
            raise ValueError(f"radii must be a scalar or have shape ({n},), got {np.shape(radii)}")
        if r.size > 1 and r.size and r[0] == r.min() == r.max():
            r = r[:1]
        cache = self._radii_cache
        if cache is None or cache.shape != r.shape or not np.array_equal(cache, r):
            fields["radii"] = r
            self._radii_cache = r.copy()

        # colours
        if color_by == "speed":
            if speeds is not None:
                s = np.asarray(speeds, dtype=np.float32)
                if s.ndim == 2 and s.shape == (n, 3):  # velocities -> |v| (column form is fastest)
                    x, y, z = s[:, 0], s[:, 1], s[:, 2]
                    s = np.sqrt(x * x + y * y + z * z)
                elif s.shape != (n,):
                    raise ValueError(f"speeds must have shape ({n},) or ({n}, 3), got {s.shape}")
                if n and not np.isfinite(s).all():
                    s = np.where(np.isfinite(s), s, 0.0).astype(np.float32)
                if self._fixed_speed_max is not None:
                    vmax = self._fixed_speed_max
                else:
                    if n:
                        self._speed_max = max(self._speed_max, float(s.max()))
                    vmax = self._speed_max
                scale = 255.0 / vmax if vmax > 0 else 0.0
                idx = np.clip(s * scale, 0.0, 255.0).astype(np.intp)
                fields["colors"] = np.take(SPEED_LUT, idx, axis=0)  # 15x faster than SPEED_LUT[idx]
                self._colors_key = None
            elif self._colors_key != ("default",):
                fields["colors"] = _DEFAULT_PARTICLE_COLOR
                self._colors_key = ("default",)
        else:
            if material_ids is None:
                key: tuple = ("material-none",)
                if self._colors_key != key:
                    fields["colors"] = MATERIAL_PALETTE[:1]
                    self._colors_key = key
            else:
                m = np.asarray(material_ids).reshape(-1)
                if m.shape != (n,):
                    raise ValueError(f"material_ids must have shape ({n},), got {np.shape(material_ids)}")
                m = m.astype(np.intp, copy=False)
                cached = self._colors_cache
                if (
                    self._colors_key != ("material",)
                    or cached is None
                    or cached.shape != m.shape
                    or not np.array_equal(cached, m)
                ):
                    fields["colors"] = np.take(MATERIAL_PALETTE, np.mod(m, len(MATERIAL_PALETTE)), axis=0)
                    self._colors_cache = m.copy()
                    self._colors_key = ("material",)

        self._rec.log("particles", rr.Points3D.from_fields(**fields))

        if ids is not None:
            a = np.asarray(ids).reshape(-1)
            if a.shape != (n,):
                raise ValueError(f"ids must have shape ({n},), got {np.shape(ids)}")
            if not np.issubdtype(a.dtype, np.integer):
                a = a.astype(np.int64)
            c = self._ids_cache
            if c is None or c.shape != a.shape or not np.array_equal(c, a):
                self._rec.log("particles", rr.AnyValues(particle_id=a))
                self._ids_cache = a.copy()
        self._frames += 1

    # ----------------------------------------------------------- scalars
    @_timed
    def log_scalars(self, values: Mapping[str, float]) -> None:
        """Log each value as ``series/<name>`` (rr.Scalars).

        Samples are buffered and written with ``send_columns`` in batches
        (at most ``_SCALAR_FLUSH_SECONDS`` of wall time or
        ``_SCALAR_FLUSH_SAMPLES`` samples behind, and always at close()):
        one ``rr.log(Scalars)`` costs ~100 µs, a buffered sample ~2 µs.
        """
        for name, v in values.items():
            self._scalar(_entity("series", name), v)
        self._maybe_flush_scalars()

    def _scalar(self, entity: str, v: Any) -> None:
        if self._step is None:  # no time set yet: log directly (log_tick / log_time only)
            self._rec.log(entity, rr.Scalars(np.asarray(v, dtype=np.float64).reshape(-1)))
            return
        buf = self._scalar_buf.get(entity)
        if buf is None:
            buf = self._scalar_buf[entity] = []
        buf.append((self._step, self._time_s, float(v)))  # one atomic append (signal safety)
        self._scalar_pending += 1

    def _maybe_flush_scalars(self) -> None:
        if (
            self._scalar_pending >= _SCALAR_FLUSH_SAMPLES
            or time.perf_counter() - self._scalar_flushed_at >= _SCALAR_FLUSH_SECONDS
        ):
            self._flush_scalars()

    def _flush_scalars(self) -> None:
        bufs, self._scalar_buf = self._scalar_buf, {}
        self._scalar_pending = 0
        self._scalar_flushed_at = time.perf_counter()
        for entity, rows in bufs.items():
            if not rows:
                continue
            a = np.array(rows, dtype=np.float64)
            self._rec.send_columns(
                entity,
                indexes=[
                    rr.TimeColumn("step", sequence=a[:, 0].astype(np.int64)),
                    rr.TimeColumn("sim_time", duration=a[:, 1]),
                ],
                columns=rr.Scalars.columns(scalars=a[:, 2]),
            )

    # ----------------------------------------------------------- contacts
    @_timed
    def log_contact(
        self,
        index: int,
        *,
        overlap: float,
        normal_force: float,
        tangential: float,
        tangential_force: float,
        q_star: float,
        label: str = "",
    ) -> None:
        """Log one sample of tracked contact ``index`` (SI units in, see module docstring)."""
        k = int(index)
        if not 0 <= k < self.tracked_contacts:
            raise ValueError(
                f"contact index {index!r} out of range: Recorder(tracked_contacts={self.tracked_contacts})"
            )
        if label != self._contact_labels.get(k, ""):
            self._log_contact_styles(k, label)
        self._scalar(f"contacts/{k}/P", normal_force)
        self._scalar(f"contacts/{k}/Q", tangential_force)
        self._scalar(f"contacts/{k}/q_star", q_star)
        pairs = (
            ("normal_loop", float(overlap), float(normal_force)),
            ("tangential_loop", float(tangential), float(tangential_force)),
        )
        for loop_name, x, y in pairs:
            loop = self._loops.get((k, loop_name))
            if loop is None:
                loop = self._loops[(k, loop_name)] = _Loop()
            loop.append(x * self._len_scale, y * self._force_scale)
            if loop.pending >= self.loop_every:
                self._log_loop(k, loop_name, loop)
        self._maybe_flush_scalars()

    def _log_loop(self, k: int, loop_name: str, loop: _Loop) -> None:
        # style (radii, colour, label) is static, see _log_contact_styles
        self._rec.log(f"contacts/{k}/{loop_name}", rr.LineStrips2D.from_fields(strips=[loop.points()]))
        loop.pending = 0

    # ----------------------------------------------------------- closing
    def close(self) -> dict:
        """Flush the loops and the stream, write the footer, return a summary.

        Idempotent; safe from signal handlers, ``finally:`` and ``atexit``.
        Returns ``{"path", "bytes", "log_seconds"}``.
        """
        if self._result is not None:
            return dict(self._result)
        if self._closing:  # re-entered (signal during close): report what is there
            return {"path": str(self.path), "bytes": _size(self.path), "log_seconds": self._log_seconds}
        self._closing = True
        t0 = time.perf_counter()
        error: BaseException | None = None
        try:
            for (k, loop_name), loop in list(self._loops.items()):
                if loop.n:
                    self._log_loop(k, loop_name, loop)  # ALWAYS flush the full loop
        except Exception as exc:  # keep going: the footer matters more
            error = exc
        try:
            self._flush_scalars()
        except Exception as exc:
            error = error or exc
        try:
            self._rec.flush(timeout_sec=60.0)
        except Exception as exc:
            error = error or exc
        try:
            self._rec.disconnect()  # closes the file sink -> writes the RRD footer
        except Exception as exc:
            error = error or exc
        self._copy.close()  # the footer is in the file, or the copy failed
        self._closed = True
        try:
            atexit.unregister(self._atexit_cb)
        except Exception:  # pragma: no cover
            pass
        self._log_seconds += time.perf_counter() - t0
        self._result = {"path": str(self.path), "bytes": _size(self.path), "log_seconds": self._log_seconds}
        if error is not None:
            raise RuntimeError(f"closing the recording {self.path} failed: {error}") from error
        self.check()
        return dict(self._result)

    @property
    def failure(self) -> OutputError | None:
        """The first failed write to the file (an OutputError), if any: what came before it is in
        the file, what is logged after it is dropped."""
        return self._copy.failure

    def check(self) -> None:
        """Raise the first failed write to the file (OutputError), if there was one."""
        self._copy.check()

    def flush(self) -> None:
        """Write everything logged so far into the file (no footer: that comes at close())."""
        self._flush_scalars()
        self._rec.flush(timeout_sec=60.0)
        self._copy.drain()

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def frames(self) -> int:
        """Number of particle frames logged."""
        return self._frames

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            if getattr(self, "_rec", None) is not None and not self._closed and not self._closing:
                self.close()
        except Exception:
            pass


def _size(path: Path) -> int:
    try:
        return os.path.getsize(path)
    except OSError:
        return 0


# --------------------------------------------------------------------------
# walls (their drawing: each wall type's, epdem.kernels.walls)
# --------------------------------------------------------------------------


def _color(w: Mapping, default: tuple, what: str) -> tuple:
    c = w.get("color")
    if c is None:
        return default
    a = np.asarray(c).reshape(-1)
    if a.size not in (3, 4):
        raise ValueError(f"{what}: 'color' must be [r, g, b] or [r, g, b, a]")
    if np.issubdtype(a.dtype, np.floating) and a.max() <= 1.0:
        a = np.round(a * 255)
    a = np.clip(a, 0, 255).astype(int).tolist()
    if len(a) == 3:
        a.append(default[3])
    return tuple(a)


def _mesh_archetype(mesh: WallMesh, fill: tuple) -> rr.Mesh3D:
    return rr.Mesh3D(
        vertex_positions=mesh.vertices.astype(np.float32),
        triangle_indices=mesh.triangles.astype(np.uint32),
        vertex_normals=mesh.vertex_normals().astype(np.float32),
        albedo_factor=fill,
        face_rendering="DoubleSided",
    )


def _lines(strips: list[np.ndarray], color: tuple) -> rr.LineStrips3D:
    return rr.LineStrips3D([s.astype(np.float32) for s in strips], radii=_LINE_RADIUS_UI, colors=[color])


def _wall_archetypes(w: Mapping, what: str) -> list[tuple[str, Any]]:
    """[(sub-entity or '', archetype)] for one wall dict; raises ValueError."""
    fill = _color(w, _WALL_FILL, f"{what} (type {w.get('type')!r})")
    line = (fill[0], fill[1], fill[2], 255) if "color" in w else _WALL_LINE
    return [(sub, _mesh_archetype(piece, fill) if isinstance(piece, WallMesh) else _lines(piece.strips, line))
            for sub, piece in wall_geometry(w, what)]


# --------------------------------------------------------------------------
# signals
# --------------------------------------------------------------------------


def close_on_signals(recorder: Recorder, signals: Sequence[int] = (signal.SIGTERM,)) -> None:
    """Make the given signals close ``recorder`` (footer written) before exiting.

    The handler calls ``recorder.close()``, then chains to the previously
    installed Python handler if there was one, ignores the signal if it was
    ignored, and otherwise raises ``SystemExit(128 + signum)`` so ``finally:``
    blocks and ``atexit`` hooks still run.  Must be called from the main thread.
    """
    for signum in signals:
        previous = signal.getsignal(signum)

        def handler(num, frame, _previous=previous):
            try:
                recorder.close()
            except Exception:
                pass
            if callable(_previous):
                _previous(num, frame)
            elif _previous == signal.SIG_IGN:
                return
            else:
                raise SystemExit(128 + num)

        signal.signal(signum, handler)


# --------------------------------------------------------------------------
# verification
# --------------------------------------------------------------------------


def rerun_cli() -> str:
    """Path of the ``rerun`` CLI binary shipped with rerun-sdk."""
    env = os.environ.get("RERUN_CLI_PATH")
    if env:
        return env
    try:
        import rerun_cli as _cli

        exe = Path(_cli.__file__).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
        if exe.exists():
            return str(exe)
    except Exception:
        pass
    found = shutil.which("rerun")
    if found:
        return found
    raise RuntimeError("the `rerun` CLI was not found (it ships with rerun-sdk)")


_CHUNK_LINE = re.compile(r"^Chunk\(.*?\) with \d+ rows .*? - (/.*?) - data columns:")
_BLUEPRINT_ROOTS = ("/viewport", "/view/", "/container/", "/time_panel", "/blueprint_panel", "/selection_panel",
                    "/top_panel")


def verify_rrd(path: str | os.PathLike, *, check_footers: bool = True, timeout: float = 120.0) -> list[str]:
    """Verify ``path`` with ``rerun rrd verify``; return its recording's entity paths.

    Entity paths are returned sorted, with a leading ``/`` and rerun's escaping
    (e.g. ``/series/kinetic\\ energy``); internal entities (``/__properties``)
    and blueprint entities are left out.  Raises RuntimeError if the file is
    missing or verification fails.  ``check_footers=False`` accepts a file
    whose footer was never written (a killed process).
    """
    p = Path(path)
    if not p.is_file():
        raise RuntimeError(f"rerun rrd verify: no such file {p}")
    cli = rerun_cli()
    flag = f"--check-footers={'true' if check_footers else 'false'}"
    try:
        res = subprocess.run([cli, "rrd", "verify", flag, str(p)], capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise RuntimeError(f"rerun rrd verify {p}: {exc}") from exc
    if res.returncode != 0:
        tail = (res.stderr or res.stdout).strip().splitlines()[-5:]
        raise RuntimeError(f"rerun rrd verify {p} failed (exit {res.returncode}): " + " | ".join(tail))

    entities: set[str] | None = None
    try:
        from rerun.chunk import RrdReader

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            reader = RrdReader(str(p))
            entities = set()
            for store in reader.recordings():
                entities.update(c.entity_path for c in reader.stream(store=store))
    except ImportError:
        entities = None
    except Exception as exc:
        raise RuntimeError(f"reading {p} failed: {exc}") from exc
    if entities is None:  # fallback: parse `rerun rrd print`
        res = subprocess.run([cli, "rrd", "print", str(p)], capture_output=True, text=True, timeout=timeout)
        if res.returncode != 0:
            raise RuntimeError(f"rerun rrd print {p} failed (exit {res.returncode}): {res.stderr.strip()[-500:]}")
        entities = set()
        for line in res.stdout.splitlines():
            m = _CHUNK_LINE.match(line)
            if m and not m.group(1).startswith(_BLUEPRINT_ROOTS):
                entities.add(m.group(1))
    return sorted(e for e in entities if not e.startswith("/__"))
