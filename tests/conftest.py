import multiprocessing
import os
import sys
import warnings
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

# Test support (the toy loop, the fault jobs) lives outside the shipped package, in
# tests/support (docs/decisions/reliability.md). Put it on this process's path and on the
# PYTHONPATH that spawned pool workers, dask workers and CLI subprocesses inherit, then
# register the toy's scenario kind "sweep_toy" here, in the tests, not in the library.
SUPPORT = str(Path(__file__).resolve().parent / "support")
if SUPPORT not in sys.path:
    sys.path.insert(0, SUPPORT)
_paths = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
if SUPPORT not in _paths:
    os.environ["PYTHONPATH"] = os.pathsep.join([SUPPORT] + _paths)

import toy  # noqa: E402,F401 - registers the scenario kind "sweep_toy"


def pytest_sessionfinish(session, exitstatus):
    """Kill worker processes a test left alive, loudly: a stray pool worker blocks interpreter
    exit forever (CPython joins process-pool manager threads at exit), and CI must end."""
    stray = [p for p in multiprocessing.active_children() if p.is_alive()]
    for p in stray:
        p.kill()
    if stray:
        warnings.warn(f"{len(stray)} worker process(es) were still alive at the end of the tests "
                      f"and were killed: {[p.name for p in stray]}")


def port_block(obj):
    """The ``.. pydrake_system::`` block of a docstring (or of a class's / system's docstring).

    Returns
    -------
    dict
        ``name`` (str), ``input_ports`` and ``output_ports`` (lists of port names in order,
        without markers) and ``optional`` (the set of names marked ``(optional)``).

    Raises
    ------
    ValueError
        The docstring has no ``.. pydrake_system::`` block.
    """
    import re
    doc = obj if isinstance(obj, str) else (obj.__doc__ if isinstance(obj, type) else type(obj).__doc__)
    doc = doc or ""
    if ".. pydrake_system::" not in doc:
        raise ValueError(f"{getattr(obj, '__name__', type(obj).__name__)}: no '.. pydrake_system::' "
                         "block in the docstring")
    lines = doc.split(".. pydrake_system::", 1)[1].splitlines()[1:]
    while lines and not lines[0].strip():
        lines.pop(0)
    indent = len(lines[0]) - len(lines[0].lstrip()) if lines else 0
    block = {"name": "", "input_ports": [], "output_ports": [], "optional": set()}
    current = None
    for line in lines:
        if line.strip() and len(line) - len(line.lstrip()) < indent:
            break                                   # dedent: the block ended
        text = line.strip()
        if not text:
            if current is not None and block[current]:
                current = None
            continue
        if text.startswith("name:"):
            block["name"] = text.split(":", 1)[1].strip()
        elif text in ("input_ports:", "output_ports:"):
            current = text[:-1]
        elif text.startswith("- ") and current is not None:
            match = re.fullmatch(r"- (\w+)(\s+\(optional\))?", text)
            if match is None:
                raise ValueError(f"port block: cannot read the line {text!r}")
            block[current].append(match.group(1))
            if match.group(2):
                block["optional"].add(match.group(1))
        else:
            break
    return block
