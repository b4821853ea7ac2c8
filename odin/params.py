"""Parameters as frozen dataclasses, their validation, and the presets.

Units: SI throughout. Masses in kg, inertias in kg m^2, linear damping d_l in kg/s, yaw damping
d_r in kg m^2/s, forces in N, moments in N m, angles in rad, times in s.

Field names are the element names of the generated functions' inputs (generated/manifest.json),
so the mapping to the vectors the compiled code takes is by name, never by position.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import errors


class ParameterError(errors.InputError):
    """A parameter violates a condition of the design; the message names it and the numbers."""


class LoadOutsideBoundsWarning(UserWarning):
    """A true load lies outside the bounds (8) the observers assume: a robustness experiment."""


class UnusedSettingWarning(UserWarning):
    """A setting that cannot act in this run (an [environment] with the reduced model): kept,
    but said. (A reference step after solver.t_final is not one: a run shorter than its
    scenario's schedule is a usual quick look.)"""


class _Group:
    """A parameter group: its __post_init__ makes every field plain as Scenario.replace does
    (_plain: a NumPy or other real number a Python float, or an int where the field is a
    whole number; a list or an array a tuple), so that a group built directly holds what
    validate checks (Gains(k21=np.int64(600)) and Initial(eta0=[1, 2, 3]) included)."""
    __slots__ = ()

    def __post_init__(self):
        for name, like in _likes(type(self)):
            v = getattr(self, name)
            if type(v) is type(like) and type(v) is not tuple:   # already plain
                continue
            plain = _plain(v, like)
            if plain is not v:
                object.__setattr__(self, name, plain)


@dataclass(frozen=True)
class Vehicle(_Group):
    """ODIN vehicle, Section 2.1 and Section 6."""
    m_RB: float = 125.0   #: rigid-body mass, kg
    m_A: float = 62.5     #: added mass, kg
    J_RB: float = 8.0     #: rigid-body yaw inertia, kg m^2
    J_A: float = 4.0      #: added yaw inertia, kg m^2
    d_l: float = 468.0    #: surge and sway damping, kg/s (Section 6 prints m/s^2)
    d_r: float = 30.0     #: yaw damping, kg m^2/s

    @property
    def m(self):
        """m = m_RB + m_A, kg."""
        return self.m_RB + self.m_A

    @property
    def J(self):
        """J = J_RB + J_A, kg m^2."""
        return self.J_RB + self.J_A


@dataclass(frozen=True)
class Bounds(_Group):
    """Bounds (8) on the earth-fixed loads: tau_Eu, tau_Ev in N, tau_Er in N m."""
    tau_Eu_min: float
    tau_Eu_max: float
    tau_Ev_min: float
    tau_Ev_max: float
    tau_Er_min: float
    tau_Er_max: float

    @classmethod
    def section6(cls, v: Vehicle):
        """Section 6: tau_Eu in (0.5, 1.5) m, tau_Ev in (0.2, 0.8) m, tau_Er in (0.5, 1.5) J."""
        return cls(0.5 * v.m, 1.5 * v.m, 0.2 * v.m, 0.8 * v.m, 0.5 * v.J, 1.5 * v.J)

    def lo_hi(self):
        """(min, max) of (tau_Eu, tau_Ev, tau_Er), two tuples in that order."""
        return ((self.tau_Eu_min, self.tau_Ev_min, self.tau_Er_min),
                (self.tau_Eu_max, self.tau_Ev_max, self.tau_Er_max))

    def tau_El_max(self):
        """tau_El^max of condition (10): componentwise max(|min|, |max|), N."""
        return (max(abs(self.tau_Eu_min), abs(self.tau_Eu_max)),
                max(abs(self.tau_Ev_min), abs(self.tau_Ev_max)))


@dataclass(frozen=True)
class Loads(_Group):
    """True constant earth-fixed loads tau_E of Assumption 2.1 / Eq. (7) that the plant feels."""
    tau_Eu: float  #: N
    tau_Ev: float  #: N
    tau_Er: float  #: N m

    @classmethod
    def section6(cls, b: Bounds):
        """Section 6: each component (min + max)/3."""
        return cls((b.tau_Eu_min + b.tau_Eu_max) / 3, (b.tau_Ev_min + b.tau_Ev_max) / 3,
                   (b.tau_Er_min + b.tau_Er_max) / 3)


@dataclass(frozen=True)
class Environment(_Group):
    """Environment of the full model (1), used with ``solver.plant = 'full'``: a constant
    earth-fixed ocean current v_Ec (m/s) and constant earth-fixed wind and wave loads (N, N, N m),
    Assumption 2.1. It is equivalent to the reduced model (7) with
    tau_E = D v_Ec + tau_Ewind + tau_Ewave (docs/errata.md, Eq. (5)). The defaults make that
    equivalent load the Section 6 one, (125, 62.5, 8)."""
    v_Ecx: float = 0.2
    v_Ecy: float = 0.1
    tau_Ewind1: float = 20.0
    tau_Ewind2: float = 10.0
    tau_Ewind3: float = 5.0
    tau_Ewave1: float = 11.4
    tau_Ewave2: float = 5.7
    tau_Ewave3: float = 3.0

    def equivalent_loads(self, v: Vehicle) -> "Loads":
        """tau_E = D v_Ec + tau_Ewind + tau_Ewave, the load of (7) the full model amounts to."""
        return Loads(v.d_l * self.v_Ecx + self.tau_Ewind1 + self.tau_Ewave1,
                     v.d_l * self.v_Ecy + self.tau_Ewind2 + self.tau_Ewave2,
                     self.tau_Ewind3 + self.tau_Ewave3)


@dataclass(frozen=True)
class Gains(_Group):
    """Control and observer gains.

    beta_u1, beta_r1: dimensionless, >= 2 (Lemma 3.3). K1 = diag(k11, k12), 1/s (29).
    K2 = diag(k21, k22), N: the gain applied in tau_u* (39), K2 = beta_u1 K2bar. k3, 1/s (57).
    k4, N m s/rad (64); tau_r* applies beta_r1 k4 (65). State-feedback observers (24):
    kEl1, kEl2 in 1/(N s), kEr in 1/(N m s). Output-feedback observers (69): k1El1, k1El2 in
    1/m, k2El1, k2El2 in 1/(N s), k1Er in 1/rad, k2Er in 1/(N m s). Defaults: Section 6; the
    paper gives no K_El, k_Er for (24), they default to 5 like K_1El, K_2El."""
    beta_u1: float = 2.0
    beta_r1: float = 2.0
    k11: float = 0.5
    k12: float = 0.5
    k21: float = 1.0
    k22: float = 1.0
    k3: float = 4.0
    k4: float = 8.0
    kEl1: float = 5.0
    kEl2: float = 5.0
    kEr: float = 5.0
    k1El1: float = 5.0
    k1El2: float = 5.0
    k2El1: float = 5.0
    k2El2: float = 5.0
    k1Er: float = 5.0
    k2Er: float = 5.0


@dataclass(frozen=True)
class Weights(_Group):
    """Lyapunov weights rho1 (33), rho2 (54), rho3 (61). They change no control, only the values
    of V1..V4 and the cost integrand W. The paper gives no values; 1 is this project's choice."""
    rho1: float = 1.0
    rho2: float = 1.0
    rho3: float = 1.0


@dataclass(frozen=True)
class Reference(_Group):
    """Reference model (9) and its inputs.

    tau_ud0 is the initial surge force, N. tau_ud_steps are (time s, new command N) pairs: at each
    time the command of a third-order prefilter with poles at -omega_ud (1/s) changes, so tau_ud
    moves smoothly and twice differentiably (Control Objective 2.1). tau_rd_steps are
    (time s, value N m) pairs of the piecewise-constant yaw reference moment, the first at t = 0.
    Defaults: Section 6, tau_ud = 10 m constant, tau_rd = 0 until 12 s, 1.33 J after."""
    tau_ud0: float
    tau_rd_steps: tuple
    tau_ud_steps: tuple = ()
    omega_ud: float = 1.0
    eta_d0: tuple = (0.0, 0.0, 0.0)  #: (x_d m, y_d m, psi_d rad)
    nu_d0: tuple = (0.0, 0.0, 0.0)   #: (u_d m/s, v_d m/s, r_d rad/s)

    @classmethod
    def section6(cls, v: Vehicle):
        return cls(tau_ud0=10.0 * v.m, tau_rd_steps=((0.0, 0.0), (12.0, 1.33 * v.J)))

    def tau_ud_values(self):
        """Every value tau_ud passes through the ends of: the initial one and each command."""
        return (self.tau_ud0,) + tuple(c for _, c in self.tau_ud_steps)


@dataclass(frozen=True)
class Initial(_Group):
    """Initial conditions. eta0 = (x m, y m, psi rad), nu0 = (u m/s, v m/s, r rad/s).

    observer_init: 'centre' chooses xi(0) so that every estimate starts at the centre of its
    bounds (the argument of sigma is 0); 'zero' takes xi(0) = 0. Xhat2_0 (m/s, earth-fixed) and
    r_hat0 (rad/s) start the output-feedback state observer (69)."""
    eta0: tuple = (-5.0, 5.0, 0.5)
    nu0: tuple = (0.0, 0.0, 0.0)
    observer_init: str = "centre"
    Xhat2_0: tuple = (0.0, 0.0)
    r_hat0: float = 0.0


OBSERVER_INIT = ("centre", "zero")
FEEDBACK = ("output", "state")
#: The suffix of each feedback's generated functions (ode_of, step_sf, ... in generated/ and the
#: C symbols of the standalone step): the generated code's names, not a second word for the idea.
SUFFIX = {"output": "of", "state": "sf"}
#: Old spellings, refused naming the new one: solver.feedback values, and renamed fields.
OLD_FEEDBACK = {"of": "output", "sf": "state"}
RENAMED_FIELDS = {("solver", "sigma"): "saturation"}
PLANTS = ("reduced", "full")
# odin.integrate: which one runs the loop
INTEGRATORS = ("auto", "cvodes", "dop853", "rodas", "adams", "bdf")


@dataclass(frozen=True)
class Solver(_Group):
    """Integration and output options. feedback: 'output' feedback (Section 5, the paper's
    experiment) or 'state' feedback (Section 4). saturation: the saturation function sigma of
    Definition 3.1 (a folder of generated/). t_final and dt in s."""
    t_final: float = 60.0
    dt: float = 0.05
    rtol: float = 1e-10
    atol: float = 1e-10
    feedback: str = "output"
    saturation: str = "tanh"
    max_num_steps: int = 100000
    plant: str = "reduced"  #: 'reduced': model (7) with loads; 'full': model (1) with environment
    #: 'cvodes' (BDF, exact Jacobian), 'dop853' (explicit Dormand-Prince 8(5,3) in C), 'rodas'
    #: (Rosenbrock 4(3) in C, exact Jacobian; the continuous loop), 'adams' (Shampine and
    #: Gordon's variable-order Adams PECE in C; the continuous loop and the Monte Carlo), 'bdf'
    #: (SciPy's variable-order BDF/NDF in C, exact Jacobian; the continuous loop and the Monte
    #: Carlo) or 'auto' (dop853 for output feedback, cvodes for the stiff state-feedback loop;
    #: see odin.integrate)
    integrator: str = "auto"


_SOLVER_INIT = Solver.__init__


def _solver_init(self, *args, **fields):
    """Solver(...), refusing a renamed field by its new name (Solver(sigma=...))."""
    renamed("solver", fields)
    _SOLVER_INIT(self, *args, **fields)


Solver.__init__ = _solver_init


@dataclass(frozen=True)
class Controller(_Group):
    """Sampled-data controller (odin.sampled). sample_time Ts in s: the controller runs at
    t_k = k Ts on the measurement at t_k and holds its controls until t_k + Ts; None (the
    default) is the continuous controller. substeps: RK4 sub-steps of the controller's own
    ODEs per period (derive/sampled.py). delay: 0, or 1 for one period between the controller
    and the actuator (the control of t_k acts on [t_k+1, t_k+2); until then the first
    sample's), the loop a Jacobi co-simulation master such as OSP's runs."""
    sample_time: float = None
    substeps: int = 1
    delay: int = 0


# --- departures from the theory (odin.departures; all off by default) ------------------------

@dataclass(frozen=True)
class Sensors(_Group):
    """Measurement errors of the sampled-data loop, drawn at each controller sample t_k:
    eta_meas(t_k) = eta(t_k) + b + d(t_k) + w_k, w_k ~ N(0, diag(sigma^2)) white, b a constant
    bias, d a first-order Gauss-Markov drift d_{k+1} = e^(-Ts/drift_tau) d_k + sqrt(1 -
    e^(-2 Ts/drift_tau)) drift_sigma n_k (stationary standard deviation drift_sigma, starting
    at 0). State feedback also measures nu with white noise sigma_u, sigma_v, sigma_r.
    Units: m, rad, m/s, rad/s; drift_tau in s. ``seed`` seeds the draws."""
    sigma_x: float = 0.0
    sigma_y: float = 0.0
    sigma_psi: float = 0.0
    sigma_u: float = 0.0
    sigma_v: float = 0.0
    sigma_r: float = 0.0
    bias_x: float = 0.0
    bias_y: float = 0.0
    bias_psi: float = 0.0
    drift_sigma_x: float = 0.0
    drift_sigma_y: float = 0.0
    drift_sigma_psi: float = 0.0
    drift_tau: float = 100.0
    seed: int = 0


@dataclass(frozen=True)
class Actuators(_Group):
    """Actuator limits on the plant side (the controller does not know them): saturation
    |tau_u| <= tau_u_max (N), |tau_r| <= tau_r_max (N m); rate limits per sample
    |a_k - a_(k-1)| <= rate_u_max Ts (N/s), rate_r_max Ts (N m/s); an optional first-order
    thruster lag tau_a' = (a_k - tau_a)/lag (lag in s, 0: none, else at least 1e-9 s; tau_a
    starts at 0). inf: no limit."""
    tau_u_max: float = math.inf
    tau_r_max: float = math.inf
    rate_u_max: float = math.inf
    rate_r_max: float = math.inf
    lag: float = 0.0


SPECTRA = ("jonswap", "pm")


@dataclass(frozen=True)
class Sea(_Group):
    """A varying sea on the full model (1) (solver.plant = 'full'), added to [environment].

    Waves: elevation zeta(t) = sum_j a_j cos(omega_j t + phi_j), a_j = sqrt(2 S(omega_j)
    d_omega), S the JONSWAP (peak enhancement gamma) or Pierson-Moskowitz spectrum of Hs (m)
    and Tp (s), ``components`` frequencies on [omega_lo, omega_hi] = [0.5, 3.0] omega_p;
    earth-fixed wave load tau_Ewave + (wave_gain_x, wave_gain_y, wave_gain_n) zeta(t) (N/m,
    N/m, N m/m), a force gain per unit elevation (docs/robustness.md).
    Current (Fossen's first-order Gauss-Markov model): speed V_c = |v_Ec| + dV and direction
    beta_c = atan2(v_Ecy, v_Ecx) + dbeta, dV' = -current_mu dV + w, stationary standard
    deviation current_sigma (m/s), V_c limited to [current_min, current_max] (m/s); dbeta
    likewise with direction_sigma (rad), direction_mu (1/s), |dbeta| <= direction_max (rad).
    Gusts: first-order Gauss-Markov loads added to the earth-fixed wind load, stationary
    standard deviations gust_sigma_x, gust_sigma_y (N), gust_sigma_n (N m), time constant
    gust_tau (s). ``seed`` seeds the draws."""
    Hs: float = 0.0
    Tp: float = 8.0
    spectrum: str = "jonswap"
    gamma: float = 3.3
    components: int = 64
    wave_gain_x: float = 100.0
    wave_gain_y: float = 100.0
    wave_gain_n: float = 10.0
    current_sigma: float = 0.0
    current_mu: float = 0.05
    current_min: float = 0.0
    current_max: float = 1.0
    direction_sigma: float = 0.0
    direction_mu: float = 0.05
    direction_max: float = math.pi
    gust_sigma_x: float = 0.0
    gust_sigma_y: float = 0.0
    gust_sigma_n: float = 0.0
    gust_tau: float = 5.0
    seed: int = 0


@dataclass(frozen=True)
class ModelError(_Group):
    """Factors on the plant's parameters that the controller does not know: the plant uses
    m_RB * m_RB, m_A * m_A, J * (J_RB and J_A), d_l * d_l, d_r * d_r (dimensionless, > 0)."""
    m_RB: float = 1.0
    m_A: float = 1.0
    J: float = 1.0
    d_l: float = 1.0
    d_r: float = 1.0


@dataclass(frozen=True)
class Scenario:
    """Everything a simulation needs. The defaults are the Section 6 experiment.

    bounds, loads and reference left out (None) are filled here from the vehicle, as
    Section 6 scales them (Bounds.section6, Loads.section6, Reference.section6):
    ``Scenario(vehicle=Vehicle(m_RB=250.0))`` is Section 6 scaled to the heavier vehicle.
    ``replace(vehicle=...)`` and a scenario file's [vehicle] change the vehicle only and keep
    the bounds, loads and reference they have (give them None in ``replace`` to refill them
    from the new vehicle)."""
    vehicle: Vehicle = field(default_factory=Vehicle)
    bounds: Bounds = None
    loads: Loads = None
    gains: Gains = field(default_factory=Gains)
    weights: Weights = field(default_factory=Weights)
    reference: Reference = None
    initial: Initial = field(default_factory=Initial)
    solver: Solver = field(default_factory=Solver)
    environment: Environment = field(default_factory=Environment)
    controller: Controller = field(default_factory=Controller)
    sensors: Sensors = field(default_factory=Sensors)
    actuators: Actuators = field(default_factory=Actuators)
    sea: Sea = field(default_factory=Sea)
    model_error: ModelError = field(default_factory=ModelError)

    def __post_init__(self):
        check_groups(self, "Scenario")
        # Section 6 quantities that scale with the vehicle are filled from it, once, here.
        if self.bounds is None:
            object.__setattr__(self, "bounds", Bounds.section6(self.vehicle))
        if self.loads is None:
            object.__setattr__(self, "loads", Loads.section6(self.bounds))
        if self.reference is None:
            object.__setattr__(self, "reference", Reference.section6(self.vehicle))

    def replace(self, **groups):
        """A copy with whole groups or fields of groups replaced:
        ``s.replace(gains={'k21': 500.0})``. An unknown group or field, or a group that is
        not of its type, is a ParameterError naming it; NumPy numbers become Python ones and
        sequences of numbers tuples, as the fields hold them (``eta0=np.array(...)``)."""
        new = {}
        for g, val in groups.items():
            if g not in _GROUP_NAMES:
                raise ParameterError(f"Scenario.replace: unknown group {g!r}; the groups are "
                                     f"{', '.join(_GROUP_NAMES)}")
            cur = getattr(self, g)
            if isinstance(val, dict):
                new[g] = replaced_fields(g, cur, val)
            elif isinstance(val, type(cur)) or val is None and _NONE_REFILLS.get(g):
                new[g] = val         # None: bounds, loads, reference filled from the vehicle
            else:
                raise ParameterError(f"Scenario.replace: {g} must be a dict of its fields or a "
                                     f"{type(cur).__name__}: got {type(val).__name__}")
        return dataclasses.replace(self, **new)

    def true_loads(self) -> Loads:
        """The load tau_E of (7) the plant feels: ``loads``, or with the full plant the
        equivalent of ``environment``."""
        if self.solver.plant == "full":
            return self.environment.equivalent_loads(self.vehicle)
        return self.loads

    def named_values(self):
        """Every scalar parameter by the element name the generated functions use."""
        out = {}
        for g in (self.vehicle, self.bounds, self.gains, self.weights, self.true_loads(),
                  self.environment):
            # the fields one level deep (numbers; dataclasses.asdict would deep-copy them)
            out.update({f.name: getattr(g, f.name) for f in dataclasses.fields(g)})
        return out

    def as_dict(self):
        return {f.name: dataclasses.asdict(getattr(self, f.name))
                for f in dataclasses.fields(self)}


_GROUP_NAMES = tuple(f.name for f in dataclasses.fields(Scenario))
# the groups whose None Scenario.__post_init__ fills from the vehicle (Section 6's values)
_NONE_REFILLS = {f.name: f.default is None for f in dataclasses.fields(Scenario)}
# each group's class (the annotations are strings: from __future__ import annotations)
GROUP_TYPES = {f.name: globals()[f.type] for f in dataclasses.fields(Scenario)}


def check_groups(s, where="scenario"):
    """Refuse (ParameterError) a ``s`` that is not a Scenario, or a group of it that is not of
    its class (None only where Scenario() fills it from the vehicle: bounds, loads,
    reference, and only before it is filled)."""
    if not isinstance(s, Scenario):
        raise ParameterError(f"{where} must be an odin.params.Scenario (params.paper(), "
                             f"params.fast(), odin.scenario.load(FILE)): got "
                             f"{type(s).__name__}")
    filled = where != "Scenario"
    for g, cls in GROUP_TYPES.items():
        val = getattr(s, g)
        if type(val) is cls:          # the usual case, first
            continue
        if not (isinstance(val, cls) or val is None and _NONE_REFILLS[g] and not filled):
            raise ParameterError(f"{where}.{g} must be a {cls.__name__} (or a dict of its "
                                 f"fields given to Scenario.replace): got "
                                 f"{type(val).__name__}")


@functools.lru_cache(maxsize=None)
def _likes(cls):
    """(field, a value of its kind) for each field of a group: its default, or for a field
    without one a value of its annotation (float, int, or tuple: reference.tau_rd_steps)."""
    out = []
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            like = f.default
        elif f.default_factory is not dataclasses.MISSING:
            like = f.default_factory()
        else:
            like = {"float": 0.0, "int": 0, "tuple": ()}[f.type]
        out.append((f.name, like))
    return tuple(out)


def _gain_condition_47(s: Scenario):
    g, b = s.gains, s.bounds
    eu, ev = b.tau_El_max()
    lhs = math.hypot(g.k21 + eu, g.k22 + ev)
    rhs = min(abs(t) for t in s.reference.tau_ud_values())
    return lhs, rhs, eu, ev


def condition_10(s: Scenario):
    """Condition (10): |tau_ud| >= ||tau_El^max|| + varpi0 with varpi0 > 0, for every value the
    tau_ud schedule passes through. Returns (|tau_ud| smallest, ||tau_El^max||, margin)."""
    eu, ev = s.bounds.tau_El_max()
    n = math.hypot(eu, ev)
    t = min(abs(x) for x in s.reference.tau_ud_values())
    return t, n, t - n


def condition_47(s: Scenario):
    """Condition (47): ||(k21 + max|tau_Eu|, k22 + max|tau_Ev|)|| < |tau_ud| - varpi0,
    varpi0 > 0. Returns (left side, |tau_ud| smallest, margin)."""
    lhs, rhs, _, _ = _gain_condition_47(s)
    return lhs, rhs, rhs - lhs


# Ranges of the solver options, and why.
# rtol, atol: CVODES' local error control. Below 1e-14 it asks for more than a double's
# precision (eps = 2.2e-16, times the ~100 operations of a step) and CVODES stalls or fails;
# above 1e-2 the error control no longer resolves the dynamics and a run ends "successfully"
# with meaningless numbers (rtol = 1 was accepted once).
TOL_RANGE = (1e-14, 1e-2)
# Time resolution of the output grid and the segments: grid times are rounded to 1e-12 s and
# segments matched with a 1e-12-s slack, so switches, t_final and dt must be resolvable far
# above that.
TIME_RESOLUTION = 1e-9   #: s
# Output samples a run may ask for: its arrays (state, diagnostics, cost) and the CSV hold
# about BYTES_PER_SAMPLE each, so 1e6 samples take about 2 GB.
MAX_SAMPLES = 1_000_000
BYTES_PER_SAMPLE = 2_000
# Lyapunov weights rho1..rho3 scale single terms of V and W linearly; outside [1e-12, 1e12]
# one term outweighs the others by more than a double resolves, and 1e308 overflows W to NaN.
WEIGHT_RANGE = (1e-12, 1e12)
# Every number at most 1e15 in magnitude: the design multiplies a few parameters and squared
# errors together (m k x^2, beta^2 k4 rho3 r_e^2), which must stay far inside the double range
# (1e308); the Section 6 values are below 1e4. The model divides by m and J, so the vehicle's
# parameters are at least 1e-6 (kg, kg m^2, kg/s, kg m^2/s).
MAX_MAGNITUDE = 1e15
VEHICLE_MIN = 1e-6
# The work and memory of a run, estimated before it starts (``check_work``).
# Controller periods of a sampled-data run, t_final / sample_time: the loop keeps the state,
# the commands, the sensor errors and the environment of every period, about BYTES_PER_PERIOD
# (measured with tracemalloc: 240 B at 60 000 periods), and takes about 35 us a period.
MAX_PERIODS = 10_000_000
BYTES_PER_PERIOD = 250
# Wave components of [sea]: each is a cosine in every right-hand-side evaluation and a column
# of the (samples x components) load table; a period of the default sea (64 components) takes
# about 1 ms, so periods x components is capped too (2e7 is about 6 minutes).
MAX_COMPONENTS = 10_000
MAX_WAVE_WORK = 20_000_000
# The simulated horizon of the continuous loop: it takes about 15 integrator steps per
# simulated second (measured: 89 811 steps over 6000 s with the fast gains), so 1e6 s is about
# 1.5e7 steps, minutes of computing; beyond, a run would go on for hours.
MAX_T_FINAL = 1e6
# A seed is an integer NumPy's SeedSequence takes: 0 .. 2^63 - 1.
SEED_MAX = 2 ** 63 - 1
# JONSWAP's normalization A_gamma = 1 - 0.287 ln(gamma) (odin.departures.spectrum) is positive
# only for gamma < e^(1/0.287) = 32.6; beyond, the spectrum turns negative.
GAMMA_MAX = math.exp(1 / 0.287)


def _finite(name, val):
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise ParameterError(f"{name} must be a number: got {val!r}")
    if isinstance(val, int) and abs(val) > MAX_MAGNITUDE:    # 10**400: no float holds it
        raise ParameterError(f"{name} must be at most {MAX_MAGNITUDE:g} in magnitude (products "
                             f"of parameters must stay inside the double range): got "
                             f"{format_count(abs(val)) if val > 0 else '-' + format_count(-val)}")
    if not math.isfinite(val):
        raise ParameterError(f"{name} must be finite: got {val}")
    if abs(val) > MAX_MAGNITUDE:
        raise ParameterError(f"{name} must be at most {MAX_MAGNITUDE:g} in magnitude (products "
                             f"of parameters must stay inside the double range): got {val:g}")


@functools.lru_cache(maxsize=None)
def _preset_defaults():
    """Scenario(): the shapes of the tuple fields (eta0, the schedules) to check against."""
    return Scenario()


def _finite_all(prefix, obj):
    """Every number of a parameter group is finite, tuples and (time, value) pairs included;
    a tuple field (eta0, a schedule of steps) of its shape."""
    defaults = getattr(_preset_defaults(), prefix)
    for f in dataclasses.fields(obj):
        val, like = getattr(obj, f.name), getattr(defaults, f.name)
        pairs = f.name in ("tau_rd_steps", "tau_ud_steps")    # schedules: (time, value)
        if pairs:
            if not (isinstance(val, tuple) and all(isinstance(x, tuple) and len(x) == 2
                                                   for x in val)):
                raise ParameterError(f"{prefix}.{f.name} must be (time, value) pairs: got "
                                     f"{str(val)[:80]}")
        elif isinstance(like, tuple) and not (isinstance(val, tuple) and len(val) == len(like)):
            raise ParameterError(f"{prefix}.{f.name} must be {len(like)} numbers: got "
                                 f"{str(val)[:80]}")
        elif isinstance(val, tuple) and not isinstance(like, tuple):
            # a scalar field given (1.0,) passed here and failed later inside numpy or CasADi
            raise ParameterError(f"{prefix}.{f.name} must be a number: got {str(val)[:80]}")
        if isinstance(f.default, str) or f.name == "max_num_steps":   # words: validate_choices;
            continue                                                  # an integer: below
        if isinstance(val, tuple):
            for k, x in enumerate(val):
                if pairs:
                    for j, y in enumerate(x):
                        _finite(f"{prefix}.{f.name}[{k}][{j}]", y)
                else:      # an element that is itself a tuple is not a number
                    _finite(f"{prefix}.{f.name}[{k}]", x)
        else:
            _finite(f"{prefix}.{f.name}", val)


def format_exact(x):
    """A float in the fewest significant digits (at least 6, as %g) that give it back exactly:
    a value just beyond a cap is never printed as the cap (1000001, not 1e+06)."""
    for digits in range(6, 18):
        text = f"{x:.{digits}g}"
        if float(text) == x:
            return text
    return repr(x)


def format_duration(sec):
    """A duration in seconds, with the largest unit it reaches (min, h, days, years) beside:
    '3e+04 s (8.33 h)'. For the work estimates of the caps."""
    if not math.isfinite(sec):
        return "more than 1e300 s"
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600),
                       ("min", 60)):
        if sec >= size:
            return f"{sec:.3g} s ({sec / size:.3g} {unit})"
    return f"{sec:.3g} s"


