"""Position control without a position sensor: the PI-Observer virtual sensor of thesis §4.2 (Figs. 4.7–4.10).

Two closed loops on the full nonlinear cylinder (4.1) (:class:`~drake_pio.systems.hydraulic.HydraulicCylinder`,
Table 4.1, friction, end stops), simulated side by side in one diagram:

* **measured loop** — a P position controller on the *measured* position; a virtual sensor
  watches it (position estimation only, Figs. 4.7–4.8);
* **virtual loop** — the same P controller closed on the *virtual* position (Figs. 4.9–4.10).

The loops (PLCs at ``T = 10 ms``, the flow model, the timing of the discrete updates) are wired by
:func:`~drake_pio.builders.virtual_sensor.make_virtual_sensor_diagram`.

The reference is a sequence of steps; by default it drives the piston twice into an end stop
(to ``0.52 m`` and ``-0.02 m``, beyond the stroke) so that the reset rules of §4.2.2 act, as
the thesis's use of the "attachment points" intends.  Control errors are taken against the
reference clipped to the stroke.

Run: ``drake-pio run diagrams/virtual_sensor.yaml`` (and ``virtual_sensor_noisy.yaml``).

The sensor's flows come from the plant's own valve law, which no real sensor has; the error budget
``diagrams/virtual_sensor_error_budget.yaml`` (:func:`run_virtual_sensor_error_budget`) scales the
sensor's flows against the valve's.  Measured (24 s, both loops; RMS / max of virtual − true on
the loop closed on the measured position, and the settled error of the loop closed on the virtual
position): exact 1.18 / 4.74 mm, settled 0.79 mm; ±2 % 5.2 / 11.2 and 4.6 / 11.2 mm, settled
4.2 / 2.9 mm; ±5 % 12.0 / 23.5 and 11.7 / 25.5 mm, settled 9.1 / 8.5 mm; +5 % extending / −5 %
retracting 18.2 / 44.8 mm, settled 11.9 mm.  The virtual sensor's accuracy is the valve model's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..builders.virtual_sensor import LOOPS, VirtualSensorLoopConfig, make_virtual_sensor_diagram
from ..plotting import new_figure, save_figure
from ..simulation import log_arrays, run_simulation
from ..systems.hydraulic import HydraulicCylinderParameters, compare_with_printed, rest_state
from .base import ScenarioResult, register_scenario, rms, save_arrays


@dataclass
class VirtualSensorScenario(VirtualSensorLoopConfig):
    """P position control on the virtual position against the measured position (thesis §4.2)."""

    kind: str = "virtual_sensor"
    description: str = ""


def simulate_virtual_sensor(c: VirtualSensorScenario):
    """Run the scenario; returns ``(t, data, observer)`` with ``data[loop][signal]`` arrays."""
    built = make_virtual_sensor_diagram(c)
    cylinder = HydraulicCylinderParameters()
    x0 = rest_state(c.initial_position, 0.0, cylinder)

    def init(root):
        for label in LOOPS:
            built.parts[f"{label}/plant"].set_initial_state(root, x0)
            built.parts[f"{label}/sensor"].set_initial_estimate(root, c.initial_position,
                                                                state=[0.0, x0[2], x0[3]])

    sim = run_simulation(built.diagram, c.simulator, set_initial_conditions=init)
    ctx = sim.get_context()
    t, r = log_arrays(built.loggers["r"], ctx)
    data = {"r": r[:, 0]}
    for label in LOOPS:
        data[label] = {k: log_arrays(v, ctx)[1] for k, v in built.loop_loggers(label).items()}
    n = min([t.size] + [a.shape[0] for L in LOOPS for a in data[L].values()])
    t = t[:n]
    data["r"] = data["r"][:n]
    for label in LOOPS:
        data[label] = {k: v[:n] for k, v in data[label].items()}
    return t, data, built.observer


def _settled_mask(t, reference_times, window: float = 0.5):
    """Samples in the last ``window`` seconds before each reference change and before the end."""
    ends = list(reference_times[1:]) + [t[-1] + 1e-9]
    mask = np.zeros(t.size, bool)
    for e in ends:
        mask |= (t >= e - window) & (t < e)
    return mask


#: The metrics table's column of each machine key of :func:`loop_metrics` (in table order).
METRIC_COLUMNS = {
    "virtual_rms_mm": "virtual pos. RMS err [mm]",
    "virtual_max_mm": "virtual pos. max err [mm]",
    "velocity_rms_mm_s": "velocity RMS err [mm/s]",
    "control_rms_mm": "control RMS err [mm]",
    "control_max_mm": "control max err [mm]",
    "int_e2": "int e^2 [m^2 s]",
    "int_u2": "int u^2 [s]",
    "position_resets": "position resets",
    "virtual_rms_at_samples_mm": "virtual pos. RMS err at samples [mm]",
    "virtual_max_at_samples_mm": "virtual pos. max err at samples [mm]",
    "settled_control_mm": "settled control err [mm]",
}

#: The metrics table's row label of each loop.
LOOP_TITLES = {"measured": "P on measured position", "virtual": "P on virtual position"}


def loop_metrics(t, data, stroke: float, reference_times=None, period: float | None = None) -> dict:
    """Per loop (``"measured"``, ``"virtual"``): the numbers of :func:`virtual_sensor_metrics` under
    machine keys (:data:`METRIC_COLUMNS`), for the claims to read."""
    r = np.clip(data["r"], 0.0, stroke)
    dt = np.diff(t, prepend=t[0])
    aligned = period is not None and t.size > 2 and abs((t[1] - t[0]) - period) < 1e-9
    settled = _settled_mask(t, reference_times) if reference_times is not None else None
    out = {}
    for label in LOOP_TITLES:
        d = data[label]
        x = d["x"][:, 0]
        xv = d["x_virtual"][:, 0]
        ev = xv - x
        ec = x - r
        u = d["u"][:, 0]
        m = {
            "virtual_rms_mm": 1e3 * rms(ev),
            "virtual_max_mm": 1e3 * float(np.abs(ev).max()),
            "velocity_rms_mm_s": 1e3 * rms(d["xhat"][:, 0] - d["x"][:, 1]),
            "control_rms_mm": 1e3 * rms(ec),
            "control_max_mm": 1e3 * float(np.abs(ec).max()),
            "int_e2": float(np.sum(ec ** 2 * dt)),
            "int_u2": float(np.sum(u ** 2 * dt)),
            "position_resets": int(np.sum(d["resets"][:, 0] > 0)),
        }
        if aligned:
            es = xv[1:] - x[:-1]
            m["virtual_rms_at_samples_mm"] = 1e3 * rms(es)
            m["virtual_max_at_samples_mm"] = 1e3 * float(np.abs(es).max())
        if settled is not None:
            m["settled_control_mm"] = 1e3 * float(np.mean(np.abs(ec[settled])))
        out[label] = m
    return out


def metrics_rows(per_loop: dict) -> list[dict]:
    """The metrics table's rows (display columns) of :func:`loop_metrics`' numbers."""
    return [{"loop": LOOP_TITLES[label], **{METRIC_COLUMNS[k]: v for k, v in m.items()}}
            for label, m in per_loop.items()]


def virtual_sensor_metrics(t, data, stroke: float, reference_times=None, period: float | None = None) -> list[dict]:
    """Rows per loop: virtual-position error (RMS, max), control error (RMS, max, ∫e², settled), ∫u², resets.

    ``virtual pos. ... at samples`` compares the estimate held after the update at ``kT`` with
    ``x(kT)``, the instant it refers to (needs logs at the sensor's period); the plain
    columns compare the held signal with the moving truth, as a controller sees it.
    Control errors are against the reference clipped to ``[0, H]``; ``settled`` is the mean
    ``|x - r|`` over the last 0.5 s before each reference change.  The same numbers under
    machine keys: :func:`loop_metrics`.
    """
    return metrics_rows(loop_metrics(t, data, stroke, reference_times, period))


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


def _printed_comparison(result: ScenarioResult) -> dict:
    """``{quantity: (printed, ours)}`` of the (4.10) comparison, from ``result.values``."""
    out = {}
    for key, value in result.values.items():
        if key.startswith("4.10/") and key.endswith("/printed"):
            quantity = key[len("4.10/"):-len("/printed")]
            out[quantity] = (value, result.values[f"4.10/{quantity}/ours"])
    return out


ACCEPTABLE_POSITION_ERROR = 5e-3
"""m: 1 % of the stroke, the bound this page uses for "acceptable" (the thesis gives no number)."""


def virtual_sensor_claims(result: ScenarioResult) -> list[dict]:
    """The thesis's claims of §4.2.3 read from the measured numbers (``result.values``)."""
    meas, virt = result.values["loop/measured"], result.values["loop/virtual"]
    tol_mm = 1e3 * ACCEPTABLE_POSITION_ERROR
    claims = []
    est = virt.get("virtual_max_at_samples_mm", virt["virtual_max_mm"])
    est_meas = meas.get("virtual_max_at_samples_mm", meas["virtual_max_mm"])
    ok = est <= tol_mm and est_meas <= tol_mm
    claims.append({
        "claim": "the position calculated from the PI-Observer's velocity estimate (with the resets at "
                 "the attachment points) is plausible",
        "reference": "Figs. 4.7-4.8, §4.2.3",
        "figure": "fig4_7_4_8",
        "measured": f"virtual - true position: max {est_meas:.3g} mm (P loop on measured position), "
                    f"{est:.3g} mm (P loop on virtual position), RMS {meas['virtual_rms_mm']:.3g} / "
                    f"{virt['virtual_rms_mm']:.3g} mm; criterion here: max <= {tol_mm:g} mm (1 % of H)",
        "verdict": "reproduced" if ok else ("partly reproduced" if min(est, est_meas) <= tol_mm else "not reproduced"),
    })
    s_virt = virt.get("settled_control_mm", float("nan"))
    s_meas = meas.get("settled_control_mm", float("nan"))
    worse = s_virt > s_meas          # steady-state accuracy; the RMS is dominated by the step transients
    settled_ok = s_virt <= tol_mm
    claims.append({
        "claim": "position control on the virtual position is not as good as with the position "
                 "measurement, but acceptable",
        "reference": "Figs. 4.9-4.10, §4.2.3",
        "figure": "fig4_9_4_10",
        "measured": f"settled error (mean |x - r| over the last 0.5 s of each step) {s_virt:.3g} mm "
                    f"(virtual) vs {s_meas:.3g} mm (measured); control error RMS "
                    f"{virt['control_rms_mm']:.4g} vs {meas['control_rms_mm']:.4g} mm; "
                    f"int u^2 {virt['int_u2']:.4g} vs {meas['int_u2']:.4g} s; "
                    f"acceptable here: settled error <= {tol_mm:g} mm",
        "verdict": ("reproduced" if worse and settled_ok else
                    "partly reproduced: acceptable, and not worse than the loop on the measured position "
                    "(its measurement noise enters the P loop directly)" if settled_ok else
                    "not reproduced"),
    })
    cmp = _printed_comparison(result)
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


#: Units of a loop's logged signals: cylinder state ``[x1, x2, p_A, p_B]``, disturbance force,
#: normalized valve opening command, virtual position, observer state ``[v̂, p̂_A, p̂_B]``, f̂_d,
#: reset flags ``[position, velocity, force]`` (1.0 where a rule fired).
_SIGNAL_UNITS = {"x": ["m", "m/s", "Pa", "Pa"], "f_d": "N", "u": "1", "x_virtual": "m",
                 "xhat": ["m/s", "Pa", "Pa"], "fhat": "N", "resets": "1"}


@register_scenario("virtual_sensor", VirtualSensorScenario, claims=virtual_sensor_claims)
def run_virtual_sensor(config: VirtualSensorScenario, out_dir: Path) -> ScenarioResult:
    """Hydraulic cylinder: P position control on the PI-Observer virtual position vs the measured one."""
    t, data, observer = simulate_virtual_sensor(config)
    cylinder = HydraulicCylinderParameters()
    per_loop = loop_metrics(t, data, cylinder.stroke, config.reference_times, config.design.period)
    rows = metrics_rows(per_loop)
    noisy = config.pressure_noise_std > 0 or config.position_noise_std > 0
    stem = ("virtual_sensor_noisy" if noisy else "virtual_sensor") + (
        "_persistent" if config.reset_persistence_samples > 1 else "")
    out = Path(out_dir)
    figures = _figures(t, data, out, stem)
    arrays = {"t": t, "reference": data["r"]}
    units = {"t": "s", "reference": "m"}
    for label in ("measured", "virtual"):
        for k, v in data[label].items():
            arrays[f"{label}_{k}"] = v
            if k in _SIGNAL_UNITS:
                units[f"{label}_{k}"] = _SIGNAL_UNITS[k]
    files = save_arrays(out, f"{stem}_signals", **arrays, units=units)
    # the printed (4.10) is compared with the (4.10) design only (not with the riccati design)
    zoh = observer.discrete.method == "zoh"
    comparison = compare_with_printed(observer) if zoh else []
    if comparison:
        files += save_arrays(out, f"{stem}_printed_4_10_comparison",
                             quantity=np.array([r["quantity"] for r in comparison]),
                             printed=np.array([r["printed"] for r in comparison]),
                             ours=np.array([r["ours"] for r in comparison]),
                             units={"quantity": "-", "printed": "that of the row's quantity",
                                    "ours": "that of the row's quantity"})
    notes = [f"observer: q = {config.design.q:g}, Q_x = diag{tuple(config.design.state_weights)}, "
             f"f_design = {config.design.f_design:g} 1/s, T = {config.design.period:g} s; "
             f"discrete design {observer.discrete.method}; spectral radius of A_d = "
             f"{observer.discrete.spectral_radius:.3g}" + (" (near-deadbeat as (4.10))" if zoh else ""),
             f"noise: pressures {config.pressure_noise_std:g} Pa, position {config.position_noise_std:g} m "
             f"(std, held per sample)",
             "flows from the full model's valve law at the measured pressures (lookup tables of "
             "Figs. 4.5-4.6 not available)"]
    notes += [f"(4.10) {r['quantity']}: printed {r['printed']:.4g}, ours {r['ours']:.4g}" for r in comparison]
    values = {f"4.10/{r['quantity']}/{which}": float(r[which]) for r in comparison
              for which in ("printed", "ours")}
    values.update({f"loop/{label}": m for label, m in per_loop.items()})
    return ScenarioResult(name="", metrics=rows, figures=figures, data=files, notes=notes,
                          values=values)


# --------------------------------------------------------------------------------------------
# Error budget: a sensor whose valve model differs from the valve
# --------------------------------------------------------------------------------------------

@dataclass
class VirtualSensorErrorBudget(VirtualSensorScenario):
    """The virtual sensor with a mismatched valve model: one run per ``[s_+, s_-]`` of ``flow_scales``.

    Each entry scales the sensor's modelled flows against the plant's while extending / retracting
    (``sensor_flow_scale``); ``[1, 1]`` is the exact model of ``virtual_sensor.yaml``.
    """

    kind: str = "virtual_sensor_error_budget"
    flow_scales: list[list[float]] = field(default_factory=lambda: [[1.0, 1.0], [1.02, 1.02], [0.98, 0.98],
                                                                    [1.05, 1.05], [0.95, 0.95], [1.05, 0.95]])

    def validate(self):
        super().validate()
        if not self.flow_scales:
            raise ValueError("VirtualSensorErrorBudget.flow_scales: expected at least one [s_+, s_-], got none")
        for s in self.flow_scales:
            VirtualSensorScenario.validate(dataclasses.replace(self, sensor_flow_scale=list(s)))
        return self


def _scale_label(s) -> str:
    a, b = (100 * (float(v) - 1) for v in s)
    if abs(a) < 1e-9 and abs(b) < 1e-9:
        return "exact"
    return f"{a:+g} %" if abs(a - b) < 1e-9 else f"{a:+g} % ext / {b:+g} % retr"


def _budget_claims(result: ScenarioResult) -> list[dict]:
    """What the valve model's accuracy does to the virtual sensor (qualifies the §4.2.3 verdict)."""
    runs = result.values.get("budget", [])

    def find(scales, loop):
        return next((m for m in runs if m["loop"] == loop and np.allclose(m["flow_scale"], scales,
                                                                          rtol=0.0, atol=1e-9)), None)

    out = []
    exact = find([1.0, 1.0], "measured")
    five = find([1.05, 1.05], "measured")
    five_v = find([1.05, 1.05], "virtual")
    split = find([1.05, 0.95], "measured")
    if exact and five:
        out.append({"claim": "the virtual position is only as accurate as the sensor's valve model: a 5 % flow "
                             "error gives about 12.5 mm RMS / 25 mm max (exact model: about 1 mm RMS)",
                    "measured": f"exact {exact['virtual_rms_mm']:.3g} / "
                                f"{exact['virtual_max_mm']:.3g} mm; +5 % "
                                f"{five['virtual_rms_mm']:.3g} / {five['virtual_max_mm']:.3g} mm "
                                f"(RMS / max, P loop on the measured position)",
                    "verdict": "holds" if five["virtual_rms_mm"] > 5 * exact["virtual_rms_mm"]
                    else "does not hold", "reference": "§4.2, Figs. 4.7-4.8"})
    if split:
        out.append({"claim": "a valve-model error that differs by direction (+5 % extending, -5 % retracting) "
                             "drifts further between resets (about 43 mm max)",
                    "measured": f"{split['virtual_rms_mm']:.3g} mm RMS / "
                                f"{split['virtual_max_mm']:.3g} mm max",
                    "verdict": "holds" if five and split["virtual_max_mm"] > five["virtual_max_mm"]
                    else "does not hold", "reference": "§4.2.2"})
    if five_v:
        ex_v = find([1.0, 1.0], "virtual")
        out.append({"claim": "with a 5 % valve-model error the loop closed on the virtual position settles "
                             "about 9 mm off (against under 1 mm with the exact model)",
                    "measured": f"settled control error {five_v.get('settled_control_mm', float('nan')):.3g} mm"
                                + (f" (exact model {ex_v.get('settled_control_mm', float('nan')):.3g} mm)"
                                   if ex_v else ""),
                    "verdict": "holds" if five_v.get("settled_control_mm", 0.0) > ACCEPTABLE_POSITION_ERROR * 1e3
                    else "does not hold", "reference": "Figs. 4.9-4.10"})
    return out


@register_scenario("virtual_sensor_error_budget", VirtualSensorErrorBudget, claims=_budget_claims)
def run_virtual_sensor_error_budget(config: VirtualSensorErrorBudget, out_dir: Path) -> ScenarioResult:
    """Virtual sensor with a mismatched valve model (±2 %, ±5 %, by direction): position error and control."""
    c = config.validate()
    cylinder = HydraulicCylinderParameters()
    out = Path(out_dir)
    fig, ax = new_figure(2, 1, sharex=True, figsize=(9.0, 7.0))
    metrics, budget = [], []
    for s in c.flow_scales:
        run = dataclasses.replace(c, sensor_flow_scale=[float(v) for v in s])
        t, data, _ = simulate_virtual_sensor(run)
        label = _scale_label(s)
        per_loop = loop_metrics(t, data, cylinder.stroke, c.reference_times, c.design.period)
        for row in metrics_rows(per_loop):
            metrics.append({"loop": row["loop"], "model": label, "flow_scale": [float(v) for v in s], **{
                k: v for k, v in row.items() if k != "loop"}})
        budget += [{"flow_scale": [float(v) for v in s], "loop": loop, **m} for loop, m in per_loop.items()]
        for i, loop in enumerate(LOOPS):
            ax[i, 0].plot(t, 1e3 * (data[loop]["x_virtual"][:, 0] - data[loop]["x"][:, 0]), lw=0.8, label=label)
    for i, loop in enumerate(LOOPS):
        ax[i, 0].set_ylabel("virtual - true [mm]")
        ax[i, 0].set_title(f"P loop on the {loop} position: sensor valve model against the valve")
        ax[i, 0].legend(fontsize=7, ncol=3)
    ax[1, 0].set_xlabel("t [s]")
    figure = save_figure(fig, out, "virtual_sensor_error_budget")
    result = ScenarioResult(name="", metrics=metrics, figures=[figure], values={"budget": budget})
    result.notes = [f"{k['claim']}: {k['measured']} -> {k['verdict']}" for k in _budget_claims(result)]
    return result
