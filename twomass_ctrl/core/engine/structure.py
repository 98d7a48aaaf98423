"""A loop's structure, decoded once from python-control's connection maps.

:class:`LoopStructure` is the one place that reads an interconnect's
``connect_map``, ``input_map`` and ``output_map``. Nested interconnects are
flattened to their leaf blocks; every leaf input and every loop output
becomes a linear combination of leaf outputs ``Y`` and loop inputs ``u``::

    U = MY @ Y + MU @ u          (leaf inputs)
    y = NY @ Y + NU @ u          (loop outputs)

Code generation (:mod:`.codegen`), :func:`close_loop` and
the parameter lookup all use it, so the maps are decoded in one way only.
"""

from __future__ import annotations

import graphlib
from dataclasses import dataclass

import control as ct
import numpy as np
import scipy.linalg

from ..blocks import EngineError

__all__ = ["EngineError", "LoopStructure", "close_loop", "leaf_systems",
           "param_specs", "unconnected_inputs"]


def leaf_systems(sys) -> list:
    """All non-interconnect subsystems of ``sys``, depth first, in order."""
    if isinstance(sys, ct.InterconnectedSystem):
        return [leaf for sub in sys.syslist for leaf in leaf_systems(sub)]
    return [sys]


def param_specs(sys) -> dict:
    """Allowed ranges of every parameter that a system's blocks declare
    (``param_specs`` of :class:`~twomass_ctrl.core.blocks.BlockSystem` leaves)."""
    specs = {}
    for leaf in leaf_systems(sys):
        specs.update(getattr(leaf, "param_specs", {}))
    return specs


def _maps(sys):
    """Leaves and the linear maps ``(MY, MU, NY, NU)`` of a (nested)
    interconnect; see the module notes."""
    if not isinstance(sys, ct.InterconnectedSystem):
        m, q = sys.ninputs, sys.noutputs
        return [sys], np.zeros((m, q)), np.eye(m), np.eye(q), np.zeros((q, m))
    parts = [_maps(s) for s in sys.syslist]
    leaves = [leaf for p in parts for leaf in p[0]]
    MYb, MUb, NYb, NUb = (scipy.linalg.block_diag(*[p[i] for p in parts])
                          for i in range(1, 5))
    Cm, Bin = sys.connect_map, sys.input_map
    n_sub_out = Cm.shape[1]
    # a subsystem's inputs feed its outputs directly (NUb) when it is itself
    # an interconnect with inputs passed through: solve that algebraic
    # relation once, here
    lhs = np.eye(Cm.shape[0]) - Cm @ NUb
    try:
        solve = np.linalg.solve(lhs, np.hstack([Cm @ NYb, Bin]))
    except np.linalg.LinAlgError:
        raise EngineError(f"{sys.name!r}: an algebraic loop of direct "
                          "connections has no unique solution") from None
    nY = NYb.shape[1]
    Usub_Y, Usub_u = solve[:, :nY], solve[:, nY:]
    MY = MYb + MUb @ Usub_Y
    MU = MUb @ Usub_u
    O1, O2 = sys.output_map[:, :n_sub_out], sys.output_map[:, n_sub_out:]
    NY = O1 @ (NYb + NUb @ Usub_Y) + O2 @ Usub_Y
    NU = O1 @ NUb @ Usub_u + O2 @ Usub_u
    return leaves, MY, MU, NY, NU


def _offsets(sizes) -> tuple:
    return tuple(int(v) for v in np.concatenate(([0], np.cumsum(sizes))))


