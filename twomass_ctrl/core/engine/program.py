"""What happens at one sample, described once: the sample program.

A sample instant is one interrupt service routine. Its operations, in
order, are a :class:`SampleProgram`, built once from the loop's structure
(:func:`sample_program`), and three printers read it: the python engine's
executor (:func:`twomass_ctrl.core.engine.schedule.python_sample`), the
numba emitter (the generated ``sample_c``,
:mod:`twomass_ctrl.core.engine.codegen`) and the C emitter
(:func:`twomass_ctrl.core.export.export_c`'s ``prefix_step``). A new
discretisation is a new ``rule`` of a :class:`Step` here and one case in
each printer; the tests hold every printer to the program and keep a
golden text of each for a small sampled loop (``tests/data/``).

Phase 1, :class:`Output`, in signal order: each evaluated block gives the
output this sample applies. A continuous or static block evaluates its
output law on the inputs it feeds through. A sampled block that is due
gives ``y_k`` from its law on the inputs it feeds through, or, with a
delay of ``d`` samples, ``y[k-d]`` from its delay line; a sampled block
that is not due gives the output it holds.

Phase 2, :class:`Step`, for each due sampled block: it reads all its
inputs (phase 1's outputs); its discrete state steps, by explicit Euler
(``x += Ts f(x, u)``, rule ``'euler'``) or by the block's own step map
(``x = F(x, u)``, rule ``'discrete'``); then, without delay, it holds the
``y_k`` of phase 1 (its law reads only the inputs it feeds through, which
phase 1 set to the same values, and the state before the step); with a
delay it applies ``y[k-d]``, shifts its delay line by one and stores
``y_k``, its law on all its inputs and the state before the step.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Output", "Step", "SampleProgram", "sample_program"]


@dataclass(frozen=True)
class Output:
    """Phase 1: the output block ``leaf`` gives at this sample.

    Attributes
    ----------
    leaf : int
        The block's leaf number in the loop's structure.
    name : str
        The block's name.
    reads : tuple of int
        The inputs read before the output law (those it feeds through).
    due : int or None
        The block's place among the sampled blocks (the ``due`` flags);
        None for a continuous or static block, evaluated at every sample.
    delay : int
        A sampled block's delay in samples: 0, its law gives ``y_k``;
        ``d``, its delay line gives ``y[k-d]``.
    """

    leaf: int
    name: str
    reads: tuple
    due: int | None
    delay: int = 0

    @property
    def sampled(self) -> bool:
        return self.due is not None


@dataclass(frozen=True)
class Step:
    """Phase 2: the sample of the due sampled block ``leaf``.

    Attributes
    ----------
    leaf, name, due
        As :class:`Output`'s.
    n_inputs, n_discrete, n_held, delay : int
        The block's inputs, discrete states, held outputs and delay.
    rule : {'euler', 'discrete'} or None
        How its discrete state steps; None without discrete state.
    Ts : float
        Its sample period (s).
    """

    leaf: int
    name: str
    due: int
    n_inputs: int
    n_discrete: int
    n_held: int
    delay: int
    rule: str | None
    Ts: float


@dataclass(frozen=True)
class SampleProgram:
    """The operations of one sample instant, in order."""

    outputs: tuple
    steps: tuple

    def step(self, leaf: int) -> Step:
        """The :class:`Step` of sampled leaf ``leaf``."""
        return next(s for s in self.steps if s.leaf == leaf)

    def describe(self) -> list:
        """The program as text, a line an operation (what the golden
        ``*.program.txt`` files hold)."""
        lines = ["phase 1: the outputs this sample applies, in signal order"]
        for o in self.outputs:
            reads = ", ".join(map(str, o.reads)) or "none"
            if not o.sampled:
                lines.append(f"  {o.name}: read inputs [{reads}]; output law")
            elif o.delay:
                lines.append(f"  {o.name}: if due[{o.due}]: y[k-{o.delay}] "
                             "from its delay line; else held")
            else:
                lines.append(f"  {o.name}: if due[{o.due}]: read inputs "
                             f"[{reads}]; output law y[k]; else held")
        lines.append("phase 2: each due block reads all its inputs and steps")
        for s in self.steps:
            step = {"euler": "x += Ts f(x, u) (explicit Euler)",
                    "discrete": "x = F(x, u) (its step map)",
                    None: "no state"}[s.rule]
            hold = "hold y[k] of phase 1" if s.delay == 0 else (
                f"store y[k] (output law), apply y[k-{s.delay}], shift "
                f"the {s.delay}-sample delay line")
            lines.append(f"  {s.name} if due[{s.due}] (Ts = {s.Ts:g} s): "
                         f"read inputs [0:{s.n_inputs}]; {step}; {hold}")
        return lines


def sample_program(structure, sampled, direct, evaluate=None
                   ) -> SampleProgram:
    """The :class:`SampleProgram` of a loop.

    Parameters
    ----------
    structure : LoopStructure
    sampled : sequence of int
        The sampled leaves, in the order of the ``due`` flags.
    direct : sequence of tuple
        Each leaf's inputs that reach its outputs directly (a sampled
        leaf's are replaced by those it feeds through at a sample).
    evaluate : collection of int, optional
        The leaves phase 1 evaluates: by default the sampled leaves and
        those their inputs read (the numba emitter); every leaf (the python
        engine); or the sampled leaves alone, the others being the
        controller's inputs (the C emitter).
    """
    leaves = structure.leaves
    place = {a: j for j, a in enumerate(sampled)}
    direct_s = [leaves[a].direct_inputs if a in place else tuple(direct[a])
                for a in range(len(leaves))]
    if evaluate is None:
        evaluate = structure.needed_for(sampled, direct_s) | set(sampled)
    outputs = tuple(
        Output(a, leaves[a].name, tuple(direct_s[a]), place.get(a),
               leaves[a].delay if a in place else 0)
        for a in structure.evaluation_order(direct_s) if a in evaluate)
    steps = tuple(
        Step(a, leaves[a].name, j, leaves[a].ninputs, leaves[a].n_discrete,
             leaves[a].n_held, leaves[a].delay,
             leaves[a].rule if leaves[a].n_discrete else None,
             float(leaves[a].Ts))
        for j, a in enumerate(sampled))
    return SampleProgram(outputs, steps)
