"""Bench rows of the EFL framework: cost of the linearizing feedback (3.3) per control step.

Measured on the flexible-joint arm (§3.4.1): one evaluation of ``Γ(x)`` and ``L_f^4 h(x)``
compiled (``drake_pio.efl.compiled``) against ``Expression.Evaluate`` per entry, and the whole
``ExactLinearizingFeedback`` output evaluation (Drake port overhead included) both ways.
"""

from __future__ import annotations

import numpy as np

from . import Target, timed


def _median_us(fn, reps: int, rounds: int = 7) -> float:
    """Median over ``rounds`` of the mean time of ``fn()`` over ``reps`` calls, µs."""
    def batch():
        for _ in range(reps):
            fn()
    return timed(batch, rounds) / reps * 1e6


def bench_rows() -> list[dict]:
    """Rows for ``drake-pio bench`` (keys name, value, unit, reference, ratio, target)."""
    from drake_pio.efl import exact_feedback_linearization
    from drake_pio.systems.efl_feedback import ExactLinearizingFeedback
    from drake_pio.systems.flexible_joint_arm import FlexibleJointArmParameters, arm_symbolic

    efl = exact_feedback_linearization(*arm_symbolic(FlexibleJointArmParameters()))
    x = np.array([0.3, -0.2, 0.31, 0.1])
    compiled = efl.compile()
    t_comp = _median_us(lambda: compiled.decoupling_and_drift(x), 2000)
    t_eval = _median_us(lambda: efl.evaluate(x), 400)
    rows = [dict(name="EFL Γ(x), L_f^r h(x) per step, arm: compiled vs Expression.Evaluate",
                 value=t_comp, unit="µs", reference=t_eval, ratio=t_comp / t_eval,
                 target=Target("ratio", "<=", 0.5, "Expression.Evaluate"))]
    sys_times = {}
    for evaluation in ("compiled", "symbolic"):
        fb = ExactLinearizingFeedback(efl, evaluation=evaluation)
        ctx = fb.CreateDefaultContext()
        fb.get_plant_state_input_port().FixValue(ctx, x)
        fb.get_linearized_input_input_port().FixValue(ctx, [1.0])
        ctx.DisableCaching()                   # every Eval recomputes the output
        port = fb.get_control_output_port()

        def step():
            port.Eval(ctx)
        sys_times[evaluation] = _median_us(step, 1000 if evaluation == "compiled" else 300)
    rows.append(dict(name="ExactLinearizingFeedback output per step, arm: compiled vs symbolic",
                     value=sys_times["compiled"], unit="µs", reference=sys_times["symbolic"],
                     ratio=sys_times["compiled"] / sys_times["symbolic"],
                     target=Target("ratio", "<=", 1.0, "symbolic")))
    return rows