@dataclass(frozen=True, eq=False)
class LoopStructure:
    """Leaves, signal offsets and linear maps of an interconnect.

    Attributes
    ----------
    system : control.InputOutputSystem
        The decoded system.
    leaves : tuple
        Its non-interconnect blocks, in state order.
    MY, MU, NY, NU : ndarray
        ``U = MY Y + MU u`` (leaf inputs), ``y = NY Y + NU u`` (outputs).
    x_off, u_off, y_off : tuple of int
        Offsets of each leaf's states, inputs and outputs in the stacked
        vectors (``len(leaves) + 1`` entries).
    """

    system: object
    leaves: tuple
    MY: np.ndarray
    MU: np.ndarray
    NY: np.ndarray
    NU: np.ndarray
    x_off: tuple
    u_off: tuple
    y_off: tuple

    @classmethod
    def of(cls, sys) -> "LoopStructure":
        """Decode ``sys`` (an interconnect, or any IO system as one leaf)."""
        leaves, MY, MU, NY, NU = _maps(sys)
        return cls(sys, tuple(leaves), MY, MU, NY, NU,
                   _offsets([leaf.nstates for leaf in leaves]),
                   _offsets([leaf.ninputs for leaf in leaves]),
                   _offsets([leaf.noutputs for leaf in leaves]))

    # ----------------------------------------------------------- lookups
    def locate(self, kind: str, index: int) -> tuple:
        """``(leaf number, local index)`` of a stacked ``'input'``,
        ``'output'`` or ``'state'`` index."""
        off = {"input": self.u_off, "output": self.y_off,
               "state": self.x_off}[kind]
        k = int(np.searchsorted(off, index, side="right")) - 1
        return k, index - off[k]

    def label(self, kind: str, index: int) -> str:
        """``'block.signal'`` of a stacked input, output or state index."""
        k, j = self.locate(kind, index)
        leaf = self.leaves[k]
        labels = {"input": leaf.input_labels, "output": leaf.output_labels,
                  "state": leaf.state_labels}[kind]
        return f"{leaf.name}.{labels[j]}"

    def input_terms(self, row: int) -> list:
        """Leaf input ``row`` as ``[(kind, index, gain)]``, kind ``'Y'`` (a
        leaf output) or ``'u'`` (a loop input)."""
        return [("Y", int(j), float(self.MY[row, j]))
                for j in np.nonzero(self.MY[row])[0]] + \
            [("u", int(j), float(self.MU[row, j]))
             for j in np.nonzero(self.MU[row])[0]]

    def output_terms(self, row: int) -> list:
        """Loop output ``row`` as ``[(kind, index, gain)]``."""
        return [("Y", int(j), float(self.NY[row, j]))
                for j in np.nonzero(self.NY[row])[0]] + \
            [("u", int(j), float(self.NU[row, j]))
             for j in np.nonzero(self.NU[row])[0]]

    def producers(self, rows) -> set:
        """Leaves whose outputs feed any of the stacked leaf-input rows."""
        out = set()
        for r in rows:
            for j in np.nonzero(self.MY[r])[0]:
                out.add(self.locate("output", int(j))[0])
        return out

    # ------------------------------------------------------------ order
    def evaluation_order(self, direct_inputs) -> list:
        """Leaves in an order where each output is computed after the
        outputs it reads directly.

        Parameters
        ----------
        direct_inputs : list of tuple of int
            Per leaf, the local indices of the inputs its output depends on
            directly (its feedthrough).

        Raises
        ------
        EngineError
            If the feedthrough blocks form an algebraic loop (names them).
        """
        graph = graphlib.TopologicalSorter()
        for a, direct in enumerate(direct_inputs):
            rows = [self.u_off[a] + i for i in direct]
            graph.add(a, *sorted(self.producers(rows)))
        try:
            order = list(graph.static_order())
        except graphlib.CycleError as err:
            cycle = err.args[1]
            names = list(dict.fromkeys(self.leaves[a].name
                                       for a in sorted(set(cycle))))
            raise EngineError("algebraic loop through the feedthrough "
                              f"blocks: {', '.join(names)}") from None
        # graphlib's order among independent nodes is an implementation
        # detail; the generated source must not depend on it (disk cache)
        rank = {a: i for i, a in enumerate(order)}
        depth = {}
        for a in order:
            rows = [self.u_off[a] + i for i in direct_inputs[a]]
            depth[a] = 1 + max((depth[b] for b in self.producers(rows)),
                               default=-1)
        return sorted(order, key=lambda a: (depth[a], a, rank[a]))

    def needed_for(self, leaves_with_update, direct_inputs) -> set:
        """Leaves whose outputs a derivative needs, directly or through
        feedthrough blocks (the right-hand side evaluates only these)."""
        return self._closure(
            self.producers(r for a in leaves_with_update
                           for r in range(self.u_off[a], self.u_off[a + 1])),
            direct_inputs)

    def needed_for_outputs(self, direct_inputs) -> set:
        """Leaves whose outputs the loop's outputs read, with the
        feedthrough blocks they depend on."""
        return self._closure(
            {self.locate("output", int(j))[0]
             for j in np.nonzero(np.any(self.NY != 0, axis=0))[0]},
            direct_inputs)

    def _closure(self, seeds, direct_inputs) -> set:
        """``seeds`` and every leaf whose output they read through their
        direct (feedthrough) inputs, transitively."""
        need, todo = set(), list(seeds)
        while todo:
            b = todo.pop()
            if b in need:
                continue
            need.add(b)
            rows = [self.u_off[b] + i for i in direct_inputs[b]]
            todo.extend(self.producers(rows))
        return need


