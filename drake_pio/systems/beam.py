r"""The elastic FEM beam with a one-sided contact at its tip — thesis §2.5, (2.43)–(2.46).

A cantilever of ``n_elements`` Euler–Bernoulli elements (thesis: 5 of 98 mm, 125 mm²),
clamped at node 0, with consistent mass matrices; the states (2.45) are

.. math::  x = [z_1\ \theta_1\ \dots\ z_5\ \theta_5\ \dot z_1\ \dot\theta_1\ \dots\ \dot z_5\ \dot\theta_5]^T,

and the plant (2.43)–(2.44) is

.. math::  \dot x = A x + B u + e_{19}\, d(x),\qquad y = C x,\qquad
           A = \begin{bmatrix}0 & I\\ -M^{-1}K & -M^{-1}D\end{bmatrix},\quad D = \xi K .

**Units.** The plant is in mm, s, t (tonne) and N, so stiffness is N/mm, mass t and the
contact law (2.46) is read as the thesis prints it, in mm: ``x9`` (the tip displacement z5)
in mm, ``d`` in mm/s², added to the velocity row of z5 (state 19, 1-based).

**The observer's unit convention (docs/decisions/thesis.md §5).** The observer's design model (see
:func:`beam_model`) keeps displacements and ``y`` in mm but measures ``d`` in **m/s²**, i.e.
``N = 1000 e_19``. q weights ``d²`` against ``y²``, so this choice sets what a value of q
means; only under it do the thesis's q (1e10, 1e14, 1e16) behave as the thesis describes.
The plant's ``contact_disturbance`` output is therefore given in m/s² too, the quantity that
``d_hat`` estimates.

Material and section are not given in the thesis (docs/decisions/thesis.md §5): steel, E = 210 GPa,
ρ = 7850 kg/m³, a 25 mm × 5 mm strip bending about its weak axis (I = 260.4 mm⁴). The
damping ``D = ξK`` (Rayleigh, stiffness-proportional) uses ξ = 1e-4 s by default: light
damping, ζ_i = ξ ω_i / 2 = 0.55 % in the first mode (17.4 Hz) and 3.4 % in the second;
the higher FEM modes are over-damped (the plant is stiff: eigenvalues to about -2e5 1/s),
which is what stiffness-proportional damping does.

This module holds one place per equation: the FEM matrices (:func:`beam_model`, pure
numpy, used for the observer design and for the plant) and the contact law
(:func:`contact_acceleration`, written for every Drake scalar type, used by the plant and
the tests).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pydrake.math as dm
import scipy.linalg as sla
from pydrake.symbolic import Expression, MakeVectorContinuousVariable
from pydrake.systems.framework import BasicVector_, Diagram, DiagramBuilder, LeafSystem_
from pydrake.systems.primitives import (Demultiplexer, Integrator, MatrixGain, Multiplexer,
                                        SymbolicVectorSystem)

from .._validation import all_finite, as_matrix, check_fields, param
from ..errors import NonFiniteError
from .conventions import (ALL_SCALAR_TYPES, define_template_system, document_template_constructor,
                          own_context, system_ports)
from .naming import apply_name, system_label
from .scalar import ite

#: mm/s² per m/s²: the plant's contact acceleration (mm/s²) over the observer's d (m/s²).
DISTURBANCE_SCALE = 1000.0

#: The cantilever's eigenvalue roots β_i L of cos βL cosh βL = -1 (first four modes).
CANTILEVER_BETA_L = (1.8751040687119611, 4.6940911329741746, 7.8547574382376126,
                     10.995540734875467)


@dataclass
class BeamParameters:
    """FEM beam parameters (thesis §2.5.1; material and section: docs/decisions/thesis.md §5).

    Attributes
    ----------
    n_elements : int
        Number of Euler–Bernoulli elements (thesis: 5). The state has ``4 n_elements`` entries.
    element_length : float
        mm (thesis: 98 mm).
    width, thickness : float
        mm; the strip bends about its weak axis, ``I = width thickness³ / 12``.
        25 × 5 mm gives the thesis's 125 mm².
    youngs_modulus : float
        N/mm² (= MPa); steel 210 GPa.
    density : float
        t/mm³; steel 7850 kg/m³ = 7.85e-9 t/mm³.
    damping_xi : float
        s; Rayleigh stiffness-proportional damping ``D = ξ K``.
    """

    n_elements: int = param(5, "-", "§2.5.1 (five elements)", kind=int, low=1)
    element_length: float = param(98.0, "mm", "§2.5.1 (98 mm)", low=0.0, low_open=True)
    width: float = param(25.0, "mm", "assumed (25 x 5 mm: the 125 mm^2 of §2.5.1)", low=0.0,
                         low_open=True)
    thickness: float = param(5.0, "mm", "assumed (25 x 5 mm: the 125 mm^2 of §2.5.1)", low=0.0,
                             low_open=True)
    youngs_modulus: float = param(210e3, "N/mm^2", "assumed (steel)", low=0.0, low_open=True)
    density: float = param(7.85e-9, "t/mm^3", "assumed (steel)", low=0.0, low_open=True)
    damping_xi: float = param(1e-4, "s", "assumed (Rayleigh D = xi K)", low=0.0)

    def validate(self) -> "BeamParameters":
        """Check every field against its declaration (docs/decisions/parameters.md); return ``self``."""
        return check_fields(self, "BeamParameters.")

    @property
    def area(self) -> float:
        """Cross-section, mm²."""
        return self.width * self.thickness

    @property
    def second_moment(self) -> float:
        """Second moment of area about the weak axis, mm⁴."""
        return self.width * self.thickness ** 3 / 12.0

    @property
    def length(self) -> float:
        """Total length, mm."""
        return self.n_elements * self.element_length


@dataclass
class ContactParameters:
    r"""The one-sided tip contact (2.46), optionally hysteretic (the test rig's stand-in).

    .. math::  d = \begin{cases} -k\,(x_9 - g + o)^2 \max(0,\ 1 + c\,\dot x_9) & x_9 \ge g\\
                                  0 & x_9 < g\end{cases}\qquad [\mathrm{mm/s^2}]

    With ``c = 0`` this is the thesis's (2.46): ``k = 3.8e6``, ``g = 1 mm``, ``o = 5e-4 mm``.
    With ``c > 0`` it is a Hunt–Crossley law: the force is larger while the tip moves into
    the contact than on the way out, so force against penetration is a hysteresis loop and
    each impact dissipates energy. No rig data are available (docs/decisions/thesis.md §5); this stands in for
    the rig's elastic-plastic contact (§2.5.2: contact at ``x9 ≥ 2.15``). It has no plastic
    memory (no permanent set), which keeps the plant free of resets.

    Attributes
    ----------
    gap : float
        mm, the tip displacement at which contact starts.
    stiffness : float
        1/(mm s²).
    offset : float
        mm.
    hysteresis : float
        s/mm, the Hunt–Crossley coefficient ``c`` (0: the thesis's elastic law).
    """

    gap: float = param(1.0, "mm", "g of (2.46)")
    stiffness: float = param(3.8e6, "1/(mm s^2)", "k of (2.46)", low=0.0)
    offset: float = param(5e-4, "mm", "o of (2.46)", low=0.0)
    hysteresis: float = param(0.0, "s/mm", "assumed (0: the elastic law (2.46))", low=0.0)

    def validate(self) -> "ContactParameters":
        """Check every field against its declaration (docs/decisions/parameters.md); return ``self``."""
        return check_fields(self, "ContactParameters.")


def contact_acceleration(x9, v9, contact: ContactParameters):
    """The contact acceleration ``d`` on node 5 in mm/s² — (2.46) (see :class:`ContactParameters`).

    Parameters
    ----------
    x9 : float, AutoDiffXd or Expression
        Tip displacement z5, mm.
    v9 : same type
        Tip velocity, mm/s (used only when ``contact.hysteresis > 0``).
    contact : ContactParameters

    Returns
    -------
    The same scalar type as ``x9``: ``d ≤ 0`` in mm/s² (it pushes the tip back).
    """
    penetration = x9 - contact.gap + contact.offset
    force = -contact.stiffness * penetration * penetration
    if contact.hysteresis > 0.0:
        force = force * dm.max(0.0, 1.0 + contact.hysteresis * v9)
    return ite(x9 >= contact.gap, force, 0.0 * x9)


def _element_matrices(p: BeamParameters) -> tuple[np.ndarray, np.ndarray]:
    """Euler–Bernoulli element stiffness and consistent mass (DOFs w1, θ1, w2, θ2)."""
    l = p.element_length
    EI = p.youngs_modulus * p.second_moment
    k = EI / l ** 3 * np.array([[12, 6 * l, -12, 6 * l],
                                [6 * l, 4 * l * l, -6 * l, 2 * l * l],
                                [-12, -6 * l, 12, -6 * l],
                                [6 * l, 2 * l * l, -6 * l, 4 * l * l]])
    m = p.density * p.area * l / 420.0 * np.array([[156, 22 * l, 54, -13 * l],
                                                   [22 * l, 4 * l * l, 13 * l, -3 * l * l],
                                                   [54, 13 * l, 156, -22 * l],
                                                   [-13 * l, -3 * l * l, -22 * l, 4 * l * l]])
    return k, m


@dataclass(frozen=True)
class BeamModel:
    r"""The beam's matrices in the plant's units and the observer's design model.

    Attributes
    ----------
    M, K, D : ndarray, (2n_e, 2n_e)
        Mass (t, t·mm²), stiffness (N/mm, N, N·mm) and damping ``ξK`` of the clamped beam.
    A : ndarray, (4n_e, 4n_e)
        ``[0 I; -M^-1 K, -M^-1 D]``.
    B : ndarray, (4n_e, 1)
        Known input: ``excitation="tip_force"`` → a transverse force on the tip node in N,
        ``B = [0; M^-1 e_z5]``; ``excitation="disturbance_channel"`` → ``B = N`` (§2.5.2),
        the input an acceleration in m/s².
    C : ndarray, (m, 4n_e)
        Measured states (``outputs``, 1-based).
    N : ndarray, (4n_e, 1)
        The observer's unknown-input column, ``1000 e_{19}``: ``d`` in m/s² (docs/decisions/thesis.md §5).
    N_plant : ndarray, (4n_e, 1)
        ``e_{19}``: the plant's contact acceleration in mm/s².
    natural_frequencies : ndarray
        Undamped ω_i of ``(K, M)``, rad/s, ascending.
    parameters : BeamParameters
    outputs : tuple of int
        1-based measured state indices.
    """

    M: np.ndarray
    K: np.ndarray
    D: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    N: np.ndarray
    N_plant: np.ndarray
    natural_frequencies: np.ndarray
    parameters: BeamParameters = field(repr=False)
    outputs: tuple = (3, 7)

    @property
    def tip_index(self) -> int:
        """0-based index of the tip displacement z5 in the state (x9 → 8)."""
        return 2 * self.parameters.n_elements - 2

    @property
    def tip_velocity_index(self) -> int:
        """0-based index of the tip velocity (state 19, 1-based → 18)."""
        return 4 * self.parameters.n_elements - 2


def beam_model(parameters: BeamParameters | None = None, *, outputs=(3, 7),
               excitation: str = "tip_force") -> BeamModel:
    """Assemble the clamped FEM beam (2.43)–(2.45) (pure numpy).

    Parameters
    ----------
    parameters : BeamParameters, optional
    outputs : sequence of int
        1-based measured states; thesis §2.5.1: ``(3, 7)``; test rig §2.5.2: ``(7, 9)``.
    excitation : {"tip_force", "disturbance_channel"}
        How the known input enters (see :class:`BeamModel`).

    Returns
    -------
    BeamModel

    Raises
    ------
    ValueError
        Bad parameters, outputs out of range, unknown excitation.
    """
    p = (parameters or BeamParameters()).validate()
    ne = p.n_elements
    ndof = 2 * (ne + 1)
    k, m = _element_matrices(p)
    Kg = np.zeros((ndof, ndof))
    Mg = np.zeros((ndof, ndof))
    for e in range(ne):
        s = slice(2 * e, 2 * e + 4)
        Kg[s, s] += k
        Mg[s, s] += m
    K, M = Kg[2:, 2:], Mg[2:, 2:]          # clamp node 0 (w = θ = 0)
    D = p.damping_xi * K
    nq = 2 * ne
    nx = 2 * nq
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((nq, nq)), np.eye(nq)], [-Minv @ K, -Minv @ D]])
    tip_vel = nx - 2
    N_plant = np.zeros((nx, 1))
    N_plant[tip_vel, 0] = 1.0
    if excitation == "tip_force":
        f = np.zeros(nq)
        f[nq - 2] = 1.0
        B = np.concatenate([np.zeros(nq), Minv @ f])[:, None]
    elif excitation == "disturbance_channel":
        B = DISTURBANCE_SCALE * N_plant
    else:
        raise ValueError(f"beam_model: excitation must be 'tip_force' or 'disturbance_channel', "
                         f"got {excitation!r}")
    outs = tuple(int(i) for i in outputs)
    if not outs or any(i < 1 or i > nx for i in outs) or len(set(outs)) != len(outs):
        raise ValueError(f"beam_model: outputs must be distinct 1-based state indices in [1, {nx}], "
                         f"got {tuple(outputs)}")
    C = np.zeros((len(outs), nx))
    for row, i in enumerate(outs):
        C[row, i - 1] = 1.0
    w = np.sqrt(np.abs(sla.eigh(K, M, eigvals_only=True)))
    return BeamModel(M=M, K=K, D=D, A=A, B=B, C=C, N=DISTURBANCE_SCALE * N_plant,
                     N_plant=N_plant, natural_frequencies=np.sort(w), parameters=p, outputs=outs)


def cantilever_natural_frequencies(parameters: BeamParameters | None = None, modes: int = 2) -> np.ndarray:
    r"""Analytical Euler–Bernoulli cantilever ω_i = (β_i L)² sqrt(EI / (ρ A L⁴)), rad/s."""
    p = (parameters or BeamParameters()).validate()
    if not 1 <= modes <= len(CANTILEVER_BETA_L):
        raise ValueError(f"modes must be in [1, {len(CANTILEVER_BETA_L)}], got {modes}")
    c = np.sqrt(p.youngs_modulus * p.second_moment / (p.density * p.area * p.length ** 4))
    return np.array(CANTILEVER_BETA_L[:modes]) ** 2 * c


@define_template_system("ElasticBeam_")
def ElasticBeam_(T):
    @system_ports(
        inputs=("excitation",),
        outputs=("state", "measured_output", "contact_disturbance"),
        name="ElasticBeam",
        aliases=("measured_output",),
    )
    class Impl(LeafSystem_[T]):
        r"""The FEM beam plant with its tip contact (2.43)–(2.46), for float, AutoDiffXd, Expression.

        .. math::  \dot x = A x + B u + e_{19}\, d(x_9, \dot x_9),\quad y = C x

        .. pydrake_system:: @system_ports

        ``excitation``: the known input ``u`` (N at the tip, or m/s² when ``B = N``);
        ``state``: x (mm, rad, mm/s, rad/s); ``measured_output``: ``C x`` in mm, noise-free;
        ``contact_disturbance``: the true ``d`` in the **observer's** units, m/s²
        (= (2.46) / 1000). No output has direct feedthrough.

        Parameters
        ----------
        model : BeamModel
            From :func:`beam_model` (its ``A`` carries the plant's, i.e. the *real*, ξ).
        contact : ContactParameters, optional
            Default: (2.46).
        name : str, optional
            System name; ``None`` (default) leaves Drake's unique default
            (docs/decisions/drake-conventions.md).

        Raises
        ------
        TypeError
            ``model`` is not a BeamModel.
        NonFiniteError
            (float scalar) when the state or derivative becomes NaN/inf, naming t and x.
        """

        #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
        scalar_types = ALL_SCALAR_TYPES

        def _construct(self, model=None, contact=None, *, name=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            label = apply_name(self, name, "ElasticBeam")
            if not isinstance(model, BeamModel):
                raise TypeError(f"{label}: model must be a BeamModel (from beam_model), "
                                f"got {type(model).__name__}")
            contact = ContactParameters() if contact is None else contact
            if not isinstance(contact, ContactParameters):
                raise TypeError(f"{label}: contact must be a ContactParameters, "
                                f"got {type(contact).__name__}")
            self.model = model
            self.contact = replace(contact).validate()
            nx = model.A.shape[0]
            self._nx = nx
            self._tip = model.tip_index
            self._tip_vel = model.tip_velocity_index
            self._A = model.A
            self._B = model.B
            self._C = model.C
            self.DeclareContinuousState(nx)
            self._u_port = self.DeclareVectorInputPort("excitation", model.B.shape[1])
            self._x_port = self.DeclareVectorOutputPort(
                "state", BasicVector_[T](nx), self._calc_state,
                prerequisites_of_calc={self.xc_ticket()})
            self._y_port = self.DeclareVectorOutputPort(
                "measured_output", BasicVector_[T](model.C.shape[0]), self._calc_y,
                prerequisites_of_calc={self.xc_ticket()})
            self._d_port = self.DeclareVectorOutputPort(
                "contact_disturbance", BasicVector_[T](1), self._calc_d,
                prerequisites_of_calc={self.xc_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.model, other.contact, converter=converter)

        def _x(self, context):
            return context.get_continuous_state_vector().CopyToVector()

        def _contact(self, x):
            return contact_acceleration(x[self._tip], x[self._tip_vel], self.contact)

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = self._x(context)
            u = self._u_port.Eval(context)
            xdot = self._A @ x + self._B @ u
            xdot[self._tip_vel] = xdot[self._tip_vel] + self._contact(x)
            if xdot.dtype == float and not all_finite(xdot):
                raise NonFiniteError(f"{system_label(self)}: non-finite derivative at t = "
                                     f"{context.get_time():.6g} s; x = {x}, u = {u}")
            derivatives.get_mutable_vector().SetFromVector(xdot)

        def _calc_state(self, context, output):
            output.SetFromVector(self._x(context))

        def _calc_y(self, context, output):
            output.SetFromVector(self._C @ self._x(context))

        def _calc_d(self, context, output):
            x = self._x(context)
            output.SetFromVector(np.array([self._contact(x) / DISTURBANCE_SCALE]))

        def set_initial_state(self, context, x0):
            """Set ``x(0)`` (20 entries) in this system's context."""
            x0 = as_matrix("beam x0", x0, rows=self._nx, cols=1,
                           rows_meaning="beam states").reshape(-1)
            context.SetContinuousState(x0)

    return Impl


ElasticBeam = ElasticBeam_[None]
"""Float instantiation of :class:`ElasticBeam_` (``ElasticBeam(model, contact, name=None)``)."""
document_template_constructor(ElasticBeam_)


@system_ports(
    inputs=("excitation",),
    outputs=("state", "measured_output", "contact_disturbance"),
    aliases=("measured_output",),
)
class ElasticBeamNative(Diagram):
    r"""The beam (2.43)–(2.46) of :class:`ElasticBeam_`, evaluated in C++ (the builders' default).

    .. math::  \dot x = A x + B u + e_{19}\, d(x_9, \dot x_9),\quad y = C x

    .. pydrake_system:: @system_ports

    Same constructor, ports, units and :meth:`set_initial_state` as :class:`ElasticBeam_`, and
    its 20 states in the same order (2.45), held by three Drake systems added in that order:
    an ``Integrator`` of the states before the tip displacement ``x_9``, a
    ``SymbolicVectorSystem`` of ``x_9`` alone (``dx_9/dt = x_19``, its output
    ``[x_9, d, d / 1000]`` with the contact law written by :func:`contact_acceleration` itself
    on symbolic variables, so the law stays written once), and an ``Integrator`` of the states
    after it.  One ``MatrixGain`` of ``[x; u; d]`` gives the rates of the two integrators: a
    kinematic row (``dq/dt = v``, one entry 1 on a state) selects that state, the others are
    the rows of ``A x + B u``, and the tip velocity's row adds ``d`` (2.44).  The symbolic
    system's environment holds two variables instead of the 30 of a system holding all the
    states; its derivatives and outputs are bit-identical to that one's, with a fifth fewer
    instructions on the beam scenario (docs/decisions/benchmarks.md).  The same random draws
    when seeded: none of the three draws from the generator (a ``LinearSystem`` would draw its
    own random initial state and so shift every noise source seeded after it;
    docs/decisions/reproduce-speed.md).  It does not raise ``NonFiniteError`` itself: a
    non-finite input reaches the state, which :func:`~drake_pio.simulation.run_simulation`
    checks after every step.

    Parameters
    ----------
    model, contact, name
        As :class:`ElasticBeam_`.

    Raises
    ------
    TypeError
        As :class:`ElasticBeam_`.
    ValueError
        A model whose tip-displacement row of ``A`` is not ``dx_9/dt = x_19``.
    """

    #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
    scalar_types = ALL_SCALAR_TYPES

    def __init__(self, model=None, contact=None, *, name=None):
        """Constructor of ElasticBeamNative; its parameters are listed in help(ElasticBeamNative)."""
        Diagram.__init__(self)
        reference = ElasticBeam(model, contact, name=name or "ElasticBeamNative")   # validates both
        apply_name(self, name, "ElasticBeamNative")
        self.model, self.contact = reference.model, reference.contact
        nx, p = model.A.shape[0], model.B.shape[1]
        self._nx = nx
        tip, tv = model.tip_index, model.tip_velocity_index
        n_before, n_after = tip, nx - tip - 1
        M = np.hstack([model.A, model.B])                      # the rates A x + B u of [x; u]
        kinematic = {}                                         # row -> the state it equals
        for i in range(nx):
            (cols,) = np.nonzero(M[i])
            if cols.size == 1 and cols[0] < nx and M[i, cols[0]] == 1.0:
                kinematic[i] = int(cols[0])
        if kinematic.get(tip) != tv:
            raise ValueError(f"ElasticBeamNative: the tip displacement's row {tip} of A must be "
                             f"d/dt x[{tip}] = x[{tv}], got A[{tip}] = {M[tip].tolist()}")
        b = DiagramBuilder()
        # Added in this order, the three hold the states in the order (2.45).
        before = b.AddNamedSystem("states_before_tip", Integrator(n_before)) if n_before else None
        z, v = MakeVectorContinuousVariable(1, "z")[0], MakeVectorContinuousVariable(1, "v")[0]
        d = contact_acceleration(z, v, self.contact)
        tip_system = b.AddNamedSystem("tip_and_contact_law", SymbolicVectorSystem(
            state=[z], input=[v], dynamics=[Expression(v)], output=[z, d, d / DISTURBANCE_SCALE]))
        after = b.AddNamedSystem("states_after_tip", Integrator(n_after))
        tip_out = b.AddNamedSystem("z_d_d_scaled", Demultiplexer([1, 1, 1]))
        b.Connect(tip_system.get_output_port(), tip_out.get_input_port())
        head = [before] if before is not None else []
        integrators = head + [after]
        parts = head + [tip_out, after]                              # x in the order (2.45)
        state = b.AddNamedSystem("x", Multiplexer([part.get_output_port(0).size()
                                                   for part in parts]))
        for i, part in enumerate(parts):
            b.Connect(part.get_output_port(0), state.get_input_port(i))
        # The rates of all states but the tip's: one gain of [x; u; d].  A kinematic row selects
        # its state; the tip velocity's row adds d (2.44) after A x + B u.
        S = np.zeros((nx - 1, nx + p + 1))
        for r, i in enumerate(i for i in range(nx) if i != tip):
            if i in kinematic:
                S[r, kinematic[i]] = 1.0
            else:
                S[r, :nx + p] = M[i]
            S[r, nx + p] = float(i == tv)
        rates_in = b.AddNamedSystem("x_u_d", Multiplexer([nx, p, 1]))
        b.Connect(state.get_output_port(), rates_in.get_input_port(0))
        b.Connect(tip_out.get_output_port(1), rates_in.get_input_port(2))
        rates = b.AddNamedSystem("rates", MatrixGain(S))
        b.Connect(rates_in.get_output_port(), rates.get_input_port())
        rates_split = b.AddNamedSystem("rates_split", Demultiplexer(
            [integrator.get_input_port().size() for integrator in integrators]))
        b.Connect(rates.get_output_port(), rates_split.get_input_port())
        for i, integrator in enumerate(integrators):
            b.Connect(rates_split.get_output_port(i), integrator.get_input_port())
        select_v = np.zeros((1, n_after))
        select_v[0, tv - tip - 1] = 1.0
        tip_velocity = b.AddNamedSystem("tip_velocity", MatrixGain(select_v))
        b.Connect(after.get_output_port(), tip_velocity.get_input_port())
        b.Connect(tip_velocity.get_output_port(), tip_system.get_input_port())
        measured = b.AddNamedSystem("C_x", MatrixGain(model.C))
        b.Connect(state.get_output_port(), measured.get_input_port())
        b.ExportInput(rates_in.get_input_port(1), "excitation")
        b.ExportOutput(state.get_output_port(), "state")
        b.ExportOutput(measured.get_output_port(), "measured_output")
        b.ExportOutput(tip_out.get_output_port(2), "contact_disturbance")
        b.BuildInto(self)

    def set_initial_state(self, context, x0):
        """Set ``x(0)`` (20 entries) in ``context`` (this system's or its root diagram's)."""
        x0 = as_matrix("beam x0", x0, rows=self._nx, cols=1, rows_meaning="beam states").reshape(-1)
        own_context(self, context, mutable=True).SetContinuousState(x0)


__all__ = ["BeamParameters", "ContactParameters", "BeamModel", "beam_model", "contact_acceleration",
           "cantilever_natural_frequencies", "ElasticBeam", "ElasticBeam_", "ElasticBeamNative",
           "DISTURBANCE_SCALE"]
