"""Compile exported C with the system compiler and drive it from Python through ``ctypes``.

Used by the tests, the export benchmark and the example to run the generated code next to
the Drake system it came from.  Not needed on the target: the generated files are
self-contained.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

#: The warning flags the generated C must pass (docs/decisions/export.md).
STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")


_BUILDS = 0


def find_compiler() -> str | None:
    """``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH; None when there is none."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def _size_shim(prefix: str) -> str:
    """Helpers for the host only: the state's size, and a loop of steps on fixed samples (to
    time the step without the cost of a ctypes call per sample)."""
    return (f'#include <stddef.h>\n#include "{prefix}.h"\n'
            f"size_t {prefix}_state_size(void) {{ return sizeof({prefix}_state); }}\n"
            f"void {prefix}_step_many({prefix}_state *s, long count, const {prefix}_real *u,\n"
            f"                        const {prefix}_real *y)\n"
            f"{{\n    long k;\n    for (k = 0; k < count; ++k)\n        {prefix}_step(s, u, y);\n}}\n")


class CompiledObserver:
    """The exported observer loaded from a shared library (one state instance)."""

    def __init__(self, library: Path, prefix: str, real: str, nu: int, ny: int, nz: int,
                 outputs=()):
        self._lib = lib = ctypes.CDLL(str(library))
        self.prefix, self.nu, self.ny, self.nz = prefix, nu, ny, nz
        self._ct = ctypes.c_double if real == "double" else ctypes.c_float
        self._np = np.float64 if real == "double" else np.float32
        size = getattr(lib, f"{prefix}_state_size")
        size.restype = ctypes.c_size_t
        self._state = ctypes.create_string_buffer(int(size()))
        ptr = ctypes.POINTER(self._ct)
        self._init = getattr(lib, f"{prefix}_init")
        self._init.argtypes = [ctypes.c_void_p]
        self._step = getattr(lib, f"{prefix}_step")
        self._step.argtypes = [ctypes.c_void_p, ptr, ptr]
        self._est = getattr(lib, f"{prefix}_estimate")
        self._est.argtypes = [ctypes.c_void_p]
        self._est.restype = ptr
        self._q = getattr(lib, f"{prefix}_design_parameter")
        self._q.argtypes = [ctypes.c_void_p]
        self._q.restype = ctypes.c_double
        self._outputs = {}
        for name in outputs:
            f = self._outputs[name] = getattr(lib, f"{prefix}_{name}")
            f.argtypes = [ctypes.c_void_p]
            f.restype = ctypes.c_double
        self._many = getattr(lib, f"{prefix}_step_many")
        self._many.argtypes = [ctypes.c_void_p, ctypes.c_long, ptr, ptr]
        self._u = np.zeros(max(nu, 1), dtype=self._np)
        self._y = np.zeros(ny, dtype=self._np)
        self._uptr = self._u.ctypes.data_as(ptr)
        self._yptr = self._y.ctypes.data_as(ptr)
        self.init()

    def init(self) -> None:
        self._init(self._state)

    def step(self, u, y) -> None:
        self._u[:self.nu] = u
        self._y[:] = y
        self._step(self._state, self._uptr, self._yptr)

    def step_many(self, u, y, count: int) -> None:
        """``count`` steps with the same ``u``, ``y``, looped in C."""
        self._u[:self.nu] = u
        self._y[:] = y
        self._many(self._state, int(count), self._uptr, self._yptr)

    def estimate(self) -> np.ndarray:
        p = self._est(self._state)
        return np.array([p[i] for i in range(self.nz)], dtype=float)

    def design_parameter(self) -> float:
        return float(self._q(self._state))

    def output(self, name: str) -> float:
        """A further output (:attr:`~drake_pio.export.ir.Program.outputs`), e.g. ``"position"``."""
        return float(self._outputs[name](self._state))

    def run(self, U: np.ndarray, Y: np.ndarray, *, outputs: bool = False):
        """Step through the rows of ``U`` (samples × nu) and ``Y``: estimates and q after each
        (and, with ``outputs=True``, a dict of the further outputs)."""
        Z = np.empty((len(Y), self.nz))
        q = np.empty(len(Y))
        out = {name: np.empty(len(Y)) for name in self._outputs}
        for k in range(len(Y)):
            self.step(U[k] if self.nu else (), Y[k])
            Z[k] = self.estimate()
            q[k] = self.design_parameter()
            for name, f in self._outputs.items():
                out[name][k] = f(self._state)
        return (Z, q, out) if outputs else (Z, q)