def unconnected_inputs(structure: LoopStructure) -> list:
    """``(block name, input name)`` of every leaf input nothing drives
    (python-control leaves it at zero: ``check_unused=False`` hides it)."""
    out = []
    for r in range(structure.u_off[-1]):
        if not structure.input_terms(r):
            k, i = structure.locate("input", r)
            leaf = structure.leaves[k]
            out.append((leaf.name, leaf.input_labels[i]))
    return out


def close_loop(loop, *sources, name=None):
    """Attach source blocks to a loop's external inputs, in one level.

    Length: the loop's connections, inputs and outputs rewired in one pass
    each, as python-control's interconnect takes them.

    Parameters
    ----------
    loop : control.InputOutputSystem
        The loop; an ``InterconnectedSystem`` is rebuilt flat from its leaf
        blocks (no nesting, so python-control does not re-solve an inner
        interconnect on every call), anything else is wrapped.
    *sources : IO systems without inputs
        Each output feeds the loop input of the same name.
    name : str, optional
        Name of the result (default: the loop's).

    Returns
    -------
    control.InterconnectedSystem
        The loop's outputs and states, with the inputs no source covers left
        as external inputs, and the sources' params merged in.
    """
    name = name or loop.name
    params = {k: v for src in sources for k, v in src.params.items()}
    params.update(loop.params)
    provided = {}
    for src in sources:
        if src.ninputs:
            raise ValueError(f"source {src.name!r} has inputs; a source "
                             "block must have none")
        for j, label in enumerate(src.output_labels):
            provided[label] = (src, j)
    ext_inputs = [u for u in loop.input_labels if u not in provided]
    if len(ext_inputs) == loop.ninputs:
        return loop         # nothing to attach (e.g. an already closed loop)
    s = LoopStructure.of(loop)
    leaves = s.leaves

    def term(kind, j, gain):
        if kind == "Y":
            k, i = s.locate("output", j)
            return (leaves[k].name, leaves[k].output_labels[i], gain)
        label = loop.input_labels[j]
        src, i = provided[label]
        return (src.name, src.output_labels[i], gain)

    connections, inplist = [], [[] for _ in ext_inputs]
    for r in range(s.u_off[-1]):
        k, i = s.locate("input", r)
        target = (leaves[k].name, leaves[k].input_labels[i])
        for kind, j, gain in s.input_terms(r):
            if kind == "u" and loop.input_labels[j] not in provided:
                inplist[ext_inputs.index(loop.input_labels[j])].append(
                    (*target, gain))
            else:
                connections.append([".".join(target), term(kind, j, gain)])

    outlist = []
    for r in range(s.NY.shape[0]):
        terms = []
        for kind, j, gain in s.output_terms(r):
            if kind == "u" and loop.input_labels[j] not in provided:
                # a loop input reported as an output: name the leaf input
                # that receives it as it is
                rows = [q for q in range(s.u_off[-1])
                        if s.input_terms(q) == [("u", j, 1.0)]]
                if not rows:
                    raise EngineError(
                        f"output {loop.output_labels[r]!r} of {loop.name!r} "
                        "passes an input through that no block receives")
                k, i = s.locate("input", rows[0])
                terms.append((leaves[k].name, leaves[k].input_labels[i],
                              gain))
            else:
                terms.append(term(kind, j, gain))
        outlist.append(terms)
    # the loop's own unused signals were the loop author's choice: no warning
    return ct.interconnect(
        [*leaves, *sources], connections=connections, inplist=inplist,
        check_unused=False, inputs=ext_inputs, outlist=outlist,
        outputs=loop.output_labels, name=name, params=params,
        states=loop.state_labels
        if isinstance(loop, ct.InterconnectedSystem) else None)