def as_float(n):
    """An integer option as a float for a work estimate, inf beyond what a float holds (-n
    10**400)."""
    return float(n) if n < 10 ** 300 else math.inf


def format_count(n, grouped=False):
    """A count for a message: whole below 1e15 (``grouped``: with thousands separators);
    above, in three significant digits (an integer beyond a float's range by its leading
    digit and length: '3e320')."""
    if n < 10**15:
        return f"{n:,.0f}" if grouped else f"{n:.0f}"
    if isinstance(n, int) and n >= 10**300:
        return f"{str(n)[0]}e{len(str(n)) - 1}"
    return f"{float(n):.3g}"


def format_bytes(n):
    """``n`` bytes in three significant digits of B, kB, ... EB; any size, even an integer
    beyond a float's range (a count of runs typed with 400 digits)."""
    if isinstance(n, int) and n >= 10**300:       # beyond a float: its order of magnitude
        digits = str(n)
        return f"{digits[0]}e{len(digits) - 19} EB"
    n = float(n)
    if not math.isfinite(n):
        return "more than 1e300 B"
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000:
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} EB"


def output_every(dt, Ts) -> int:
    """The controller periods between two output samples of a sampled-data run: dt / Ts when
    dt is a whole multiple of Ts, else the nearest whole number of periods (at least 1)."""
    ratio = dt / Ts
    return max(1, int(round(ratio)))


