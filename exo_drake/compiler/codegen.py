"""The generated step: Python source from a ``Program``, compiled by numba and cached on disk.

The module has three kinds of functions, each ``numba.njit(cache=True)``:

  update(t, x, xn, u, c, due)
                          the next [X, Y] at time t from X and the inputs the update reads
                          (tuple u): for each rate due (``due[r]``), every signal its
                          members' updates read, in topological order (computed only when
                          that rate is due, again for each rate that reads it), then each
                          member's own update kernel on its slice of the old X, the others'
                          slices taken from xn (Drake's semantics: all updates of an instant
                          read the same state and the inputs at that instant; xn holds what
                          the updates of the other rates of that instant wrote), then Y =
                          state_outputs(X_next, c)
  state_outputs(x, c)     the state outputs (``Program.state_outputs``) of X, one vector Y
  output_<k>(t, x, u, c)  output k of ``Program.read_outputs`` from X, the inputs it reads and
                          the time t (blocks that read ``TIME``; the sources a group that
                          integrates holds)

A group that integrates (``Program.integrates``) has instead

  state_outputs(t, x, c)  the state outputs (every output of X and the time) at time t
  derivative(t, xd, xc, c, d...)
                          d/dt of the continuous states xc with the discrete states xd held:
                          each continuous member's own derivative kernel; the signals it reads
                          that depend on neither xc nor the time (a held torque through a
                          deadzone) are computed once per event by ``update`` and passed in
                          (``d...``), not at every stage
  update(t, due, x, u, c, ideal, max_step, accuracy)
                          (X at t[-1], the ideal next step, success, Y at t[-1]) from X at
                          t[0]: at each event t[i] (i < len(t) - 1) the discrete updates due
                          then (``due[i, r]``) as above (u[j][i]: input j at t[i]), then Drake's
                          error-controlled RK3 of X[nd:] to t[i + 1] with the new discrete
                          states held: ``IntegratorBase::IntegrateNoFurtherThanTime`` and
                          ``StepOnceErrorControlledAtMost`` step for step (the step attempted
                          from the ideal one, ``rk3_attempt``; ``rk3_stage`` / ``rk3_combine``
                          around ``derivative``; accepted or shrunk, and the ideal step kept
                          or changed, by ``rk3_adjust``). Fails (False) where Drake's error
                          control would shrink a rejected step below its minimum.

``c`` holds the constants, one tuple per node and per kernel call, passed as arguments (not
frozen into the code): the source depends only on the diagram's structure, so a diagram with
other parameters reuses the compiled code. Each contract block is one call of its own kernel;
each primitive one line of its template (``exo_drake.compiler.primitives``).

The file is written to ``<numba cache>/compiled_diagrams/<hash>.py``, the hash (``source_key``)
taken over the source and, for every kernel it calls, its module's name and the
``kernels.source_hash`` of its file; the kernels and helpers are given to the module as globals
before it runs. Without numba
(``EXO_DRAKE_NO_JIT=1``) the same functions run as plain Python.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

from exo_drake import kernels
from exo_drake.block import STATE, TIME
from exo_drake.compiler.program import Program
from exo_drake.rk3 import rk3_adjust, rk3_attempt, rk3_combine, rk3_stage
from exo_drake.scalar import matvec

STEPPERS = {"rk3_stage": rk3_stage, "rk3_combine": rk3_combine, "rk3_attempt": rk3_attempt,
            "rk3_adjust": rk3_adjust}
STRETCH = 1.01
"""Drake's ``IntegratorBase::get_stretch_factor``: a step may stretch by this to an event."""
SMALLEST_STEP = 1e-14
"""Drake's working minimum step, times max(1, |t|) (``get_working_minimum_step_size``): a
rejected step that error control would shrink below it stops the run, as Drake's
``ValidateSmallerStepSize`` throws (an event a few ulps after another is a step that small,
which Drake takes)."""


