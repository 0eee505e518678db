"""Contact models: the composition of a normal law, a tangential law, damping and rolling
resistance, each a registered law of epdem.kernels.laws.

A :class:`ContactModel` is built once per run from a :class:`ModelConfig`. It owns
the Taichi struct types and one ``@ti.func`` :meth:`ContactModel.evaluate` that the
single-contact driver, the DEM pair kernel and the wall kernel all call. The laws are
composed at compile time (each law's parts are Python closures inlined by Taichi, its
options ``ti.static`` branches), so a scene compiles only the laws it uses, and the state
record holds only the fields those laws need (no friction → no tangential state, no
plasticity → no plastic branch).

Order of evaluation (as Algorithm 3.1 needs it): normal law first (P_{n+1}, branch,
contact radius), then the damping of P, then the tangential law (K_T0 from the normal
state; the Coulomb cap of the springs on the damped P).
"""

from dataclasses import dataclass
from types import SimpleNamespace

import taichi as ti

from .laws import registry
from .model_names import DEFAULT_NORMAL_UNLOADING, DEFAULT_TANGENTIAL_HISTORY
from .pair_table import params_struct
from .runtime import real


@dataclass(frozen=True)
class ModelConfig:
    """Compile-time description of a contact model: the registered law of each kind
    (epdem.kernels.laws) and their compile-time options."""

    name: str
    normal: str          # a normal law: "vqz" (elasto-plastic) | "hertz" | "walton-braun" | "linear"
    tangential: str      # a tangential law: "vqz" | "walton-braun" | "spring" | "mindlin" | "none"
    damping: str         # a damping law: "none" | "viscous" (fraction of critical) | "liggghts"
    rolling: str = "none"  # a rolling law: "none" | "constant" | "spring" (epdem.kernels.rolling_laws)
    masing_memory: bool = True  # Algorithm 3.1's turning-point memory (tangential_laws)
    normal_unloading: str = ""  # the VQZ NFD's unloading law (its variants); "" otherwise
    tangential_history: str = ""  # how the VQZ TFD carries its history (its variants); "" otherwise
    keep_rotated_length: bool = True  # stored tangential vectors keep their length as the plane turns

    @staticmethod
    def for_model(name: str, friction: bool = True, viscous_damping: bool = False,
                  rolling: str = "none", masing_memory: bool = True,
                  normal_unloading: str = DEFAULT_NORMAL_UNLOADING,
                  tangential_history: str = DEFAULT_TANGENTIAL_HISTORY) -> "ModelConfig":
        """The configuration of a named model (a preset of epdem.kernels.laws). ``friction=False``
        compiles out the tangential law; ``viscous_damping`` adds the preset's optional damping
        (normal damping of the elastic and elasto-plastic models; linear always has it, from its
        restitution); ``rolling`` compiles in a rolling-resistance law (off by default);
        ``tangential_history`` picks how the VQZ TFD carries its history (ignored by the other
        models; docs/contact-models.md "Tangential history"); with ``algorithm-3.1``,
        ``masing_memory=False`` compiles out its memory of the turning point before Q*, which
        closes partial loops (docs/contact-models.md, item 10);
        ``normal_unloading`` picks the unloading law of the elasto-plastic NFD (ignored by the
        other models; docs/contact-models.md "NFD unloading")."""
        for key, value, kind in (("normal_unloading", normal_unloading, "normal"),
                                 ("tangential_history", tangential_history, "tangential")):
            choices = registry.law(kind, "vqz").variants
            if value not in choices:
                raise ValueError(f"unknown {key} {value!r}; choose {', '.join(choices)}")
        if rolling not in registry.LAWS["rolling"]:
            raise ValueError(f"unknown rolling law {rolling!r}; choose {', '.join(registry.LAWS['rolling'])}")
        preset = registry.preset(name)
        damping = preset.optional_damping if viscous_damping and preset.optional_damping else preset.damping
        tangential = preset.tangential if friction else "none"
        algorithm = tangential == "vqz" and tangential_history == "algorithm-3.1"
        return ModelConfig(name, preset.normal, tangential, damping, rolling, masing_memory and algorithm,
                           normal_unloading if registry.law("normal", preset.normal).variants else "",
                           tangential_history if registry.law("tangential", tangential).variants else "",
                           preset.keep_rotated_length)

    @property
    def line_rule(self) -> bool:
        """Tangential laws with a scalar history applied along a line (3-D rule)."""
        return registry.law("tangential", self.tangential).line_rule


def _part(base=None, **members):
    """A built law: its state fields and @ti.func parts (base: a law whose parts it extends)."""
    return SimpleNamespace(**{**(vars(base) if base is not None else {}), **members})