def whole_periods(T, Ts) -> int:
    """The controller periods of Ts s in a run of T s: floor(T / Ts), a T that is a whole
    number of periods to rounding counted whole (odin.sampled runs these periods)."""
    return int(math.floor(T / Ts * (1 + 1e-12)))


def output_samples(so, sample_time=None) -> float:
    """Number of output samples of a run, t_final / dt + 1 (it may be huge); for a
    sampled-data run (``sample_time`` Ts) one every output_every(dt, Ts) periods, and the
    last period."""
    if sample_time is None:
        return math.floor(so.t_final / so.dt + 1e-9) + 1
    periods = whole_periods(so.t_final, sample_time)
    every = output_every(so.dt, sample_time)
    return periods // every + 1 + int(periods % every != 0)


def validate_choices(s: Scenario):
    """Every choice of a word one of its words: solver.feedback (the old spellings refused
    naming the new one), solver.plant, solver.integrator, initial.observer_init, and
    solver.saturation a name (whether it is generated, odin.loader says)."""
    check_groups(s)
    so = s.solver
    if isinstance(so.feedback, str) and so.feedback in OLD_FEEDBACK:
        raise ParameterError(f"solver.feedback {so.feedback!r} is the old spelling: write "
                             f"{OLD_FEEDBACK[so.feedback]!r}")
    for name, value, words in (("solver.feedback", so.feedback, FEEDBACK),
                               ("solver.plant", so.plant, PLANTS),
                               ("solver.integrator", so.integrator, INTEGRATORS),
                               ("initial.observer_init", s.initial.observer_init,
                                OBSERVER_INIT)):
        if not isinstance(value, str) or value not in words:   # a list, an array: not a word
            raise ParameterError(f"{name} must be one of {words}: got {_word(value)}")
    if not isinstance(so.saturation, str) or not so.saturation:
        raise ParameterError(f"solver.saturation must be the name of a saturation function: "
                             f"got {_word(so.saturation)}")


