r"""Discrete observers on a controller or a PLC: C99 and IEC 61131-3 Structured Text export.

One intermediate description, :func:`describe` → :class:`~drake_pio.export.ir.Program`
(the discrete update as constant tables + the step program), feeds both back ends, so the C
and the Structured Text cannot drift (docs/decisions/export.md).

* :func:`export_c` → ``{"<prefix>.h": ..., "<prefix>.c": ...}``
* :func:`export_structured_text` → one ``FUNCTION_BLOCK``

Supported: a discrete :class:`~drake_pio.systems.observers.PIObserver` (either
``measurement_policy``, any discrete design); a discrete Advanced PI-Observer with any
criterion (``"thesis"`` (2.41), ``"log"``, ``"innovation"``, ``"predicted_mse"`` with a
``noise_window`` of at most :data:`~drake_pio.export.programs.MAX_NOISE_WINDOW` samples) and
``reseed="accepted"``; the virtual position sensor
:class:`~drake_pio.systems.hydraulic.VirtualPositionSensor` of §4.2 with its reset rules
(inputs ``u = [Q_A, Q_B, u_v]``, ``y = [p_A, p_B]``; the further output
``<prefix>_position`` / ``position``; docs/decisions/export.md).

Semantics of the exported step: after ``<prefix>_step(s, u, y)`` with the samples
``u(k), y(k)``, ``<prefix>_estimate(s)`` equals the Drake system's estimate after its periodic
discrete update at ``t_k`` — ``observer.get_estimate(context)`` for a PI-Observer, i.e. the
values its ``estimated_state`` / ``estimated_disturbance`` ports show on ``(t_k, t_{k+1}]``.
"""

from __future__ import annotations

from .c import generate_c
from .ir import Program
from .programs import (advanced_observer_program, default_estimate, pi_observer_program,
                       virtual_sensor_program)
from .structured_text import generate_structured_text

__all__ = ["describe", "export_c", "export_structured_text", "Program"]


def _is_advanced(observer) -> bool:
    return all(hasattr(observer, a) for a in ("parameters", "lattice", "gain_grid", "model"))


def _is_virtual_sensor(observer) -> bool:
    return all(hasattr(observer, a) for a in ("observer", "rules", "period",
                                               "get_estimated_position_output_port"))


def _measurement_policy(observer) -> str:
    policy = getattr(observer, "measurement_policy", None)
    if policy is not None:
        return policy
    # The guard's port exists exactly with the "hold" policy.
    return "hold" if observer.HasOutputPort("measurement_valid") else "trust"


def describe(observer, *, design_parameter: float | None = None) -> Program:
    """The export description of a discrete observer.

    Parameters
    ----------
    observer : PIObserver, AdvancedPIObserver or VirtualPositionSensor
        A discrete one (``time_period > 0``).
    design_parameter : float, optional
        PI-Observer only: the q to report from ``<prefix>_design_parameter`` / ``q``; default
        ``observer.gain.q`` when the observer carries its gain
        (:func:`~drake_pio.systems.observers.make_pi_observer_from_q`), else 0 (unknown).

    Raises
    ------
    TypeError
        Not an observer this module can export.
    ValueError
        A continuous observer; an Advanced PI-Observer with ``reseed="own"`` or a
        predicted-MSE ``noise_window`` above ``MAX_NOISE_WINDOW``.
    """
    name = observer.get_name() if hasattr(observer, "get_name") else type(observer).__name__
    if _is_virtual_sensor(observer):
        return virtual_sensor_program(observer)
    if _is_advanced(observer):
        params = observer.parameters
        if not params.time_period > 0:
            raise ValueError(f"{name}: only a discrete Advanced PI-Observer can be exported "
                             f"(time_period > 0), got time_period = {params.time_period:g}")
        return advanced_observer_program(observer)
    discrete = getattr(observer, "discrete", None)
    if not hasattr(observer, "time_period") or not hasattr(observer, "model"):
        raise TypeError(f"export needs a discrete PIObserver, AdvancedPIObserver or "
                        f"VirtualPositionSensor, got {type(observer).__name__}")
    if discrete is None or not observer.time_period > 0:
        raise ValueError(f"{name}: only a discrete observer can be exported (time_period > 0), "
                         f"got time_period = {observer.time_period:g}")
    model = observer.model
    if design_parameter is None:
        gain = getattr(observer, "gain", None)
        design_parameter = float(gain.q) if gain is not None else 0.0
    z0 = default_estimate(observer)
    kind = getattr(discrete, "method", None) or "given matrices"
    return pi_observer_program(discrete, model.n, model.r, initial_estimate=z0,
                               measurement_policy=_measurement_policy(observer),
                               design_parameter=float(design_parameter),
                               title=f"discrete PI-Observer '{name}', T = {discrete.period:g} s, "
                                     f"design: {kind}")


def export_c(observer, prefix: str = "pio", *, real: str = "double",
             design_parameter: float | None = None) -> dict:
    """C99 source of a discrete observer: ``{"<prefix>.h": str, "<prefix>.c": str}``.

    Interface (``PIO``/``pio`` replaced by ``prefix``)::

        #define PIO_NU / PIO_NY / PIO_NZ      inputs, measurements, estimate size
        typedef struct {...} pio_state;
        void pio_init(pio_state *s);
        void pio_step(pio_state *s, const pio_real u[PIO_NU], const pio_real y[PIO_NY]);
        const pio_real *pio_estimate(const pio_state *s);     [x_hat; d_hat]
        double pio_design_parameter(const pio_state *s);      q in use
        double pio_position(const pio_state *s);              virtual sensor: z_0 (m)
        double pio_rejected_samples(const pio_state *s);      virtual sensor: rejected samples

    ``pio_real`` is ``real`` (``double`` gives exactly the signatures above with ``double``).
    With ``PIO_NU = 0`` the ``u`` parameter is a pointer that is never read (C has no
    zero-length arrays).  No dynamic memory; only ``<math.h>`` (``isfinite``).

    Parameters
    ----------
    observer : PIObserver or AdvancedPIObserver
        Discrete (see :func:`describe`).
    prefix : str
        C identifier replacing ``pio`` (upper-cased in the macros).
    real : {"double", "float"}
        Arithmetic and storage type.  ``"float"`` rounds the constant tables to single
        precision; measure its error before use (the (4.10) matrices at high q have
        entries of very different sizes).
    design_parameter : float, optional
        As :func:`describe`.
    """
    return generate_c(describe(observer, design_parameter=design_parameter), prefix, real)


def export_structured_text(observer, name: str = "PIO", *,
                           design_parameter: float | None = None) -> str:
    """IEC 61131-3 ``FUNCTION_BLOCK`` of a discrete observer, from the same description as C.

    Inputs ``u`` (absent without known inputs), ``y``; outputs ``x_hat``, ``d_hat``, ``q``;
    the tables as ``VAR CONSTANT`` arrays; reals as ``LREAL``.  Call the block once per
    sample; afterwards its outputs are the estimate described in :func:`describe`.
    """
    return generate_structured_text(describe(observer, design_parameter=design_parameter), name)
