"""Position control without a position sensor: the PI-Observer virtual sensor of thesis §4.2 (Figs. 4.7–4.10).

Two closed loops on the full nonlinear cylinder (4.1) (:class:`~drake_pio.systems.hydraulic.HydraulicCylinder`,
Table 4.1, friction, end stops), simulated side by side in one diagram:

* **measured loop** — a P position controller on the *measured* position; a virtual sensor
  watches it (position estimation only, Figs. 4.7–4.8);
* **virtual loop** — the same P controller closed on the *virtual* position (Figs. 4.9–4.10).

Each loop is a PLC at ``T = 10 ms``: ``u(k) = sat(K_p (r(k) - x_fb(k)), ±1)`` held over the
period, through the dead-zone inverse (:class:`~drake_pio.systems.hydraulic.ValveInverse`) to
the valve voltage and the valve (:class:`~drake_pio.systems.hydraulic.ProportionalValve`).  The
virtual sensor (:class:`~drake_pio.systems.hydraulic.VirtualPositionSensor`) gets the
measured pressures and the flows of :class:`~drake_pio.systems.hydraulic.ValveFlowModel`
(the full model's valve law at the measured pressures and the commanded voltage — the valve's
lookup tables, Figs. 4.5–4.6, are not available).  Because Drake updates all discrete systems
of one sample together, the virtual loop's controller reads the sensor's estimate of the
previous sample (one period of extra delay; the measured loop samples the plant directly).

The reference is a sequence of steps; by default it drives the piston twice into an end stop
(to ``0.52 m`` and ``-0.02 m``, beyond the stroke) so that the reset rules of §4.2.2 act, as
the thesis's use of the "attachment points" intends.  Control errors are taken against the
reference clipped to the stroke.

Run: ``drake-pio run diagrams/virtual_sensor.yaml`` (and ``virtual_sensor_noisy.yaml``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer, Saturation, ZeroOrderHold

from .._validation import as_real, as_vector
from ..plotting import new_figure, save_figure
from ..signals import add_piecewise_constant
from ..simulation import SimulatorSettings, add_logger, add_measurement_noise, log_arrays, run_simulation
from ..systems.hydraulic import (EndStopParameters, FrictionParameters, HydraulicCylinder,
                                 HydraulicCylinderParameters, PassiveCylinderParameters,
                                 ProportionalValve, ValveInverse, rest_state)
from ..systems.hydraulic import (ResetRules, ValveFlowModel, VirtualPositionSensor,
                                 VirtualSensorDesign, compare_with_printed, design_virtual_sensor)
from .base import ScenarioResult, register_scenario, rms, save_arrays


@dataclass
class VirtualSensorScenario:
    """P position control on the virtual position against the measured position (thesis §4.2)."""

    kind: str = "virtual_sensor"
    description: str = ""
    design: VirtualSensorDesign = field(default_factory=VirtualSensorDesign)
    reference_times: list[float] = field(default_factory=lambda: [0.0, 4.0, 8.0, 12.0, 16.0, 20.0])
    reference_positions: list[float] = field(default_factory=lambda: [0.25, 0.52, 0.15, 0.35, -0.02, 0.30])
    proportional_gain: float = 20.0        # valve opening per metre of position error (1/m)
    initial_position: float = 0.0          # m, the plant starts at rest here; the sensor knows it
    pressure_noise_std: float = 0.0        # Pa, on both measured pressures (held per sample)
    position_noise_std: float = 0.0        # m, on the measured position (held per sample)
    friction: bool = True                  # FrictionParameters() of the full model
    passive_cylinder: bool = False         # the opposing cylinder f_syn
    added_mass: float = 0.0                # kg, mass uncertainty of the real cart
    resets_enabled: bool = True            # the reset rules of §4.2.2
    reset_persistence_samples: int = 1     # rule 1 after this many samples in a row (thesis: 1)
    log_period: float = 0.01               # s
    simulator: SimulatorSettings = field(default_factory=lambda: SimulatorSettings(
        duration=24.0, integrator="radau3", accuracy=1e-5, max_step=1e-2))

    def validate(self) -> "VirtualSensorScenario":
        self.design.validate()
        t = as_vector("reference_times", self.reference_times)
        r = as_vector("reference_positions", self.reference_positions)
        if t.size != r.size or t.size == 0:
            raise ValueError(f"reference_times and reference_positions must have the same, non-zero "
                             f"length, got {t.size} and {r.size}")
        as_real("proportional_gain", self.proportional_gain, low=0.0, low_open=True)
        as_real("initial_position", self.initial_position, low=0.0, high=HydraulicCylinderParameters().stroke)
        as_real("pressure_noise_std", self.pressure_noise_std, low=0.0)
        as_real("position_noise_std", self.position_noise_std, low=0.0)
        as_real("added_mass", self.added_mass, low=0.0)
        as_real("log_period", self.log_period, low=0.0, low_open=True)
        return self


def _add_loop(b, c: VirtualSensorScenario, cylinder, observer, reference, label: str, feedback: str):
    """One closed loop: plant, valve, noise, flow model, virtual sensor and the P controller."""
    plant = b.AddSystem(HydraulicCylinder(
        cylinder, friction=FrictionParameters() if c.friction else None,
        passive_cylinder=PassiveCylinderParameters() if c.passive_cylinder else None,
        end_stops=EndStopParameters(), added_mass=c.added_mass))
    plant.set_name(f"{label}_cylinder")
    valve = b.AddSystem(ProportionalValve(cylinder))
    valve.set_name(f"{label}_valve")
    inverse = b.AddSystem(ValveInverse(cylinder))
    inverse.set_name(f"{label}_valve_inverse")
    b.Connect(inverse.get_valve_voltage_output_port(), valve.get_valve_voltage_input_port())
    b.Connect(valve.get_valve_opening_output_port(), plant.get_valve_opening_input_port())

    T = c.design.period
    measured = add_measurement_noise(b, plant.get_measured_output_port(),
                                     [c.position_noise_std, c.pressure_noise_std, c.pressure_noise_std],
                                     T, name=f"{label}_sensor_noise")
    pick_p = b.AddNamedSystem(f"{label}_pick_pressures", MatrixGain(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])))
    pick_x = b.AddNamedSystem(f"{label}_pick_position", MatrixGain(np.array([[1.0, 0.0, 0.0]])))
    b.Connect(measured, pick_p.get_input_port())
    b.Connect(measured, pick_x.get_input_port())

    flows = b.AddSystem(ValveFlowModel(cylinder, name=f"{label}_valve_flow_model"))
    sensor = b.AddSystem(VirtualPositionSensor(
        observer, ResetRules.for_cylinder(cylinder, enabled=c.resets_enabled,
                                          persistence_samples=c.reset_persistence_samples),
        initial_position=c.initial_position, name=f"{label}_virtual_sensor"))
    b.Connect(pick_p.get_output_port(), flows.get_measured_pressures_input_port())
    b.Connect(inverse.get_valve_voltage_output_port(), flows.get_valve_voltage_input_port())
    b.Connect(pick_p.get_output_port(), sensor.get_measured_pressures_input_port())
    b.Connect(flows.get_valve_flows_output_port(), sensor.get_valve_flows_input_port())
    b.Connect(inverse.get_valve_voltage_output_port(), sensor.get_valve_command_input_port())

    # The P controller of the PLC: u(k) = sat(Kp (r - x_fb)), held over the period.
    fb = pick_x.get_output_port() if feedback == "measured" else sensor.get_estimated_position_output_port()
    mux = b.AddNamedSystem(f"{label}_error_mux", Multiplexer([1, 1]))
    b.Connect(reference, mux.get_input_port(0))
    b.Connect(fb, mux.get_input_port(1))
    kp = b.AddNamedSystem(f"{label}_p_controller", MatrixGain(np.array([[c.proportional_gain, -c.proportional_gain]])))
    sat = b.AddNamedSystem(f"{label}_saturation", Saturation([-1.0], [1.0]))
    hold = b.AddNamedSystem(f"{label}_plc_hold", ZeroOrderHold(T, 1))
    b.Connect(mux.get_output_port(0), kp.get_input_port())
    b.Connect(kp.get_output_port(), sat.get_input_port())
    b.Connect(sat.get_output_port(), hold.get_input_port())
    b.Connect(hold.get_output_port(), inverse.get_valve_opening_command_input_port())

    P = c.log_period
    logs = {
        "x": add_logger(b, plant.get_state_output_port(), f"log_{label}_x", P),
        "f_d": add_logger(b, plant.get_disturbance_force_output_port(), f"log_{label}_fd", P),
        "u": add_logger(b, hold.get_output_port(), f"log_{label}_u", P),
        "x_virtual": add_logger(b, sensor.get_estimated_position_output_port(), f"log_{label}_xv", P),
        "xhat": add_logger(b, sensor.get_estimated_state_output_port(), f"log_{label}_xhat", P),
        "fhat": add_logger(b, sensor.get_estimated_disturbance_output_port(), f"log_{label}_fhat", P),
        "resets": add_logger(b, sensor.get_reset_flags_output_port(), f"log_{label}_resets", P),
    }
    return plant, sensor, logs


def build_virtual_sensor_diagram(c: VirtualSensorScenario):
    """Both loops in one diagram; returns ``(diagram, plants, sensors, logs, observer)``."""
    c.validate()
    cylinder = HydraulicCylinderParameters()
    observer = design_virtual_sensor(design=c.design)
    b = DiagramBuilder()
    reference = add_piecewise_constant(b, c.reference_times, [[v] for v in c.reference_positions],
                                       "position_reference")
    plants, sensors, logs = {}, {}, {"r": add_logger(b, reference, "log_reference", c.log_period)}
    for label in ("measured", "virtual"):
        plants[label], sensors[label], logs[label] = _add_loop(b, c, cylinder, observer, reference,
                                                               label, feedback=label)
    diagram = b.Build()
    diagram.set_name("virtual_sensor_position_control")
    return diagram, plants, sensors, logs, observer


def simulate_virtual_sensor(c: VirtualSensorScenario):
    """Run the scenario; returns ``(t, data, observer)`` with ``data[loop][signal]`` arrays."""
    diagram, plants, sensors, logs, observer = build_virtual_sensor_diagram(c)
    cylinder = HydraulicCylinderParameters()
    x0 = rest_state(c.initial_position, 0.0, cylinder)

    def init(root):
        for label, plant in plants.items():
            plant.set_initial_state(root, x0)
            sensors[label].set_initial_estimate(sensors[label].GetMyMutableContextFromRoot(root),
                                                c.initial_position, state=[0.0, x0[2], x0[3]])

    sim = run_simulation(diagram, c.simulator, set_initial_conditions=init)
    ctx = sim.get_context()
    t, r = log_arrays(logs["r"], ctx)
    data = {"r": r[:, 0]}
    for label in ("measured", "virtual"):
        data[label] = {k: log_arrays(v, ctx)[1] for k, v in logs[label].items()}
    n = min([t.size] + [a.shape[0] for L in ("measured", "virtual") for a in data[L].values()])
    t = t[:n]
    data["r"] = data["r"][:n]
    for label in ("measured", "virtual"):
        data[label] = {k: v[:n] for k, v in data[label].items()}
    return t, data, observer


def _settled_mask(t, reference_times, window: float = 0.5):
    """Samples in the last ``window`` seconds before each reference change and before the end."""
    ends = list(reference_times[1:]) + [t[-1] + 1e-9]
    mask = np.zeros(t.size, bool)
    for e in ends:
        mask |= (t >= e - window) & (t < e)
    return mask


def virtual_sensor_metrics(t, data, stroke: float, reference_times=None, period: float | None = None) -> list[dict]:
    """Rows per loop: virtual-position error (RMS, max), control error (RMS, max, ∫e², settled), ∫u², resets.

    ``virtual pos. ... at samples`` compares the estimate held after the update at ``kT`` with
    ``x(kT)``, the instant it refers to (needs logs at the sensor's period); the plain
    columns compare the held signal with the moving truth, as a controller sees it.
    Control errors are against the reference clipped to ``[0, H]``; ``settled`` is the mean
    ``|x - r|`` over the last 0.5 s before each reference change.
    """
    r = np.clip(data["r"], 0.0, stroke)
    dt = np.diff(t, prepend=t[0])
    aligned = period is not None and t.size > 2 and abs((t[1] - t[0]) - period) < 1e-9
    settled = _settled_mask(t, reference_times) if reference_times is not None else None
    rows = []
    for label, title in (("measured", "P on measured position"), ("virtual", "P on virtual position")):
        d = data[label]
        x = d["x"][:, 0]
        xv = d["x_virtual"][:, 0]
        ev = xv - x
        ec = x - r
        u = d["u"][:, 0]
        row = {
            "loop": title,
            "virtual pos. RMS err [mm]": 1e3 * rms(ev),
            "virtual pos. max err [mm]": 1e3 * float(np.abs(ev).max()),
            "velocity RMS err [mm/s]": 1e3 * rms(d["xhat"][:, 0] - d["x"][:, 1]),
            "control RMS err [mm]": 1e3 * rms(ec),
            "control max err [mm]": 1e3 * float(np.abs(ec).max()),
            "int e^2 [m^2 s]": float(np.sum(ec ** 2 * dt)),
            "int u^2 [s]": float(np.sum(u ** 2 * dt)),
            "position resets": int(np.sum(d["resets"][:, 0] > 0)),
        }
        if aligned:
            es = xv[1:] - x[:-1]
            row["virtual pos. RMS err at samples [mm]"] = 1e3 * rms(es)
            row["virtual pos. max err at samples [mm]"] = 1e3 * float(np.abs(es).max())
        if settled is not None:
            row["settled control err [mm]"] = 1e3 * float(np.mean(np.abs(ec[settled])))
        rows.append(row)
    return rows


def _figures(t, data, out: Path, stem: str) -> list[Path]:
    figs = []
    for label, fig_id in (("measured", "fig4_7_4_8"), ("virtual", "fig4_9_4_10")):
        d = data[label]
        fig, ax = new_figure(4, 1, sharex=True, figsize=(8.0, 9.0))
        ax[0, 0].plot(t, data["r"], "k:", label="reference")
        ax[0, 0].plot(t, d["x"][:, 0], label="true (measured) position")
        ax[0, 0].plot(t, d["x_virtual"][:, 0], "--", label="virtual position")
        ax[0, 0].set_ylabel("position [m]")
        ax[0, 0].legend(fontsize=7, loc="upper right")
        ax[0, 0].set_title(f"{stem}: P loop on the {label} position")
        ax[1, 0].plot(t, 1e3 * (d["x_virtual"][:, 0] - d["x"][:, 0]))
        ax[1, 0].set_ylabel("virtual - true [mm]")
        ax[2, 0].plot(t, d["x"][:, 1], label="true velocity")
        ax[2, 0].plot(t, d["xhat"][:, 0], "--", label="estimated velocity")
        ax[2, 0].set_ylabel("velocity [m/s]")
        ax[2, 0].legend(fontsize=7, loc="upper right")
        ax[3, 0].plot(t, d["f_d"][:, 0], label="true external force f_d")
        ax[3, 0].plot(t, d["fhat"][:, 0], "--", label="estimated force")
        ax[3, 0].set_ylabel("force [N]")
        ax[3, 0].set_xlabel("t [s]")
        ax[3, 0].legend(fontsize=7, loc="upper right")
        figs.append(save_figure(fig, out, f"{stem}_{fig_id}_{label}_loop"))
    return figs


def _printed_comparison_from_notes(result: ScenarioResult) -> dict:
    out = {}
    for n in result.notes:
        if n.startswith("(4.10) "):
            q, rest = n[len("(4.10) "):].rsplit(": printed ", 1)
            printed, ours = rest.split(", ours ")
            out[q] = (float(printed), float(ours))
    return out


ACCEPTABLE_POSITION_ERROR = 5e-3
"""m: 1 % of the stroke, the bound this page uses for "acceptable" (the thesis gives no number)."""


def virtual_sensor_claims(result: ScenarioResult) -> list[dict]:
    """The thesis's claims of §4.2.3 read from the measured metrics (``drake-pio reproduce``)."""
    m = {row["loop"]: row for row in result.metrics}
    meas, virt = m["P on measured position"], m["P on virtual position"]
    tol_mm = 1e3 * ACCEPTABLE_POSITION_ERROR
    claims = []
    est_key = "virtual pos. max err at samples [mm]"
    est = virt.get(est_key, virt["virtual pos. max err [mm]"])
    est_meas = meas.get(est_key, meas["virtual pos. max err [mm]"])
    ok = est <= tol_mm and est_meas <= tol_mm
    claims.append({
        "claim": "the position calculated from the PI-Observer's velocity estimate (with the resets at "
                 "the attachment points) is plausible",
        "reference": "Figs. 4.7-4.8, §4.2.3",
        "figure": "fig4_7_4_8",
        "measured": f"virtual - true position: max {est_meas:.3g} mm (P loop on measured position), "
                    f"{est:.3g} mm (P loop on virtual position), RMS {meas['virtual pos. RMS err [mm]']:.3g} / "
                    f"{virt['virtual pos. RMS err [mm]']:.3g} mm; criterion here: max <= {tol_mm:g} mm (1 % of H)",
        "verdict": "reproduced" if ok else ("partly reproduced" if min(est, est_meas) <= tol_mm else "not reproduced"),
    })
    s_virt = virt.get("settled control err [mm]", float("nan"))
    s_meas = meas.get("settled control err [mm]", float("nan"))
    worse = s_virt > s_meas          # steady-state accuracy; the RMS is dominated by the step transients
    settled_ok = s_virt <= tol_mm
    claims.append({
        "claim": "position control on the virtual position is not as good as with the position "
                 "measurement, but acceptable",
        "reference": "Figs. 4.9-4.10, §4.2.3",
        "figure": "fig4_9_4_10",
        "measured": f"settled error (mean |x - r| over the last 0.5 s of each step) {s_virt:.3g} mm "
                    f"(virtual) vs {s_meas:.3g} mm (measured); control error RMS "
                    f"{virt['control RMS err [mm]']:.4g} vs {meas['control RMS err [mm]']:.4g} mm; "
                    f"int u^2 {virt['int u^2 [s]']:.4g} vs {meas['int u^2 [s]']:.4g} s; "
                    f"acceptable here: settled error <= {tol_mm:g} mm",
        "verdict": ("reproduced" if worse and settled_ok else
                    "partly reproduced: acceptable, and not worse than the loop on the measured position "
                    "(its measurement noise enters the P loop directly)" if settled_ok else
                    "not reproduced"),
    })
    cmp = _printed_comparison_from_notes(result)
    if cmp:
        rho = cmp.get("spectral radius of A_d", (np.nan, np.nan))[1]
        eye = cmp.get("max |L_d[p rows] - I| (pressure rows = identity)", (np.nan, np.nan))[1]
        ratio = cmp.get("A_A/A_B implied by B_d[v]", (np.nan, np.nan))
        claims.append({
            "claim": "(4.10): the discrete PI-Observer at 10 ms is near-deadbeat (A_ed ~ 0) with unit "
                     "pressure rows of L_d",
            "reference": "(4.10)",
            "measured": f"ours: spectral radius {rho:.2g}, max |L_d[p] - I| {eye:.2g}; the printed B_ed, L_d "
                        f"imply A_A/A_B = {ratio[0]:.3f} (Table 4.1: {ratio[1]:.3f}), so their entries "
                        f"cannot be reproduced from Table 4.1",
            "verdict": "partly reproduced" if rho < 1e-6 and eye < 1e-4 else "not reproduced",
        })
    return claims


@register_scenario("virtual_sensor", VirtualSensorScenario, claims=virtual_sensor_claims)
def run_virtual_sensor(config: VirtualSensorScenario, out_dir: Path) -> ScenarioResult:
    """Hydraulic cylinder: P position control on the PI-Observer virtual position vs the measured one."""
    t, data, observer = simulate_virtual_sensor(config)
    cylinder = HydraulicCylinderParameters()
    rows = virtual_sensor_metrics(t, data, cylinder.stroke, config.reference_times, config.design.period)
    noisy = config.pressure_noise_std > 0 or config.position_noise_std > 0
    stem = ("virtual_sensor_noisy" if noisy else "virtual_sensor") + (
        "_persistent" if config.reset_persistence_samples > 1 else "")
    out = Path(out_dir)
    figures = _figures(t, data, out, stem)
    arrays = {"t": t, "reference": data["r"]}
    for label in ("measured", "virtual"):
        for k, v in data[label].items():
            arrays[f"{label}_{k}"] = v
    files = save_arrays(out, f"{stem}_signals", **arrays)
    comparison = compare_with_printed(observer)
    files += save_arrays(out, f"{stem}_printed_4_10_comparison",
                         printed=np.array([r["printed"] for r in comparison]),
                         ours=np.array([r["ours"] for r in comparison]))
    notes = [f"observer: q = {config.design.q:g}, Q_x = diag{tuple(config.design.state_weights)}, "
             f"f_design = {config.design.f_design:g} 1/s, T = {config.design.period:g} s; "
             f"spectral radius of A_d = {observer.discrete.spectral_radius:.3g} (near-deadbeat as (4.10))",
             f"noise: pressures {config.pressure_noise_std:g} Pa, position {config.position_noise_std:g} m "
             f"(std, held per sample)",
             "flows from the full model's valve law at the measured pressures (lookup tables of "
             "Figs. 4.5-4.6 not available)"]
    notes += [f"(4.10) {r['quantity']}: printed {r['printed']:.4g}, ours {r['ours']:.4g}" for r in comparison]
    return ScenarioResult(name="", metrics=rows, figures=figures, data=files, notes=notes)