def _word(value):
    """A value given where a word goes, for a message: a string quoted (at most 40
    characters), anything else as Python writes it (None, not 'None')."""
    return repr(value[:40]) if isinstance(value, str) else repr(value)[:40]


def validate_numbers(s: Scenario):
    """Every number of every group finite and at most MAX_MAGNITUDE (NaN compares false, so a
    NaN would pass the conditions of ``validate``), the vehicle's parameters at least
    VEHICLE_MIN, the gains positive; raise ParameterError naming the first that is not.
    These are what any analysis of the design (gains check) needs to be meaningful; so is
    every choice of a word (validate_choices)."""
    validate_choices(s)
    for group in ("vehicle", "bounds", "loads", "gains", "weights", "reference", "initial",
                  "solver", "environment"):
        _finite_all(group, getattr(s, group))
    v = s.vehicle
    for name in ("m_RB", "m_A", "J_RB", "J_A", "d_l", "d_r"):
        val = getattr(v, name)
        if not (math.isfinite(val) and val >= VEHICLE_MIN):
            raise ParameterError(f"vehicle.{name} must be positive and finite (at least "
                                 f"{VEHICLE_MIN:g}; the model divides by m and J): got {val}")
    g = s.gains
    for name, val in dataclasses.asdict(g).items():
        if not (math.isfinite(val) and val > 0):
            raise ParameterError(f"gains.{name} must be positive and finite: got {val}")
    return s


