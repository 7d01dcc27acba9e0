"""Small plants shared by the foundation tests: the library's reference models."""

from drake_pio.design.reference_models import linear_spring_chain
from drake_pio.efl import integrator_chain  # noqa: F401 - y^(r) = d, measured y, d on the last state


def spring_chain_observer(unknown_inputs: int):
    """The lightly damped 10-mass chain (n = 20, ξ = 1e-4 s): one unknown force on the last mass
    with y = x1, or two (last and first mass) with y = (x1, x10)."""
    if unknown_inputs == 1:
        return linear_spring_chain(10, damping_ratio=1e-4, known_input_masses=(5,),
                                   unknown_input_masses=(-1,), measured_masses=(0,))
    return linear_spring_chain(10, damping_ratio=1e-4, known_input_masses=(5,),
                               unknown_input_masses=(-1, 0), measured_masses=(0, -1))