def make_rotate_into_plane(keep_length: bool):
    """rotate_into_plane(v, n): a stored tangential vector projected onto the plane ⟂ n."""

    @ti.func
    def rotate_into_plane(v, n):
        """Project a stored tangential vector onto the plane ⟂ n; our laws keep its
        length (a rigid rotation of the pair changes no force), LIGGGHTS does not. The
        length factor |v|/|w| = (1 − s)^(-1/2), s = (v·n)²/|v|², is its series to s³ while
        s < 1e-5 (a step turns the normal by far less): the first omitted term is below
        3e-21, and no square root or division is needed but s itself."""
        vn = v.dot(n)
        w = v - vn * n
        if ti.static(keep_length):
            v2 = v.norm_sqr()
            vn2 = vn * vn
            if vn2 < 1e-5 * v2:
                s = vn2 / v2
                w *= 1.0 + s * (0.5 + s * (0.375 + s * 0.3125))
            else:
                lw2 = w.norm_sqr()
                if lw2 > 0.0:
                    w *= ti.sqrt(v2 / lw2)
        return w

    return rotate_into_plane


class ContactModel:
    """Struct types and the contact-evaluation function for one ModelConfig."""

    def __init__(self, cfg: ModelConfig, precision: str = "f64", ledger: bool = False):
        self.cfg = cfg
        self.ledger = ledger
        f = real()
        vec3 = ti.types.vector(3, f)
        self.vec3 = vec3
        self.rtol = 1e-13 if precision == "f64" else 2e-6
        ctx = SimpleNamespace(cfg=cfg, f=f, vec3=vec3, rtol=self.rtol, ledger=ledger, part=_part,
                              rotate_into_plane=make_rotate_into_plane(cfg.keep_rotated_length))
        # built in the order they depend on each other: damping, K_T0 and rolling use the normal
        # law, the springs the damping
        for kind in ("normal", "damping", "tangential", "rolling"):
            setattr(ctx, kind, registry.law(kind, getattr(cfg, kind)).build(ctx))
        self.laws = ctx
        # per-contact parameters (evaluated from the material-pair constants and R*, m*)
        self.param_sources = registry.param_sources()
        self.Params = params_struct(self.param_sources)
        fields = {"p": f}
        for kind in ("normal", "tangential", "rolling"):
            fields.update(getattr(ctx, kind).state)
        if ledger:  # what the energy ledger needs to integrate the work of this contact
            if cfg.rolling != "none":
                fields.update(m_roll_prev=vec3)  # the total rolling torque of the last step
            fields.update(delta_prev=f, p_total_prev=f)
            if cfg.tangential != "none":
                fields.update(q_prev=vec3)
        self.State = ti.types.struct(**fields)
        self.state_fields = tuple(fields)
        self.Out = ti.types.struct(p=f, ft=vec3, p_contact=f, branch_n=ti.i32, branch_t=ti.i32)
        self._build()

    # ------------------------------------------------------------------ funcs
    def _build(self):
        cfg = self.cfg
        ledger = self.ledger
        vec3 = self.vec3
        Out = self.Out
        normal, tangential, damping, rolling = (self.laws.normal, self.laws.tangential, self.laws.damping,
                                                self.laws.rolling)
        has_rolling = cfg.rolling != "none"

        @ti.func
        def fresh_state(st: ti.template(), prm):
            """State of a contact that has just begun (zero history)."""
            st.p = 0.0
            normal.fresh(st, prm)
            tangential.fresh(st, prm)
            if ti.static(has_rolling):
                rolling.fresh(st)
                if ti.static(ledger):
                    st.m_roll_prev = vec3(0.0)
            if ti.static(ledger):
                st.delta_prev = 0.0
                st.p_total_prev = 0.0
                if ti.static(cfg.tangential != "none"):
                    st.q_prev = vec3(0.0)

        @ti.func
        def normal_force(st: ti.template(), prm, delta):
            """(P, branch, a^e): a^e the Hertz contact radius at P for the Hertz-type laws (0 else)."""
            return normal.force(st, prm, delta)

        @ti.func
        def evaluate(st: ti.template(), prm, delta, delta_rate, n, dxi, vt):
            """One step of the contact law for a contact with overlap ``delta`` > 0.

            delta_rate: dδ/dt (approach > 0); n: unit normal from j to i; dxi: the
            tangential displacement increment of i relative to j (in the plane ⟂ n);
            vt: the tangential relative velocity (for damping). Returns Out with p
            (normal force on i along n, damping included), ft (the tangential force Q;
            the force on i is −Q), p_contact (without damping) and the branch codes.
            The state record ``st`` is updated in place.
            """
            p, branch_n, a_e = normal.force(st, prm, delta)  # a_e: shared by the damping and K_T0
            p_total, aux = damping.normal(prm, p, a_e, delta_rate)
            ft, branch_t = tangential.force(st, prm, p, p_total, a_e, branch_n, n, dxi, vt, aux)
            st.p = p
            return Out(p=p_total, ft=ft, p_contact=p, branch_n=branch_n, branch_t=branch_t)

        @ti.func
        def stored_energy(st, prm, delta):
            """Elastic energy a contact would return on unloading: the normal law's (∫ of its
            current unloading curve) and the tangential law's, plus the rolling spring's
            (counted with the tangential part)."""
            e_n = normal.energy(st, prm, delta)
            e_t = tangential.energy(st, prm, delta)
            if ti.static(rolling.stores_energy):
                e_t = rolling.add_energy(st, prm, delta, e_t)
            return e_n, e_t

        self.rolling = rolling.torque
        self.stored_energy = stored_energy
        self.fresh_state = fresh_state
        self.normal_force = normal_force
        self.evaluate = evaluate