def validate(s: Scenario):
    """Check every condition the design needs before any simulation; raise ParameterError
    naming the condition and printing both sides. A true load outside its bounds only warns."""
    validate_numbers(s)
    b = s.bounds
    for comp in ("Eu", "Ev", "Er"):
        lo, hi = getattr(b, f"tau_{comp}_min"), getattr(b, f"tau_{comp}_max")
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ParameterError(f"bounds (8): bounds.tau_{comp}_min < "
                                 f"bounds.tau_{comp}_max fails: {lo} >= {hi}")
    g = s.gains
    for name in ("beta_u1", "beta_r1"):
        if getattr(g, name) < 2:
            raise ParameterError(f"Lemma 3.3 needs gains.{name} >= 2: got {getattr(g, name)}")
    lo_w, hi_w = WEIGHT_RANGE
    for name, val in dataclasses.asdict(s.weights).items():
        if not (math.isfinite(val) and lo_w <= val <= hi_w):
            raise ParameterError(f"weights.{name} must lie in [{lo_w:g}, {hi_w:g}] (V and W "
                                 f"are linear in it; beyond, W loses precision or overflows): "
                                 f"got {val:g}")
    ref = s.reference
    signs = {math.copysign(1.0, t) for t in ref.tau_ud_values()}
    if len(signs) > 1 or 0.0 in ref.tau_ud_values():
        raise ParameterError("condition (10) fails: tau_ud changes sign or is zero along the "
                             f"schedule {ref.tau_ud_values()}")
    t, n, margin = condition_10(s)
    if margin <= 0:
        raise ParameterError(f"condition (10) fails: |tau_ud| = {t:.6g} N (the smallest of "
                             f"reference.tau_ud0 and reference.tau_ud_steps) is not > "
                             f"||tau_El^max|| = {n:.6g} N of the bounds (8) (varpi0 must be "
                             "> 0)")
    lhs, rhs, margin = condition_47(s)
    if margin <= 0:
        eu, ev = b.tau_El_max()
        raise ParameterError(f"condition (47) fails: ||(k21 + {eu:.6g}, k22 + {ev:.6g})|| = "
                             f"{lhs:.6g} N >= |tau_ud| - varpi0 with |tau_ud| = {rhs:.6g} N "
                             f"(gains.k21 = {g.k21:.6g}, gains.k22 = {g.k22:.6g})")
    if not (ref.omega_ud > 0 and math.isfinite(ref.omega_ud)):
        raise ParameterError(f"reference.omega_ud must be positive: got {ref.omega_ud}")
    _check_steps("reference.tau_rd_steps", ref.tau_rd_steps, first_at_zero=True)
    _check_steps("reference.tau_ud_steps", ref.tau_ud_steps, first_at_zero=False)
    for name, n_el in (("eta_d0", 3), ("nu_d0", 3)):
        if len(getattr(ref, name)) != n_el:
            raise ParameterError(f"reference.{name} must be {n_el} finite numbers: got "
                                 f"{getattr(ref, name)}")
    i = s.initial
    for name, n_el in (("eta0", 3), ("nu0", 3), ("Xhat2_0", 2)):
        val = getattr(i, name)
        if len(val) != n_el or not all(math.isfinite(x) for x in val):
            raise ParameterError(f"initial.{name} must be {n_el} finite numbers: got {val}")
    so = s.solver      # its words: validate_choices, through validate_numbers above
    for name in ("t_final", "dt"):
        val = getattr(so, name)
        if not (math.isfinite(val) and val >= TIME_RESOLUTION):
            raise ParameterError(f"solver.{name} must be at least the time resolution "
                                 f"{TIME_RESOLUTION:g} s and finite: got {val}")
    lo_t, hi_t = TOL_RANGE
    for name in ("rtol", "atol"):
        val = getattr(so, name)
        if not (lo_t <= val <= hi_t):
            raise ParameterError(f"solver.{name} must lie in [{lo_t:g}, {hi_t:g}] (below, "
                                 "beyond double precision; above, CVODES' error control "
                                 f"means nothing): got {val}")
    if isinstance(so.max_num_steps, bool) or not isinstance(so.max_num_steps, int) \
            or not 1 <= so.max_num_steps <= MAX_MAGNITUDE:
        raise ParameterError(f"solver.max_num_steps must be an integer in [1, "
                             f"{MAX_MAGNITUDE:.0e}]: got {so.max_num_steps!r}".replace("e+", "e"))
    if so.dt > so.t_final:
        raise ParameterError(f"solver.dt = {so.dt} s exceeds solver.t_final = {so.t_final} s")
    n_samples = output_samples(so)
    if n_samples > MAX_SAMPLES:
        raise ParameterError(
            f"solver.t_final / solver.dt = {so.t_final:g} s / {so.dt:g} s gives "
            f"{n_samples:.4g} output samples, more than the cap of {MAX_SAMPLES:,}: they would "
            f"take about {format_bytes(n_samples * BYTES_PER_SAMPLE)} of memory; raise dt or "
            "shorten t_final")
    check_controller(s.controller, so.t_final)   # before the sample time divides anything
    _check_sampled_output(s)
    _check_events(s)
    _check_departures(s)
    check_work(s)
    L = s.true_loads()
    for comp in ("Eu", "Ev", "Er"):
        _finite(f"true load tau_{comp}", getattr(L, f"tau_{comp}"))
    for comp, val, lo, hi in loads_not_inside(s):
        where = "on" if val in (lo, hi) else "outside"
        warnings.warn(f"true load tau_{comp} = {val:.6g} lies {where} the bounds (8) "
                      f"({lo:.6g}, {hi:.6g}): the observers' guarantees do not apply",
                      LoadOutsideBoundsWarning, stacklevel=2)
    if so.plant == "reduced" and s.environment != Environment():
        warnings.warn("[environment] acts on the full model (1) only: with solver.plant = "
                      "'reduced' the loads are [loads] (set solver.plant = 'full', or --plant "
                      "full where a command takes it, to use it)", UnusedSettingWarning,
                      stacklevel=2)
    # [loads] given (not the Section 6 default of the bounds) and not what the full plant feels
    L, E = s.loads, s.true_loads()
    same = lambda a, b: all(math.isclose(getattr(a, k), getattr(b, k), rel_tol=1e-9,  # noqa: E731
                                         abs_tol=1e-9) for k in ("tau_Eu", "tau_Ev", "tau_Er"))
    if so.plant == "full" and not same(L, Loads.section6(s.bounds)) and not same(L, E):
        warnings.warn(f"[loads] acts on the reduced model (7) only: with solver.plant = 'full' "
                      f"the plant feels [environment]'s equivalent load ({E.tau_Eu:.6g} N, "
                      f"{E.tau_Ev:.6g} N, {E.tau_Er:.6g} N m), not [loads] ({L.tau_Eu:.6g} N, "
                      f"{L.tau_Ev:.6g} N, {L.tau_Er:.6g} N m); set the loads in [environment] "
                      "(current, wind, waves)", UnusedSettingWarning, stacklevel=2)
    _warn_sampled_output(s)
    return s


