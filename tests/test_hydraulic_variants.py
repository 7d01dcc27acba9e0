"""The EFL-PIO variants of the cylinder loops (energy signal, sine load, the variants' claims) and the
reading of Fig. 4.4 (docs/decisions/hydraulic-variants.md).

The loops here run 0.3 s of Table 4.2 case I / III to stay cheap; the claims run on synthetic rows.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig

from drake_pio.builders.hydraulic import HydraulicLoopConfig, make_hydraulic_diagram
from drake_pio.scenarios.base import ScenarioResult, load_scenario
from drake_pio.scenarios.hydraulic import fig_4_4_claims, response_metrics, step_response_metrics
from drake_pio.scenarios.hydraulic_variants import (EflPioVariant, HydraulicEflPioVariants, variants_claims,
                                                    variants_families)
from drake_pio.simulation import SimulatorSettings, log_arrays, run_simulation
from drake_pio.systems.hydraulic import rest_state

H = 1e-3  # s, the fixed RK3 step and the log period of the short loops


def _short_loop(**kw) -> HydraulicLoopConfig:
    base = dict(controller="p", gain=8.0, reference_times=[0.0], reference_values=[0.15], log_period=H,
                simulator=SimulatorSettings(duration=0.3, seed=1, config=SimulatorConfig(
                    integration_scheme="runge_kutta3", accuracy=1e-6, max_step_size=H, use_error_control=False)))
    base.update(kw)
    return HydraulicLoopConfig.of_table(base.pop("case", 1), **base)


def _run(config):
    built = make_hydraulic_diagram(config)
    plant = built.parts["plant"]
    x0 = rest_state(config.initial_position, 0.0, config.plant_parameters())
    sim = run_simulation(built.diagram, config.simulator, set_initial_conditions=lambda c: plant.set_initial_state(c, x0))
    return built, sim.get_context()


# --- the energy signal of P_K --------------------------------------------------------------------

@pytest.mark.parametrize("signal", ["flow", "velocity"])
def test_energy_signal_integrator_equals_a_dense_integral(signal):
    """``int_energy`` (an integrator state) against the trapezoid of ``w²`` over every 1 ms step.

    The constant reference makes ``w`` continuous after ``t = 0`` (the P output does not jump), so
    the trapezoid's error on each step is ``h³ |(w²)''(ξ)| / 12`` (Euler–Maclaurin); summed over the
    steps with ``h² (w²)''`` taken as the samples' second differences, ``h Σ|Δ²(w²)| / 12``.  The
    factor 2 covers taking ``(w²)''`` at the neighbouring sample instead of ``ξ``; the integrator's
    own RK3 quadrature error (O(h⁴) per step) is far below that.
    """
    built, ctx = _run(_short_loop(energy_signal=signal))
    t, w = log_arrays(built.loggers["energy_signal"], ctx)
    w2 = w[:, 0] ** 2
    assert np.allclose(np.diff(t), H), "one sample per step"
    dense = float(np.trapezoid(w2, t))
    exact = built.parts["int_energy"].value(ctx)
    bound = H * np.sum(np.abs(np.diff(w2, 2))) / 12.0
    assert exact > 0.0 and bound < 1e-2 * exact, "a meaningful, non-trivial comparison"
    assert abs(exact - dense) <= 2.0 * bound, (exact, dense, bound)
    # and it is that signal, not the opening: ∫u² is the other integrator
    assert built.parts["int_u2"].value(ctx) != pytest.approx(exact, rel=0.1)


def test_flow_energy_is_the_chamber_a_flow_and_velocity_energy_the_piston_speed():
    """``Q_A ≈ A_A ẋ`` (the oil spring aside), so ``∫Q_A² ≈ A_A² ∫ẋ²``: the two signals measure one motion."""
    flow, cf = _run(_short_loop(energy_signal="flow"))
    vel, cv = _run(_short_loop(energy_signal="velocity"))
    area = _short_loop().parameters.piston_area
    ratio = flow.parts["int_energy"].value(cf) / (area ** 2 * vel.parts["int_energy"].value(cv))
    assert 0.8 < ratio < 1.25, ratio


def test_bad_energy_signal_and_load_are_refused_naming_the_field():
    with pytest.raises(ValueError, match=r"energy_signal must be one of \('opening', 'flow', 'velocity'\), "
                                         r"got 'power'"):
        HydraulicLoopConfig(energy_signal="power").validate()
    with pytest.raises(ValueError, match="load_frequency"):
        HydraulicLoopConfig(load_amplitude=100.0, load_frequency=-1.0).validate()
    with pytest.raises(ValueError, match="load_amplitude"):
        HydraulicLoopConfig(load_amplitude=float("nan")).validate()


def test_sine_load_reaches_the_piston_beside_a_dynamic_f_syn():
    F, f = 1500.0, 1.5
    for model in ("algebraic", "dynamic"):
        c = _short_loop(case=3, passive_cylinder_model=model, load_amplitude=F, load_frequency=f)
        built = make_hydraulic_diagram(c)
        plant = built.parts["plant"]
        ctx = built.diagram.CreateDefaultContext()
        t = 0.1
        ctx.SetTime(t)
        force = plant.get_external_force_input_port().Eval(plant.GetMyContextFromRoot(ctx))[0]
        passive = 0.0
        if model == "dynamic":
            sys = built.diagram.GetSubsystemByName("cylinder_passive_cylinder")
            passive = sys.get_force_output_port().Eval(sys.GetMyContextFromRoot(ctx))[0]
        assert force == pytest.approx(passive + F * np.sin(2 * np.pi * f * t), abs=1e-9)
    plain = make_hydraulic_diagram(_short_loop(case=3)).parts["plant"]
    with pytest.raises(ValueError, match="no external_force port"):
        plain.get_external_force_input_port()


# --- the variants scenario -----------------------------------------------------------------------

def _rows(variant, p_scale, pio_scale, e_lo=1e-3):
    """A P_K trajectory ∫u² = k / ∫e² per controller; EFL-PIO = ``pio_scale`` × P at equal ∫e²."""
    e = e_lo * np.array([1.0, 2.0, 4.0, 8.0])
    return ([{"variant": variant, "case": 3, "controller": "p", "gain": float(g), "error_energy": float(x),
              "input_energy": p_scale * 1e-3 / x, "valid": True} for g, x in zip([8, 4, 2, 1], e)]
            + [{"variant": variant, "case": 3, "controller": "efl_pio", "gain": float(g), "error_energy": float(x),
                "input_energy": pio_scale * p_scale * 1e-3 / x, "valid": True} for g, x in zip([8, 4, 2, 1], e)])


def _result(*specs):
    variants = [{"label": label, "reference": "p", "energy_signal": "opening"} for label, *_ in specs]
    loops = [r for label, p, pio, *lo in specs for r in _rows(label, p, pio, *lo)]
    return ScenarioResult("v", values={"variants": variants, "loops": loops})


def test_variants_claim_holds_when_efl_pio_is_above_p_everywhere():
    above, thesis = variants_claims(_result(("a", 1.0, 1.6), ("b", 3.0, 1.2)))
    assert above["verdict"].startswith("holds") and "all 2 variants" in above["verdict"]
    assert "a (∫u², vs P): min 1.6, median 1.6, max 1.6" in above["measured"]
    assert "b (∫u², vs P): min 1.2" in above["measured"]
    assert thesis["verdict"] == "does not hold in any variant"


def test_variants_claim_fails_naming_the_variant_where_efl_pio_is_cheaper():
    above, thesis = variants_claims(_result(("a", 1.0, 1.6), ("cheap", 1.0, 0.8)))
    assert above["verdict"] == "does not hold: at or below P's trajectory in cheap"
    assert thesis["verdict"] == "partly: holds in cheap only"
    _, thesis = variants_claims(_result(("cheap", 1.0, 0.8), ("cheaper", 2.0, 0.5)))
    assert thesis["verdict"] == "holds in every variant"
    # no common ∫e² range: that variant is not testable
    result = _result(("a", 1.0, 1.6), ("apart", 1.0, 1.6))
    for r in result.values["loops"]:
        if r["variant"] == "apart" and r["controller"] == "efl_pio":
            r["error_energy"] *= 100.0
    above, _ = variants_claims(result)
    assert above["verdict"].startswith("partly") and "not testable in apart" in above["verdict"]
    assert "apart: no common ∫e² range" in above["measured"]


def test_variants_file_shares_the_case_files_loops_and_rejects_bad_variants():
    kind, c = load_scenario("hydraulic_efl_pio_variants")
    assert kind == "hydraulic_efl_pio_variants"
    (job, cases), = variants_families(c)
    _, case3 = load_scenario("hydraulic_case_3")
    from drake_pio.scenarios.hydraulic import case_families
    (_, own), = case_families(case3)
    shipped = {(k["controller"], k["gain"]) for k in cases if k in own}
    assert {("p", g) for g in case3.p_gains} | {("efl_pio", g) for g in case3.efl_poles} <= shipped
    assert len(cases) == len({str(sorted(k.items())) for k in cases}), "each loop once"
    # the faster observer changes EFL-PIO's q only: its P loops are the case file's own
    fast = next(v for v in c.variants if v.observer_q)
    loops = [case for label, case in c.loops() if label == fast.label]
    assert {k["config"]["observer_q"] for k in loops if k["controller"] == "efl_pio"} == {fast.observer_q}
    assert all(k in own for k in loops if k["controller"] == "p")
    assert not any(k in own for k in loops if k["controller"] == "efl_pio")
    with pytest.raises(ValueError, match="reference must be one of"):
        HydraulicEflPioVariants(variants=[EflPioVariant(reference="pid")]).validate()
    with pytest.raises(ValueError, match="at least 2 gains"):
        HydraulicEflPioVariants(variants=[EflPioVariant(efl_poles=[4.0])]).validate()
    with pytest.raises(ValueError, match="labels must be unique"):
        HydraulicEflPioVariants(variants=[EflPioVariant(), EflPioVariant()]).validate()
    with pytest.raises(ValueError, match="energy_signal must be one of"):
        HydraulicEflPioVariants(variants=[EflPioVariant(energy_signal="power")]).validate()


# --- Fig. 4.4 ------------------------------------------------------------------------------------

def _first_order(t, r, tau):
    """``x`` of ``τ ẋ = r - x`` (exact per sample for a piecewise-constant ``r``)."""
    x = np.empty_like(t)
    x[0] = r[0]
    for k in range(1, t.size):
        a = np.exp(-(t[k] - t[k - 1]) / tau)
        x[k] = r[k] + (x[k - 1] - r[k]) * a
    return x


def test_step_response_metrics_of_a_first_order_lag():
    t = np.arange(0.0, 8.0, 1e-3)
    r = np.where(t < 0.5, 0.1, np.where(t < 4.0, 0.2, 0.15))
    tau = 0.25
    steps = step_response_metrics(t, _first_order(t, r, tau), r)
    assert [s["time"] for s in steps] == pytest.approx([0.5, 4.0])
    for s in steps:
        assert s["overshoot"] == 0.0
        assert s["settling_time"] == pytest.approx(tau * np.log(50.0), abs=2e-3)   # e^{-t/τ} = 2 %
        assert abs(s["end_error"]) < 1e-5
    slow = step_response_metrics(t, _first_order(t, r, 2.0), r)
    assert np.isnan(slow[0]["settling_time"]), "not settled before the next step"


def _responses(moving):
    t = np.arange(0.0, 8.0, 5e-3)
    r = np.where(t < 0.5, 0.1, np.where(t < 4.0, 0.2, 0.15))
    out = {}
    for case in (1, 8):
        out[case] = {}
        for ctl, g, tau in (("p", 16.0, 0.25), ("efl_lue", 6.0, 0.3), ("efl_pio", 6.0, 0.3)):
            slower = tau * (3.0 if case == 8 and ctl in moving else 1.0)
            x = np.zeros((t.size, 4))
            x[:, 0] = _first_order(t, r, slower)
            o = {"t": t, "x": x, "u": np.gradient(x[:, 0], t), "r": r}
            if ctl == "efl_pio":
                o["d_hat"] = np.zeros_like(t)
            out[case][(ctl, g)] = o
    return out


def test_fig_4_4_claim_holds_only_when_efl_pio_moves_least():
    (held,) = fig_4_4_claims(response_metrics(_responses(moving={"p", "efl_lue"})))
    assert held["verdict"].startswith("holds: EFL-PIO's response moves least (0.00 mm")
    assert held["figure"] == "fig_4_4_responses"
    (failed,) = fig_4_4_claims(response_metrics(_responses(moving={"efl_pio", "efl_lue"})))
    assert failed["verdict"].startswith("does not hold: P's response moves least (0.00 mm RMS against EFL-PIO's")
    assert "EFL-PIO (6): x1 RMS deviation" in failed["measured"] and "d̂ RMS" in failed["measured"]
    assert fig_4_4_claims(response_metrics({1: _responses(set())[1]})) == [], "one case: nothing to compare"