class _Emitter:
    """Lines of code computing signals, each once, in topological order."""

    def __init__(self, program: Program, names: dict, inputs: dict, split: bool = False,
                 time: str = "t", prefix: str = "s"):
        self.program, self.names, self.inputs = program, names, inputs
        self.lines, self.done, self.active, self.order = [], {}, set(), []
        self.split, self.time, self.prefix = split, time, prefix
        """States as ``xd`` (discrete) and ``xc`` (continuous) instead of one ``x``; the
        expression of the time (sources of the time only); the names' first letter."""

    def state(self, node) -> str:
        lo, hi = node.state
        if not self.split:
            return f"x[{lo}:{hi}]"
        nd = self.program.nd
        return f"xc[{lo - nd}:{hi - nd}]" if node.continuous else f"xd[{lo}:{hi}]"

    def value(self, read) -> str:
        """The expression of a signal or ``STATE`` (emitting what it needs first)."""
        if read == STATE:
            return "x"
        if read == TIME:
            return f"np.array([{self.time}])"
        if read[0] == "in":
            return self.inputs[read[1]]
        if read in self.done:
            return self.done[read]
        if read in self.active:
            raise ValueError(f"algebraic loop through "
                             f"{self.program.nodes[read[1]].system.get_name()}")
        self.active.add(read)
        expression = self._expression(read[1], read[2])
        name = f"{self.prefix}{read[1]}_{read[2]}"
        self.lines.append(f"    {name} = {expression}")
        self.done[read] = name
        self.order.append(read)
        return name

    def _expression(self, i: int, k: int) -> str:
        node = self.program.nodes[i]
        if node.primitive is not None:
            template = node.primitive.outputs[k][1]
            values = {f"u{j}": self.value(s) for j, s in enumerate(node.sources)}
            values |= {f"c{j}": f"c[{i}][0][{j}]" for j in range(len(node.primitive.constants))}
            values["t"] = self.time
            return template.format(**values)
        out = node.block.outputs[k]
        if out.call is not None:          # by identity: calls hold arrays; trimmed as Drake's
            q = next(q for q, call in enumerate(node.calls) if call is out.call)
            return f"{self.call(i, q)}[0:{out.size}]"
        source, lo, hi = out.slice_of
        if source == STATE:
            return f"{self.state(node)}[{lo}:{hi}]"
        return f"{self.value(('out', i, node.block.output_index(source)))}[{lo}:{hi}]"

    def call(self, i: int, q: int) -> str:
        """The call of kernel call ``q`` of node ``i`` (a contract block)."""
        node = self.program.nodes[i]
        call = node.calls[q]
        args = [self.state(node) if r == STATE else self.value(node.read(r))
                for r in call.reads]
        args += [f"c[{i}][{q}][{j}]" for j in range(len(call.constants))]
        return f"{self.names[id(call.kernel)]}({', '.join(args)})"


def varies(program: Program, signal, memo: dict) -> bool:
    """Whether ``signal`` changes between two events of a group that integrates: it reads a
    continuous member's state, the time or an input, through the nodes between."""
    if signal in memo:
        return memo[signal]
    if signal == TIME or signal[0] == "in":
        return True
    node = program.nodes[signal[1]]
    if node.primitive is not None and "{t}" in node.primitive.outputs[signal[2]][1]:
        memo[signal] = True
        return True
    memo[signal] = any(node.continuous if read == STATE else varies(program, read, memo)
                       for read in node.output_reads(signal[2]))
    return memo[signal]


def kernel_names(program: Program) -> dict:
    """{id(kernel): the unique name the generated code calls it by}."""
    names, taken = {}, {"np", "matvec", "jit", *STEPPERS}
    for node in program.nodes:
        for call in node.calls:
            if id(call.kernel) not in names:
                name, n = call.kernel.__name__, 2
                while name in taken:
                    name, n = f"{call.kernel.__name__}_{n}", n + 1
                names[id(call.kernel)] = name
                taken.add(name)
    return names


def _function(name: str, params: str, lines: list) -> list:
    return ["", "", "@jit", f"def {name}({params}):", *lines]


def generate(program: Program) -> tuple[str, dict]:
    """(source of the generated module, {name: kernel} of the kernels it calls)."""
    names = kernel_names(program)
    code = [f'"""Generated by exo_drake.compiler from diagram {program.name!r}: do not edit."""']
    code += _integrated(program, names) if program.integrates else _discrete(program, names)
    for k, out in enumerate(program.read_outputs):
        emitter = _Emitter(program, names, {m: f"u[{j}]" for j, m in enumerate(out.inputs)})
        value = emitter.value(out.signal)
        code += _function(f"output_{k}", "t, x, u, c", [*emitter.lines, f"    return {value}"])
    called = {names[id(call.kernel)]: call.kernel for node in program.nodes
              for call in node.calls}
    return "\n".join(code) + "\n", called | (STEPPERS if program.integrates else {})