def _check_sampled_output(s: Scenario):
    """A sampled-data run writes a sample every output_every(dt, Ts) controller periods: the
    samples it writes under the cap, and a dt that is not a whole multiple of Ts said (the
    spacing is then the nearest multiple)."""
    so, Ts = s.solver, s.controller.sample_time
    if Ts is None or not (isinstance(Ts, (int, float)) and math.isfinite(Ts) and Ts > 0):
        return          # check_controller names a bad sample time
    every = output_every(so.dt, Ts)
    n_samples = output_samples(so, Ts)
    if n_samples > MAX_SAMPLES:
        raise ParameterError(
            f"solver.t_final = {so.t_final:g} s with a sample every {every} controller "
            f"period(s) of controller.sample_time = {Ts:g} s (--t-final, --dt, --sample-time) "
            f"gives {n_samples:.4g} output samples, more than the cap of {MAX_SAMPLES:,}: they "
            f"would take about {format_bytes(n_samples * BYTES_PER_SAMPLE)} of memory; raise "
            "dt or shorten t_final")


def _warn_sampled_output(s: Scenario):
    """A dt that is not a whole multiple of Ts said: the samples are every
    output_every(dt, Ts) periods (after every check that refuses: no warning before an
    error)."""
    so, Ts = s.solver, s.controller.sample_time
    if Ts is None:
        return
    every = output_every(so.dt, Ts)
    if abs(so.dt / Ts - round(so.dt / Ts)) > 1e-9 or so.dt < Ts:
        warnings.warn(
            f"solver.dt = {so.dt:g} s is not a whole multiple of controller.sample_time = "
            f"{Ts:g} s (--dt, --sample-time): the sampled loop writes a sample every {every} "
            f"period(s), every {every * Ts:g} s", UnusedSettingWarning, stacklevel=3)


def loads_not_inside(s: Scenario):
    """(component, true load, lower bound, upper bound) of each true load (Scenario.true_loads)
    not strictly inside its bounds (8), in the order Eu, Ev, Er; [] when all are inside."""
    L, b = s.true_loads(), s.bounds
    out = []
    for comp in ("Eu", "Ev", "Er"):
        val = getattr(L, f"tau_{comp}")
        lo, hi = getattr(b, f"tau_{comp}_min"), getattr(b, f"tau_{comp}_max")
        if not lo < val < hi:
            out.append((comp, val, lo, hi))
    return out


