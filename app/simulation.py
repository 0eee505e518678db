"""A built scene that steps: the engine, its walls and stages' bookkeeping, the checks after
each chunk of steps (slots, blow-up), pouring, and the resumable state."""
from __future__ import annotations

import json
import math
import zipfile

import numpy as np

from . import build, generators
from .build import NEIGHBOUR_PER_CONTACT_SLOT
from .errors import BlowUpError, UserError
from .output_file import write_whole

STATE_FORMAT = 4          # 2: the state carries the engine's arrays (resumable); 3: + inflow ledger term, pour cursor;
                          # 4: the line rule's Q_⊥ as its component along n × t̂ (was a vector)
ENERGY_BLOWUP_FACTOR = 100.0  # kinetic energy above 100× the energy available = blown up


class Simulation:
    """A built scene: engine, walls, stages and bookkeeping."""

    def __init__(self, scene, *, arch="cpu", precision=None, threads=None, dt=None, ledger=True, log=print,
                 branch_census=False, serial=None):
        self.scene = scene
        self.log = log
        self.precision = precision = precision or scene.precision
        build.init_runtime(arch, precision, threads)
        self.materials = mats = build.scene_materials(scene)
        self.plan = build.plan_time_step(scene, mats, dt)
        build.log_domain(scene, log)
        for note in self.plan.notes:
            log(note)
        self.model = build.contact_model(scene, mats, precision, ledger)
        cal = build.Calibrations(scene, mats, log)
        pair_c, wall_c = build.pair_table(scene, mats, cal), build.wall_table(scene, mats, cal)
        self.wall_index = {w.name: wi for wi, w in enumerate(scene.walls)}
        self.wall_dicts = [build.wall_dict(w) for w in scene.walls]
        lay = build.layout(scene)
        self.order, self.rank = lay.order, lay.rank
        self.engine = self._engine(lay, pair_c, wall_c, branch_census, serial)
        self._load(lay)
        self.n_mobile = int(np.sum(~scene.particles.frozen))
        self.energy_ref = self._energy_available(scene, [mats[nm].density for nm in scene.material_names])
        self.steps = 0
        self.particle_steps = 0  # Σ mobile particles × steps (the count changes with pouring and outflow)
        self.time = 0.0
        self.history = {"time": [], "discharged_mass": [], "kinetic": [], "contacts": []}
        self.max_overlap_ratio = 0.0
        self.max_contacts = 0
        self.stage_log = []

    def _tracked_pairs(self, lay) -> list:
        rec = self.scene.record
        if rec.track_contacts != "pairs":
            return []
        return [build.tracked_code(lay, self.wall_index, i, j) for i, j in rec.track_pairs]

    def _engine(self, lay, pair_c, wall_c, branch_census, serial):
        from epdem.kernels.dem import DEMEngine
        scene, rec = self.scene, self.scene.record
        self._tracked = self._tracked_pairs(lay)
        n_tracked = len(self._tracked) if rec.track_contacts == "pairs" else (
            int(rec.first_yielding or 0) if rec.track_contacts == "first_yielding" else 0)
        return DEMEngine(self.model, n=len(scene.particles.radius), contact_slots=lay.contact_slots,
                         neighbour_slots=lay.neighbour_slots, pair_constants=pair_c,
                         n_materials=len(scene.material_names), wall_specs=self.wall_dicts, wall_pair_index=wall_c,
                         domain_min=scene.domain_min, domain_max=scene.domain_max, periodic=scene.periodic,
                         gravity=scene.gravity, dt=self.plan.dt, r_max=lay.r_max, **lay.neighbours,
                         tracked=n_tracked, track_first_yielding=rec.track_contacts == "first_yielding",
                         branch_census=branch_census, serial=serial)

    def _load(self, lay) -> None:
        """The scene's particles into the engine, in its storage order; pour ids as engine indices."""
        parts, o = self.scene.particles, lay.order
        densities = [self.materials[nm].density for nm in self.scene.material_names]
        self.engine.load(parts.position[o], parts.velocity[o], parts.angular_velocity[o], parts.radius[o], densities,
                         parts.material_index[o], parts.frozen[o], waiting=parts.poured[o] >= 0)
        self.pour_slots = [self.rank[spec.ids] for spec in self.scene.pours]
        if self._tracked:
            self.engine.set_tracked(self._tracked)
        self.initial = self.engine.observe()

    def _energy_available(self, scene, densities) -> float:
        """An upper bound on the kinetic energy a stable run can reach (J): the initial kinetic energy,
        the largest gravity drop across the domain, and impacts at the planned speed plus twice the
        fastest wall speed. The contact laws are passive, so more than ENERGY_BLOWUP_FACTOR × this
        means the integration blew up."""
        parts = scene.particles
        mobile = ~parts.frozen
        rho = np.asarray(densities)[parts.material_index]
        mass = (rho * 4.0 / 3.0 * math.pi * parts.radius**3)[mobile]
        total = float(np.sum(mass))
        ke0 = float(np.sum(0.5 * mass * np.sum(parts.velocity[mobile] ** 2, axis=1)))
        drop = float(np.linalg.norm(scene.gravity)) * float(np.linalg.norm(scene.domain_max - scene.domain_min))
        v_wall = max([float(np.linalg.norm(w.velocity)) for w in scene.walls if w.velocity is not None] + [0.0])
        v = self.plan.speed + 2.0 * v_wall
        return max(ke0 + total * drop, 0.5 * total * v * v, 1e-300)

    # ------------------------------------------------------------------ run
    def observe(self) -> dict:
        obs = self.engine.observe()
        obs["time"] = self.time
        obs["discharged_mass"] = float(self.engine.removed_mass[None])
        obs["removed"] = int(self.engine.removed_count[None])
        return obs

    def advance(self, n_steps: int) -> dict:
        self.engine.step(n_steps)
        self.steps += n_steps
        self.time = float(self.engine.time[None])
        code, who = self.engine.check_errors()
        if code == 1:
            k = int(self.engine.k_slots[who])
            raise UserError(f"particle {int(self.order[who])} (radius {float(self.engine.r[who]):.4g} m) needs more than its {k} "
                            f"contact slots (set contact_slots in the scene above the automatic value, "
                            f"e.g. --set contact_slots={2 * int(self.engine.k_slots.max())})")
        if code == 2:
            k = int(self.engine.m_slots[who])
            raise UserError(f"particle {int(self.order[who])} (radius {float(self.engine.r[who]):.4g} m) has more than {k} "
                            f"neighbour candidates (raise contact_slots, e.g. --set contact_slots="
                            f"{2 * int(self.engine.k_slots.max())}: the neighbour capacity is "
                            f"{NEIGHBOUR_PER_CONTACT_SLOT} × contact_slots)")
        if code == 3:
            from epdem.kernels.engine.mesh_contacts import MESH_CONTACTS
            raise UserError(f"particle {int(self.order[who])} (radius {float(self.engine.r[who]):.4g} m) touches a mesh "
                            f"wall at more than {MESH_CONTACTS} places at once (a mesh folded tighter than the "
                            "particle: coarsen the mesh there or use larger particles)")
        obs = self.observe()
        ke = obs["kinetic_translational"] + obs["kinetic_rotational"]
        # with what the removed particles carried out: a blow-up can throw them all out of the domain
        carried = float(self.engine.removed_kinetic[None])
        if not math.isfinite(ke + carried) or ke + carried > ENERGY_BLOWUP_FACTOR * self.energy_ref:
            what = "non-finite energy" if not math.isfinite(ke + carried) else (
                f"kinetic energy {ke + carried:.3g} J ({carried:.3g} J of it carried out of the domain), more than "
                f"{ENERGY_BLOWUP_FACTOR:g}× the {self.energy_ref:.3g} J available from the initial motion, "
                f"gravity and walls")
            raise BlowUpError(f"the simulation blew up ({what}) before step {self.steps} "
                            f"at t = {self.time:.6g} s: dt = {self.plan.dt:.3e} s is probably too large "
                            f"(try --dt {self.plan.dt / 4:.3e} or remove the explicit dt)")
        self.particle_steps += obs["mobile"] * n_steps
        self.max_overlap_ratio = max(self.max_overlap_ratio, obs["max_overlap_ratio"])
        self.max_contacts = max(self.max_contacts, obs["max_contacts_per_particle"])
        for k in ("time", "discharged_mass", "contacts"):
            self.history[k].append(obs[k])
        self.history["kinetic"].append(ke)
        return obs

    def pour(self, inserted: list) -> None:
        """Insert the poured particles that are due by now and fit into their inlet clear of
        every particle near it (a host copy of the positions); what does not fit waits for the
        next call. ``inserted``: per pour, how many have entered so far (updated in place).
        The placement is seeded by (generator seed, pour, step), so a resumed run repeats it."""
        from epdem.kernels.dem import KIND_WAITING
        for p, spec in enumerate(self.scene.pours):
            want = pour_due(spec, self.time) - inserted[p]
            if want <= 0:
                continue
            kind = self.engine.kind.to_numpy()
            slots = self.pour_slots[p]
            waiting = slots[kind[slots] == KIND_WAITING][:want]
            x, r = self.engine.x.to_numpy(), self.engine.r.to_numpy()
            present = (kind == 1) | (kind == 2)
            rng = np.random.default_rng([spec.seed, p, self.steps])
            sel, pos = generators.place_some(spec.kind, spec.region, r[waiting], rng, avoid=(x[present], r[present]))
            if sel.size:
                self.engine.insert(waiting[sel], pos, np.broadcast_to(np.asarray(spec.velocity, float), pos.shape))
            inserted[p] += int(sel.size)

    def _in_domain(self) -> tuple[np.ndarray, np.ndarray]:
        """The engine indices of the particles in the domain, in scene order, and every kind."""
        kind = self.engine.kind.to_numpy()
        keep = np.nonzero((kind == 1) | (kind == 2))[0]
        return keep[np.argsort(self.order[keep])], kind

    def particle_arrays(self):
        """The particles in the domain, in scene order, with their scene ids."""
        keep, kind = self._in_domain()
        return dict(id=self.order[keep].astype(np.int64), position=self.engine.x.to_numpy()[keep],
                    velocity=self.engine.v.to_numpy()[keep], angular_velocity=self.engine.w.to_numpy()[keep],
                    radius=self.engine.r.to_numpy()[keep], material=self.engine.mat.to_numpy()[keep],
                    frozen=kind[keep] == 2)

    def particle_loads(self):
        """In the order of particle_arrays(): the contact force on each particle from the last force
        evaluation, at its present position (N; gravity not included), and its number of touching
        contacts (pairs, counted at both particles, and walls that are on). Host-side: reads the
        contact table."""
        keep, _kind = self._in_domain()
        engine = self.engine
        owner, partner, _state, _rows = engine.contacts()
        count = np.bincount(owner, minlength=engine.n) + np.bincount(partner, minlength=engine.n)
        count += engine.wall_contact_counts()
        return dict(force=engine.f.to_numpy()[keep], contacts=count[keep].astype(np.int32))

    def save_state(self, path, cursor=None):
        """Write the state NPZ (docs/outputs.md): the particles still in the domain, and everything
        a resume needs — the engine's arrays (prefixed ``engine.``: contact table keyed by particle
        id, wall and gate state, ledger) and, in ``run_json``, this run's bookkeeping and the
        position in the stage list (``cursor``). Written to a temporary file and renamed, so a
        crash or a failed write (OutputError) during a checkpoint leaves the previous one intact."""
        meta = dict(scene=self.scene.name, contact_model=self.scene.contact_model, n=self.engine.n,
                    order_digest=_digest(self.order),
                    precision=self.precision, ledger=self.engine.ledger, steps=self.steps, time=self.time,
                    history=self.history, max_overlap_ratio=self.max_overlap_ratio, max_contacts=self.max_contacts,
                    stage_log=self.stage_log, initial={k: float(v) for k, v in self.initial.items()},
                    cursor=cursor or {})
        engine = {f"engine.{k}": v for k, v in self.engine.export_state().items()}
        arrays = self.particle_arrays()
        write_whole(path, lambda fh: np.savez(fh, format_version=STATE_FORMAT, time=self.time, step=self.steps,
                                              run_json=json.dumps(meta, default=float), **arrays, **engine))

    def resume(self, path) -> dict:
        """Continue from a state written by save_state() for this scene; returns the stage cursor."""
        try:
            data = np.load(path, allow_pickle=False)
            meta = json.loads(str(data["run_json"]))
            version = int(data["format_version"])
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
            raise UserError(f"--resume {path}: not a readable epdem state ({exc}); give a file written by "
                            f"--state or --checkpoint-every") from None
        if version != STATE_FORMAT:
            raise UserError(f"--resume {path}: state format {version}, this epdem reads {STATE_FORMAT} "
                            f"(rerun the scene from the start)")
        mine = dict(scene=self.scene.name, contact_model=self.scene.contact_model, n=self.engine.n,
                    order_digest=_digest(self.order),
                    precision=self.precision, ledger=self.engine.ledger)
        for key, val in mine.items():
            if meta.get(key) != val:
                raise UserError(f"--resume {path}: the state has {key} = {meta.get(key)!r}, this run {val!r} "
                                f"(resume with the scene and options that wrote it)")
        try:
            self.engine.import_state({k[len("engine."):]: data[k] for k in data.files if k.startswith("engine.")})
        except ValueError as exc:
            raise UserError(f"--resume {path}: {exc}") from None
        self.steps, self.time = int(meta["steps"]), float(meta["time"])
        self.history = {k: list(v) for k, v in meta["history"].items()}
        self.max_overlap_ratio, self.max_contacts = meta["max_overlap_ratio"], meta["max_contacts"]
        self.stage_log = meta["stage_log"]
        self.initial = meta["initial"]
        return meta["cursor"]


def pour_due(spec, t: float) -> int:
    """How many particles of a pour are due by time t: particle k enters at start + k / rate."""
    if t < spec.start - 1e-12:
        return 0
    return min(len(spec.ids), int(math.floor((t - spec.start) * spec.rate + 1e-9)) + 1)


def _digest(order) -> str:
    """A short fingerprint of the engine's particle order (a state is only valid for the same one)."""
    import hashlib
    return hashlib.sha1(np.ascontiguousarray(order, np.int64).tobytes()).hexdigest()[:16]
