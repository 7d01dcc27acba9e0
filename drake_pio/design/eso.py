r"""Bandwidth-parameterised gains of the extended-state observer (ADRC convention).

The extended model (2.5)–(2.8) is the extended-state observer's model of active disturbance
rejection control: the PI-Observer (2.9)–(2.10) with all poles of ``A_e − L C_e`` placed at
one real value ``−ω_o`` (the observer *bandwidth*) is the ESO, so
``det(sI − A_e + L C_e) = (s + ω_o)^{n+r}``.  For a chain of ``k`` integrators measured at
its first state this gives the binomial gains ``L_i = C(k, i) ω_o^i``.

The Riccati design of the thesis (:func:`~drake_pio.design.pi_observer_gain`, one parameter
q) and this one (one parameter ω_o) build the same observer structure; q is not a bandwidth.
"""

from __future__ import annotations

import numpy as np

from .._validation import as_real
from .extended import check_pi_observability


def eso_gain(A, C, N, bandwidth, V=None) -> np.ndarray:
    """Gain ``L`` (shape ``(n+r, m)``) with every pole of ``A_e − L C_e`` at ``−bandwidth``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Plant state matrix (2.1).
    C : array_like, shape (1, n)
        Measurement matrix: one measurement (an (n+r)-fold pole cannot be placed through
        several outputs by ``scipy.signal.place_poles``; give distinct poles to
        :func:`~drake_pio.design.luenberger_gain_place` on the extended pair instead).
    N : array_like, shape (n, r)
        Unknown-input matrix.
    bandwidth : float
        Observer bandwidth ω_o > 0, rad/s.
    V : array_like, shape (r, r), optional
        Disturbance model (2.5); default 0.

    Returns
    -------
    ndarray, shape (n+r, 1)

    Raises
    ------
    TypeError, ValueError
        ``bandwidth`` not a positive finite number; more than one measurement.
    ObservabilityError
        The extended pair is not observable (2.11).

    Examples
    --------
    >>> import numpy as np
    >>> L = eso_gain([[0., 1.], [0., 0.]], [[1., 0.]], [[0.], [1.]], bandwidth=50.0)
    >>> np.round(L.ravel(), 6).tolist()   # 3 ω, 3 ω², ω³
    [150.0, 7500.0, 125000.0]
    """
    from . import luenberger_gain_place
    w = as_real("bandwidth", bandwidth, low=0.0, low_open=True)
    model = check_pi_observability(A, C, N, V)
    if model.m != 1:
        raise ValueError(f"eso_gain places all n+r = {model.n + model.r} poles at -bandwidth "
                         f"through one measurement; C has m = {model.m} rows")
    return luenberger_gain_place(model.A_e, model.C_e, [-w] * (model.n + model.r))