def check_work(s: Scenario):
    """Refuse a run whose work or memory, estimated before it starts, is beyond the caps
    (MAX_T_FINAL, MAX_PERIODS, MAX_WAVE_WORK): ParameterError naming the options and the
    numbers. Call after the ranges are checked."""
    so, c = s.solver, s.controller
    if c.sample_time is None:
        if so.t_final > MAX_T_FINAL:
            raise ParameterError(
                f"solver.t_final (--t-final) = {format_exact(so.t_final)} s exceeds the cap of "
                f"{MAX_T_FINAL:g} s of simulated time: at about 15 integrator steps per "
                f"simulated second that is {15 * so.t_final:.3g} steps; split the run or "
                "shorten it")
        return
    periods = so.t_final / c.sample_time
    if periods > MAX_PERIODS:
        raise ParameterError(
            f"solver.t_final / controller.sample_time (--t-final / --sample-time) = "
            f"{so.t_final:g} s / {c.sample_time:g} s gives {periods:.4g} controller periods, "
            f"more than the cap of {MAX_PERIODS:,}: they would take about "
            f"{format_bytes(periods * BYTES_PER_PERIOD)} of memory and about "
            f"{periods * 35e-6:.3g} s; raise --sample-time or shorten --t-final")
    if sea_active(s.sea) and s.sea.Hs > 0:
        work = periods * s.sea.components
        if work > MAX_WAVE_WORK:
            raise ParameterError(
                f"sea.components x controller periods (--t-final / --sample-time) = "
                f"{s.sea.components:,} x {periods:.4g} = {work:.4g}, more than the cap of "
                f"{MAX_WAVE_WORK:.3g}: about {work / 64 * 1e-3:.3g} s at 1 ms per period of 64 "
                f"components, and {format_bytes(8 * work)} for the load table; "
                "use fewer sea.components, a larger --sample-time or a shorter --t-final")


def check_controller(c: Controller, t_final):
    """controller.sample_time (None, or positive, finite and at most t_final), substeps (a
    whole number >= 1), delay (0 or 1): ParameterError naming the first that is not."""
    Ts, n = c.sample_time, c.substeps
    if Ts is not None:
        if isinstance(Ts, bool) or not isinstance(Ts, (int, float)) or not math.isfinite(Ts) \
                or Ts <= 0:
            raise ParameterError(f"controller.sample_time (--sample-time) must be a positive "
                                 f"finite number of seconds: got {Ts!r}")
        if Ts < TIME_RESOLUTION:     # 5e-324: T / Ts overflowed counting the periods
            raise ParameterError(f"controller.sample_time (--sample-time) must be at least "
                                 f"the time resolution {TIME_RESOLUTION:g} s: got {Ts!r} s")
        if Ts > t_final:
            raise ParameterError(f"controller.sample_time (--sample-time) = {Ts} s exceeds "
                                 f"solver.t_final (--t-final) = {t_final} s")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ParameterError(f"controller.substeps (--substeps) must be a whole number >= 1: "
                             f"got {n!r}")
    if isinstance(c.delay, bool) or not isinstance(c.delay, int) or c.delay not in (0, 1):
        raise ParameterError(f"controller.delay must be 0 or 1 (periods): got {c.delay!r}")


def _check_departures(s: Scenario):
    """[sensors], [actuators], [sea], [model_error]: each value in range and finite; a
    departure needs the sampled-data loop (and the sea the full model (1))."""
    def need(group, key, ok, cond):
        val = getattr(getattr(s, group), key)
        if isinstance(val, bool) or not isinstance(val, (int, float)) or math.isnan(val) \
                or not ok(val):
            raise ParameterError(f"{group}.{key} must be {cond}: got {val!r}")
    fin = math.isfinite

    for f in dataclasses.fields(Sensors):
        if f.name == "seed":
            continue
        if f.name.startswith("bias"):
            need("sensors", f.name, fin, "finite")
        elif f.name == "drift_tau":
            need("sensors", f.name, lambda v: fin(v) and v > 0, "positive and finite (s)")
        else:
            need("sensors", f.name, lambda v: fin(v) and v >= 0, ">= 0 and finite")
    for f in dataclasses.fields(Actuators):
        if f.name == "lag":
            # 0 < lag < 1e-9 s: CVODES' first step on (a - tau_a)/lag underflowed (lag
            # 1e-300: "t + h = t", the plant never moved, and the run said it was complete)
            need("actuators", "lag", lambda v: fin(v) and (v == 0 or v >= TIME_RESOLUTION),
                 f"0 (no lag) or at least the time resolution {TIME_RESOLUTION:g} s, and finite")
        else:
            need("actuators", f.name, lambda v: v > 0, "> 0 (inf: no limit)")
    sea = s.sea
    need("sea", "Hs", lambda v: fin(v) and v >= 0, ">= 0 and finite (m)")
    need("sea", "Tp", lambda v: fin(v) and v >= TIME_RESOLUTION,
         f"positive, at least the time resolution {TIME_RESOLUTION:g} s, and finite")
    need("sea", "gamma", lambda v: 1 <= v < GAMMA_MAX,
         f">= 1 and below {GAMMA_MAX:.4g} (JONSWAP's 1 - 0.287 ln(gamma) > 0)")
    if not isinstance(sea.spectrum, str) or sea.spectrum not in SPECTRA:
        raise ParameterError(f"sea.spectrum must be one of {SPECTRA}: got {sea.spectrum!r}")
    if isinstance(sea.components, bool) or not isinstance(sea.components, int) \
            or not 1 <= sea.components <= MAX_COMPONENTS:
        raise ParameterError(f"sea.components must be a whole number in [1, "
                             f"{MAX_COMPONENTS:,}] (each is a cosine in every evaluation of "
                             f"the plant): got {sea.components!r}")
    for key in ("wave_gain_x", "wave_gain_y", "wave_gain_n"):
        need("sea", key, fin, "finite")
    for key in ("current_sigma", "direction_sigma", "gust_sigma_x", "gust_sigma_y",
                "gust_sigma_n", "current_min"):
        need("sea", key, lambda v: fin(v) and v >= 0, ">= 0 and finite")
    for key in ("current_mu", "direction_mu", "gust_tau", "current_max", "direction_max"):
        need("sea", key, lambda v: fin(v) and v > 0, "positive and finite")
    if sea.current_min > sea.current_max:
        raise ParameterError(f"sea.current_min = {sea.current_min} exceeds sea.current_max = "
                             f"{sea.current_max} (m/s)")
    for f in dataclasses.fields(ModelError):
        need("model_error", f.name, lambda v: fin(v) and v > 0, "positive and finite")

    def small(v):
        return fin(v) and abs(v) <= MAX_MAGNITUDE
    for group in ("sensors", "actuators", "sea", "model_error"):
        # every number of a departure table at most MAX_MAGNITUDE, as every other parameter
        # (an actuator limit may also be inf: no limit); the seeds and counts are integers
        table = getattr(s, group)
        for f in dataclasses.fields(table):
            if f.name in ("seed", "components", "spectrum"):
                continue
            val = getattr(table, f.name)
            if group == "actuators" and f.name != "lag" and val == math.inf:
                continue
            need(group, f.name, small, f"finite and at most {MAX_MAGNITUDE:g} in magnitude"
                 + (" (inf: no limit)" if group == "actuators" and f.name != "lag" else ""))
    for group in ("sensors", "sea"):
        seed = getattr(s, group).seed
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= SEED_MAX:
            raise ParameterError(f"{group}.seed must be a whole number in [0, 2^63 - 1]: got "
                                 f"{seed!r}")
    active = departures_active(s)
    if active and s.controller.sample_time is None:
        raise ParameterError(f"[{', '.join(active)}] needs the sampled-data loop (noise and "
                             "limits act at each controller sample): set controller.sample_time "
                             "(--sample-time TS)")
    if s.controller.delay and active:
        raise ParameterError(f"[{', '.join(active)}] is not combined with controller.delay = "
                             f"{s.controller.delay}: use delay = 0")
    if sea_active(s.sea) and s.solver.plant != "full":
        raise ParameterError("[sea] acts on the full model (1): set solver.plant = 'full' "
                             "(--plant full)")