def compile_observer(files: dict, workdir, *, prefix: str = "pio", real: str = "double",
                     nu: int, ny: int, nz: int, cc: str | None = None,
                     optimize: str = "-O2", outputs=()) -> CompiledObserver:
    """Write ``files``, compile them with :data:`STRICT_FLAGS` into a shared library, load it.

    ``outputs``: the names of the further outputs to load (``Program.outputs``).

    Raises
    ------
    RuntimeError
        No C compiler, or the compiler rejected the code (its messages are included).
    """
    cc = cc or find_compiler()
    if cc is None:
        raise RuntimeError("no C compiler found (set CC or install cc/gcc/clang)")
    work = Path(workdir)
    work.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (work / name).write_text(text)
    (work / f"{prefix}_size.c").write_text(_size_shim(prefix))
    # A fresh file name per build: dlopen returns an already loaded library for a known path.
    global _BUILDS
    _BUILDS += 1
    lib = work / f"lib{prefix}_{os.getpid()}_{_BUILDS}.so"
    cmd = [cc, *STRICT_FLAGS, optimize, "-fPIC", "-shared", "-o", str(lib),
           str(work / f"{prefix}.c"), str(work / f"{prefix}_size.c"), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{res.stderr}")
    return CompiledObserver(lib, prefix, real, nu, ny, nz, outputs)


def _drake_io(observer, nu: int):
    """``(inputs, y_port, estimate ports, outputs)`` of the Drake system behind an export:
    ``inputs`` a list of ``(port, columns of U)``, ``outputs`` name -> port of the further
    outputs (:attr:`~drake_pio.export.ir.Program.outputs`)."""
    if observer.HasInputPort("measured_pressures"):          # the virtual sensor
        inputs = [(observer.GetInputPort("valve_flows"), slice(0, 2)),
                  (observer.GetInputPort("valve_command"), slice(2, 3))]
        outputs = {"position": observer.GetOutputPort("estimated_position"),
                   "rejected_samples": observer.GetOutputPort("rejected_samples")}
        return inputs, observer.GetInputPort("measured_pressures"), outputs
    inputs = [(observer.get_observed_system_input_input_port(), slice(0, nu))] if nu else []
    outputs = {}
    if observer.HasOutputPort("design_parameter"):
        outputs["design_parameter"] = observer.GetOutputPort("design_parameter")
    return inputs, observer.get_observed_system_output_input_port(), outputs


def drive_drake(observer, U: np.ndarray, Y: np.ndarray, *, outputs: bool = False):
    """Run the Drake system's own periodic discrete update once per row of ``U``, ``Y``.

    Returns the estimate ``[x_hat; d_hat]`` (from the ``estimated_state`` and
    ``estimated_disturbance`` ports) and ``q`` (the ``design_parameter`` port, or NaN)
    after each update — the values the exported step must reproduce; with ``outputs=True``
    also a dict of the further outputs (the virtual sensor's ``position`` and
    ``rejected_samples``), one array each.  For the virtual sensor ``U`` is
    ``[Q_A, Q_B, u_v]`` and ``Y`` ``[p_A, p_B]`` (:func:`~drake_pio.export.programs.virtual_sensor_program`).
    """
    ctx = observer.CreateDefaultContext()
    inputs, y_port, extra = _drake_io(observer, U.shape[1])
    q_port = extra.pop("design_parameter", None)
    x_port = observer.get_estimated_state_output_port()
    d_port = observer.get_estimated_disturbance_output_port()
    nz = x_port.size() + d_port.size()
    Z = np.empty((len(Y), nz))
    q = np.full(len(Y), np.nan)
    out = {name: np.empty(len(Y)) for name in extra}
    for k in range(len(Y)):
        for port, cols in inputs:
            port.FixValue(ctx, U[k, cols])
        y_port.FixValue(ctx, Y[k])
        ctx.SetDiscreteState(observer.EvalUniquePeriodicDiscreteUpdate(ctx).Clone())
        Z[k, :x_port.size()] = x_port.Eval(ctx)
        Z[k, x_port.size():] = d_port.Eval(ctx)
        if q_port is not None:
            q[k] = q_port.Eval(ctx)[0]
        for name, port in extra.items():
            out[name][k] = port.Eval(ctx)[0]
    return (Z, q, out) if outputs else (Z, q)


def compile_export(observer, workdir, *, prefix: str = "pio", real: str = "double",
                   **kwargs) -> CompiledObserver:
    """Export ``observer`` to C (:func:`~drake_pio.export.export_c`) and :func:`compile_observer`
    it with the sizes and further outputs of its description."""
    from . import describe, export_c
    prog = describe(observer)
    return compile_observer(export_c(observer, prefix, real=real), workdir, prefix=prefix,
                            real=real, nu=prog.nu, ny=prog.ny, nz=prog.nz,
                            outputs=[name for name, _, _ in prog.outputs], **kwargs)


def replay_export(observer, U: np.ndarray, Y: np.ndarray, *, prefix: str = "pio",
                  real: str = "double"):
    """The exported C of ``observer`` (compiled in a temporary folder) and the Drake system's
    own update on the same samples: ``((Z, q, outputs) of the C, (Z, q, outputs) of Drake)``
    (:meth:`CompiledObserver.run`, :func:`drive_drake`)."""
    import tempfile
    if find_compiler() is None:
        raise RuntimeError("no C compiler found (set CC or install cc/gcc/clang)")
    with tempfile.TemporaryDirectory() as work:
        c = compile_export(observer, work, prefix=prefix, real=real).run(U, Y, outputs=True)
    return c, drive_drake(observer, U, Y, outputs=True)