def _discrete_updates(program: Program, names: dict, inputs: dict, start: str,
                      size: int) -> list:
    """``out`` (X, and room for ``size`` more) from ``start`` and the lines storing each due
    discrete member's update into it: per rate, when it is due, the signals its members read
    (``inputs``: the expression of each input), then their updates (a signal two rates read
    is computed in each, once per rate due)."""
    nx = len(program.x0)
    body = [f"    out = np.empty({nx + size})", f"    out[:{nx}] = {start}"]
    for r in range(len(program.rates)):
        members = [i for i, node in enumerate(program.nodes)
                   if node.state is not None and not node.continuous and node.rate == r]
        if not members:
            continue
        emitter = _Emitter(program, names, inputs, time="t[i]" if program.integrates else "t",
                           prefix=f"r{r}s")
        stores = [f"    out[{program.nodes[i].state[0]}:{program.nodes[i].state[1]}] = "
                  f"{emitter.call(i, len(program.nodes[i].calls) - 1)}" for i in members]
        body += [f"    if due[{'i, ' if program.integrates else ''}{r}]:",
                 *["    " + line for line in emitter.lines + stores]]
    return body


def _state_outputs(program: Program, names: dict) -> list:
    """state_outputs: (x, c), or (t, x, c) in a group that integrates (module docstring)."""
    y = _Emitter(program, names, {})
    body, start = [f"    y = np.empty({sum(o.size for o in program.state_outputs)})"], 0
    for out in program.state_outputs:
        body.append(f"    y[{start}:{start + out.size}] = {y.value(out.signal)}")
        start += out.size
    params = "t, x, c" if program.integrates else "x, c"
    return _function("state_outputs", params, [*y.lines, *body, "    return y"])


def _discrete(program: Program, names: dict) -> list:
    """state_outputs and update of a group without continuous members."""
    nx = len(program.x0)
    code = _state_outputs(program, names)
    inputs = {m: f"u[{j}]" for j, m in enumerate(program.update_inputs())}
    body = _discrete_updates(program, names, inputs, "xn",
                             sum(o.size for o in program.state_outputs))
    body += [f"    out[{nx}:] = state_outputs(out[:{nx}], c)", "    return out"]
    return code + _function("update", "t, x, xn, u, c, due", body)


def _own_constants(lines: list) -> tuple[list, list]:
    """``lines`` reading the constants ``cd[j]`` instead of ``c[n]``, and the n read, in order
    of j: the derivative takes a tuple of its own members' constants. numba passes a tuple as
    its flattened leaves, so the whole ``c`` (the Section V loop's has 196) cost about 1.5 us
    of every derivative call, a third of it."""
    read = sorted({int(n) for line in lines for n in re.findall(r"\bc\[(\d+)\]", line)})
    index = {n: j for j, n in enumerate(read)}
    return [re.sub(r"\bc\[(\d+)\]", lambda m: f"cd[{index[int(m.group(1))]}]", line)
            for line in lines], read