def sea_active(sea: Sea) -> bool:
    return bool(sea.Hs > 0 or sea.current_sigma > 0 or sea.direction_sigma > 0
                or sea.gust_sigma_x > 0 or sea.gust_sigma_y > 0 or sea.gust_sigma_n > 0)


def departure_values(s: Scenario):
    """The departures from the theory a run has: {"group.key": value} of every value that
    differs from its default in a table that changes the run (departures_active), e.g.
    {"actuators.tau_r_max": 20.0}."""
    out = {}
    for group in departures_active(s):
        cur = getattr(s, group)
        default = type(cur)()
        for f in dataclasses.fields(cur):
            v = getattr(cur, f.name)
            if v != getattr(default, f.name):
                out[f"{group}.{f.name}"] = v
    return out


def departures_active(s: Scenario):
    """The departure tables that change the run (a table at its defaults, or with zero noise,
    infinite limits, Hs = 0 and unit factors, changes nothing and is not listed)."""
    out = []
    if s.sensors != Sensors(seed=s.sensors.seed):
        out.append("sensors")
    if s.actuators != Actuators():
        out.append("actuators")
    if sea_active(s.sea):
        out.append("sea")
    if s.model_error != ModelError():
        out.append("model_error")
    return out


def _check_steps(name, steps, first_at_zero):
    times = [t for t, _ in steps]
    if first_at_zero and (not steps or times[0] != 0.0):
        raise ParameterError(f"{name} must start with a step at t = 0: got {steps}")
    if any(not math.isfinite(t) or t < 0 for t in times):
        raise ParameterError(f"{name} times must be finite and >= 0: got {times}")
    if any(b <= a for a, b in zip(times, times[1:])):
        raise ParameterError(f"{name} times must increase strictly: got {times}")


def _check_events(s):
    """Every segment of constant reference inputs (the run is cut at each switch) is longer
    than the time resolution: two switches 1e-13 s apart, or a switch just before t_final,
    are rejected (merge them into one)."""
    T, ref = s.solver.t_final, s.reference
    events = [(0.0, "t = 0"), (T, "solver.t_final")]
    events += [(t, "reference.tau_rd_steps") for t, _ in ref.tau_rd_steps if 0 < t < T]
    events += [(t, "reference.tau_ud_steps") for t, _ in ref.tau_ud_steps if 0 < t < T]
    events.sort()
    for (a, na), (b, nb) in zip(events, events[1:]):
        if 0 < b - a < TIME_RESOLUTION:
            raise ParameterError(
                f"{nb} at t = {b!r} s is {b - a:.3g} s after {na} at t = {a!r} s, less than "
                f"the time resolution {TIME_RESOLUTION:g} s: merge the two switches")


def is_real(x) -> bool:
    """A real number that is not a bool (NumPy's numbers included)."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def is_whole(x) -> bool:
    """An integer that is not a bool (NumPy's included)."""
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def _plain(value, like):
    """``value`` as a field holding ``like`` holds it: a NumPy or other real number as a
    Python float (or int where the field is a whole number), a sequence (a list, an array)
    as a tuple of such values; anything else as it is, for validate to judge."""
    if isinstance(value, bool) or isinstance(value, str):
        return value
    try:
        if isinstance(value, numbers.Integral) and (isinstance(like, int) and
                                                    not isinstance(like, bool) or like is None):
            return int(value)
        if isinstance(value, numbers.Real):
            try:
                return float(value)
            except OverflowError:   # an integer beyond the double range: validate names it
                return int(value)
    except TypeError:      # a number that is no quantity (np.timedelta64): validate names it
        return value
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return _plain(value.item(), like)
    if isinstance(like, tuple) and isinstance(value, (list, tuple, np.ndarray)):
        if type(value) is tuple and all(type(v) is float for v in value):
            return value             # already plain (a long schedule: no copy)
        if type(value) is tuple and all(type(v) is tuple and all(type(u) is float for u in v)
                                        for v in value):
            return value
        inner = like[0] if like else (0.0, 0.0)      # an empty schedule holds pairs
        return tuple(_plain(v, inner) for v in value)
    return value


def replaced_fields(group, current, changes: dict):
    """dataclasses.replace(current, **changes) with every key checked (an old name refused
    naming the new one, an unknown one naming the known ones) and every value plain
    (_plain)."""
    renamed(group, changes)
    known = {f.name for f in dataclasses.fields(current)}
    unknown = sorted(set(changes) - known)
    if unknown:
        raise ParameterError(f"{group}.{unknown[0]} is not a parameter; {group} has "
                             f"{', '.join(sorted(known))}")
    return dataclasses.replace(current, **{k: _plain(v, getattr(current, k))
                                           for k, v in changes.items()})


def renamed(group, fields):
    """Refuse the old name of a field (ParameterError naming the new one)."""
    for key in fields:
        if (group, key) in RENAMED_FIELDS:
            raise ParameterError(f"{group}.{key} is now {group}.{RENAMED_FIELDS[group, key]}")


def paper(**solver):
    """The preset 'paper': the Section 6 experiment exactly as printed (output feedback, the
    paper's gains); ``odin sim --preset paper`` and scenarios/section6.toml. Keywords set
    fields of [solver] (``paper(t_final=10)``)."""
    return Scenario().replace(solver=solver)


# A gain set that satisfies (47) and brings every tracking error below 1e-3 within 60 s.
# K2 is the force that corrects the velocity error: with the paper's K2 = I (at most 1 N against
# d_l = 468 kg/s) the position error decays with a time constant of ~1000 s; K2 = 600 I makes
# it ~3 s. Chosen by simulation (docs in README).
FAST_GAINS = Gains(k11=0.5, k12=0.5, k21=600.0, k22=600.0, k3=4.0, k4=8.0)


def fast(**solver):
    """The preset 'fast': the paper's experiment with K2 = 600 I (FAST_GAINS); keywords
    set fields of [solver]."""
    return Scenario(gains=FAST_GAINS).replace(solver=solver)


PRESETS = {"paper": paper, "fast": fast}   # the CLI's --preset names are these functions


def __getattr__(name):
    """The old spelling of a preset, refused naming the new one."""
    if name == "section6":
        raise AttributeError("odin.params.section6 is now odin.params.paper, the name of the "
                             "preset on the command line (--preset paper)")
    raise AttributeError(f"module 'odin.params' has no attribute {name!r}")
