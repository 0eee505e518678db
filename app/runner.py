"""`epdem run`: load the scene, run it (app/run.py), write the summary, print what happened and
exit with the run's status.

The names other code uses from the run's modules (the planner, the simulation, the loop, the
reports) are importable from here too: ``from epdem.runner import Simulation, run_scene``.
"""
from __future__ import annotations

import json
import signal

from .build import (BUDGET_FLOOR_FRACTION, BUDGET_STEPS, SKIN_FRACTION, expected_speed,  # noqa: F401
                    hertz_contact_time, neighbour_list, plan_time_step, scene_materials, slot_capacities,
                    spatial_order)
from .errors import OutputError, UserError
from .output_file import write_whole
from .reports import energy_summary, steady_rate  # noqa: F401
from .run import CHECK_EVERY, run_scene  # noqa: F401
from .simulation import Simulation, pour_due  # noqa: F401


def write_summary(path, summary: dict) -> OutputError | None:
    """The summary JSON, written whole; returns the failure (the run's own error comes first)."""
    text = json.dumps(summary, indent=2, default=float).encode()
    try:
        write_whole(path, lambda fh: fh.write(text))
    except OutputError as exc:
        return exc
    return None


def failure_line(summary, summary_failure=None) -> str:
    """The one line a failed run ends with: what failed, where it stopped, and what is on disk."""
    error = summary.get("error") or str(summary_failure)
    notes = [summary["stopped"]] if "stopped" in summary else []
    if "recording" in summary:
        notes.append("recording kept" if summary["recording"]["complete"] else "recording incomplete")
    if "state_note" in summary:
        notes.append(summary["state_note"])
    if summary_failure is not None and "error" in summary:
        notes.append(f"summary not written ({summary_failure.reason})")
    return error + (f" ({'; '.join(notes)})" if notes else "")


def run_command(scene_path, overrides, options) -> int:
    """`epdem run SCENE`: the exit status (0, 130 / 143 interrupted); a failed run raises its one line."""
    from .scene import load_scene
    scene = load_scene(scene_path, overrides)
    summary = run_scene(scene, options)
    summary_failure = write_summary(options.summary, summary) if options.summary else None  # checked writable
    print(f"{summary['status']}: {summary['steps']} steps, t = {summary['simulated_time']:.4g} s, "
          f"{summary['n_particles']} particles, {summary['particle_steps_per_second']:.3g} particle-steps/s, "
          f"wall {summary['wall_time_s']:.1f} s")
    if "recording" in summary:
        r = summary["recording"]
        print(f"recording: {r['path']} ({r['bytes'] / 1e6:.1f} MB, logging {100 * r['logging_share']:.0f} % of the run)")
    if "discharge" in summary:
        d = summary["discharge"]
        bev = d["beverloo"]
        print(f"discharged {d['discharged_mass_kg'] * 1e3:.1f} g, steady rate {d['steady_rate_kg_s'] * 1e3:.2f} g/s"
              + (f" (Beverloo {bev['rate_kg_s'] * 1e3:.2f} g/s)" if bev else ""))
    if "pour" in summary:
        print(f"poured {summary['inserted_particles']} of {sum(p['count'] for p in summary['pour'])} particles")
    if "chute" in summary:
        c = summary["chute"]
        print(f"chute: flow depth {c['flow_depth'] * 1e3:.1f} mm, depth-averaged velocity "
              f"{c['depth_averaged_velocity']:.3f} m/s ({c['particles_in_window']} particles in the middle third)")
    if "state" in summary:
        print(f"state: {summary['state']}")
    if summary["status"] == "failed" or summary_failure is not None:
        raise UserError(failure_line(summary, summary_failure))
    if summary["status"] == "interrupted":
        return 128 + signal.SIGTERM if summary.get("signal") == "SIGTERM" else 130
    return 0