def _integrated(program: Program, names: dict) -> list:
    """derivative and update of a group that integrates (module docstring)."""
    nd, nc = program.nd, len(program.x0) - program.nd
    ny = sum(o.size for o in program.state_outputs)
    derivative = _Emitter(program, names, {}, split=True, prefix="d")
    body = [f"    dx = np.empty({nc})"]
    for i, node in enumerate(program.nodes):
        if node.continuous:
            body.append(f"    dx[{node.state[0] - nd}:{node.state[1] - nd}] = "
                        f"{derivative.call(i, len(node.calls) - 1)}")
    memo, held, stage = {}, [], []     # held: computed once per event, not at every stage
    for read, line in zip(derivative.order, derivative.lines):
        (stage if varies(program, read, memo) else held).append(line)
    used = [derivative.done[read] for read in derivative.order
            if not varies(program, read, memo)
            and re.search(rf"\b{derivative.done[read]}\b", "\n".join(stage + body))]
    lines, read = _own_constants([*stage, *body])
    code = _state_outputs(program, names)
    code += _function("derivative", ", ".join(["t, xd, xc, cd", *used]),
                      [*lines, "    return dx"])
    inputs = {m: f"u[{j}][i]" for j, m in enumerate(program.update_inputs())}
    body = _discrete_updates(program, names, inputs, "x", 0)
    body += [f"    xd = out[:{nd}]", *held]
    body += [f"    y = out[{nd}:].copy()", f"    k = np.empty((3, {nc}))", "    tn = t[i]",
             "    while tn < t[i + 1]:",
             "        target = t[i + 1]",
             f"        if tn + max_step * {STRETCH!r} < target:",
             "            target = tn + max_step",
             "        h_max = target - tn",
             "        attempt = ideal",
             "        while True:",
             "            step, limited = rk3_attempt(h_max, attempt, max_step)",
             "            for stage in range(3):",
             "                t_s, y_s = rk3_stage(stage, tn, step, y, k)",
             f"                k[stage] = derivative({', '.join(['t_s, xd, y_s, cd', *used])})",
             "            y_1, error = rk3_combine(y, step, k)",
             "            accepted, attempt = rk3_adjust(error, step, accuracy, max_step)",
             "            if accepted:",
             "                if not limited:",
             "                    ideal = attempt",
             "                break",
             f"            if attempt < {SMALLEST_STEP!r} * max(1.0, abs(tn)):",
             f"                return x, ideal, False, np.empty({ny})",
             "        y = y_1",
             "        tn = target if step == h_max else tn + step",
             f"    out[{nd}:] = y", "    x = out"]
    loop = [f"    cd = ({''.join(f'c[{n}], ' for n in read)})",
            "    for i in range(t.shape[0] - 1):",
            *["    " + line for line in body],
            "    return x, ideal, True, state_outputs(t[-1], x, c)"]
    return code + _function("update", "t, due, x, u, c, ideal, max_step, accuracy", loop)


def _cache_root() -> Path:
    """Where generated diagram code is written: beside the kernels' cache
    (``kernels.kernel_cache_dir``), never the working folder."""
    if kernels.numba is not None:
        return kernels.kernel_cache_dir() / "compiled_diagrams"
    return Path(tempfile.gettempdir()) / "exo_drake_compiled_diagrams"


def source_key(source: str, called: dict) -> str:
    """The cache key of the generated ``source`` calling the kernels ``called`` (module
    docstring): numba's cached step names each inlined kernel's module and imports it to load,
    so the same file imported under another name (a user's file by another path) is another
    key, and so is an edit of any source the kernel can see."""
    digest = hashlib.sha1(source.encode())
    for name in sorted(called):
        generic = called[name].generic
        digest.update(f"{name}\0{generic.__module__}\0".encode())
        digest.update(kernels.source_hash(inspect.getsourcefile(generic)).encode())
    return digest.hexdigest()[:16]


_LOADED: dict = {}
"""The modules this process has loaded, by ``source_key``: a study's runs of one loop compile
diagrams of one source, whose module (and numba's compiled functions in it) is loaded from
disk once per process, not once per run (0.1-0.2 s each)."""


def load(source: str, called: dict):
    """The generated module of ``source`` (written once to the cache, module docstring), with
    the kernels ``called`` ({name: kernel}) as its globals; loaded once per process."""
    key = source_key(source, called)
    if key not in _LOADED:
        _LOADED[key] = _load(source, called, key)
    return _LOADED[key]


def _load(source: str, called: dict, key: str):
    """``load``'s module of ``source``, imported from its file in the cache (written first when
    no other process has written it)."""
    path = _cache_root() / f"diagram_{key}.py"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(source)
        os.replace(tmp, path)              # another process may write the same file
    module_name = f"exo_drake_compiled_{key}"
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    jit = (kernels.numba.njit(cache=True, nogil=True, error_model=kernels.ERROR_MODEL)
           if kernels.numba is not None
           else (lambda fn: fn))
    module.__dict__.update(called, np=np, matvec=matvec, jit=jit)
    sys.modules[module_name] = module
    spec.loader.exec_module(module)
    return module
