"""The 14 base minimal problems of Zhou & Roumeliotis, derived by code.

Paper: X. S. Zhou and S. I. Roumeliotis, "Determining the robot-to-robot 3D
relative pose using combinations of range and bearing measurements: 14
minimal problems and closed-form solutions to three of them", Section III,
Lemma 1, Fig. 2 and Table I.

Vocabulary
----------
At one time step the two robots record a non-empty subset of three
measurements (Section III): the distance ``d`` (1 constraint), robot 1's
bearing towards robot 2 ``b1`` (2 constraints) and robot 2's bearing towards
robot 1 ``b2`` (2 constraints). A **step set** is such a subset, a frozenset
of the names ``"d"``, ``"b1"``, ``"b2"``; there are seven (:data:`STEP_SETS`).
A **combination** is a tuple of step sets, one per time step that has
measurements, in time order. In the paper's notation time step ``t``
(1-based) pairs robot 1's pose ``{2t-1}`` with robot 2's pose ``{2t}``, so the
combination ``({"d","b1","b2"}, {"d"})`` is written ``{d12, b1, b2; d34}``
(:func:`paper_notation`).

A combination is **minimal** when it gives exactly 6 constraints, the 6 DoF
of the unknown initial transformation.

Lemma 1 (the two equivalences)
------------------------------
1. *Swap the robots*: every ``b1`` becomes ``b2`` and vice versa
   (:func:`swap_robots`).
2. *Reorder the time steps*: any permutation of the steps, in particular any
   step can become the first one.

Two combinations are therefore equivalent exactly when their multisets of
step sets agree up to a robot swap; :func:`canonical` returns one
representative key per class. ``markercl.minimal.reduce`` turns the
equivalences into transformations of a problem and its solution.

The expansion tree (Fig. 2)
---------------------------
:func:`expansion_tree` grows combinations one time step at a time, trying the
seven step sets in the paper's order, and prunes a node (an "X" of Fig. 2)
when it gives more than 6 constraints, or when a node of the same Lemma-1
class was met before. Leaves with exactly 6 constraints that survive are the
base systems, each kept in the form in which the tree first meets it; that is
the form Table I prints. Table I numbers them by the number of time steps,
then in tree order (:func:`base_systems`). ``tests/test_minimal_taxonomy.py``
checks the outcome against a transcription of Table I and against a
brute-force enumeration of all ordered combinations.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from functools import cache, lru_cache

__all__ = [
    "KINDS",
    "WEIGHT",
    "STEP_SETS",
    "N_UNKNOWNS",
    "Combination",
    "StepSet",
    "step_set",
    "constraints",
    "swap_robots",
    "canonical",
    "equivalence",
    "paper_notation",
    "parse_paper_notation",
    "TreeNode",
    "expansion_tree",
    "BaseSystem",
    "base_systems",
    "base_system",
    "classify",
    "enumerate_ordered",
]

StepSet = frozenset
Combination = tuple  # tuple[frozenset[str], ...]

#: The three measurements one time step can hold.
KINDS = ("d", "b1", "b2")
#: Constraints given by each measurement: a distance 1, a unit bearing 2.
WEIGHT = {"d": 1, "b1": 2, "b2": 2}
#: Unknowns of the problem: the 6 DoF of (C, p).
N_UNKNOWNS = 6


def step_set(*kinds: str) -> frozenset:
    """A step set from measurement names, e.g. ``step_set("d", "b1")``."""
    s = frozenset(kinds)
    bad = s - set(KINDS)
    if bad or not s:
        raise ValueError(f"a step set is a non-empty subset of {KINDS}, got {sorted(kinds)}")
    return s


#: The 7 step sets, in the order Section III-A lists them (and Fig. 2 expands them).
STEP_SETS = (
    step_set("d", "b1", "b2"),
    step_set("b1", "b2"),
    step_set("d", "b1"),
    step_set("d", "b2"),
    step_set("b1"),
    step_set("b2"),
    step_set("d"),
)
_ORDER = {s: i for i, s in enumerate(STEP_SETS)}


def constraints(comb: frozenset | Sequence[frozenset]) -> int:
    """Number of scalar constraints of a step set or of a combination."""
    if isinstance(comb, frozenset):
        return sum(WEIGHT[k] for k in comb)
    return sum(constraints(s) for s in comb)


def _swap_set(s: frozenset) -> frozenset:
    return frozenset({"b1": "b2", "b2": "b1"}.get(k, k) for k in s)


def swap_robots(comb: Sequence[frozenset]) -> tuple:
    """Lemma 1, operation 1: rename robot 1 as robot 2 and vice versa."""
    return tuple(_swap_set(s) for s in comb)


def _sorted_key(comb) -> tuple[int, ...]:
    return tuple(sorted(_ORDER[s] for s in comb))


def canonical(comb: Sequence[frozenset]) -> tuple[int, ...]:
    """Key of the Lemma-1 class of ``comb``: equal keys <=> equivalent combinations.

    The key is the sorted tuple of step-set indices (reordering the steps does
    not change it), minimised over the robot swap.
    """
    return min(_sorted_key(comb), _sorted_key(swap_robots(comb)))


def equivalence(comb: Sequence[frozenset], target: Sequence[frozenset]) -> str | None:
    """How ``comb`` turns into ``target`` by Lemma 1, or None if it does not.

    Returns ``"identical"``, ``"reorder"``, ``"swap"`` or ``"swap+reorder"``
    (the robots swapped first, then the steps reordered); ``"identical"`` and
    ``"reorder"`` are preferred to the swaps when both apply.
    """
    comb, target = tuple(comb), tuple(target)
    if comb == target:
        return "identical"
    if _sorted_key(comb) == _sorted_key(target):
        return "reorder"
    sw = swap_robots(comb)
    if sw == target:
        return "swap"
    if _sorted_key(sw) == _sorted_key(target):
        return "swap+reorder"
    return None


# --------------------------------------------------------------------------- notation


def paper_notation(comb: Sequence[frozenset]) -> str:
    """The paper's notation, e.g. ``{d12, b1, b2; d34}`` (steps separated by ``;``).

    Time step ``t`` (1-based) pairs poses ``i = 2t-1`` (robot 1) and
    ``j = 2t`` (robot 2): ``d_ij``, ``b_i`` (robot 1's bearing), ``b_j``
    (robot 2's bearing). Two-digit pose numbers get a comma, ``d9,10``.
    """
    parts = []
    for t, s in enumerate(comb, start=1):
        i, j = 2 * t - 1, 2 * t
        d = f"d{i}{j}" if j < 10 else f"d{i},{j}"
        names = [(d, "d"), (f"b{i}", "b1"), (f"b{j}", "b2")]
        parts.append(", ".join(name for name, k in names if k in s))
    return "{" + "; ".join(parts) + "}"


def parse_paper_notation(text: str) -> tuple:
    """Inverse of :func:`paper_notation`: ``"{b1, b2; d34; d56}"`` -> combination.

    Steps are separated by ``;``, measurements of one step by ``,``. Each
    token names its poses, which must match the step it is written in
    (``d34``, ``b3``, ``b4`` at step 2); underscores and braces as in
    ``d_{12}`` or ``d_{9,10}`` are accepted.
    """
    body = text.strip()
    if body.startswith("{") and body.endswith("}"):
        body = body[1:-1]
    body = body.replace("_", "").replace("{", "").replace("}", "").replace(" ", "")
    body = re.sub(r"d(\d{1,2}),(\d{1,2})(?=[;,]|$)", r"d\1\2", body)  # d9,10 -> d910 before splitting
    comb = []
    for t, part in enumerate(body.split(";"), start=1):
        i, j = 2 * t - 1, 2 * t
        kinds = []
        for tok in filter(None, part.split(",")):
            if re.fullmatch(r"d\d+", tok):
                if tok[1:] != f"{i}{j}":
                    raise ValueError(f"{tok!r} at time step {t} of {text!r}: expected d{i}{j}")
                kinds.append("d")
            elif re.fullmatch(r"b\d+", tok):
                k = int(tok[1:])
                if k not in (i, j):
                    raise ValueError(f"{tok!r} at time step {t} of {text!r}: expected b{i} or b{j}")
                kinds.append("b1" if k == i else "b2")
            else:
                raise ValueError(f"cannot read {tok!r} in {text!r}")
        if len(set(kinds)) != len(kinds):
            raise ValueError(f"time step {t} of {text!r} repeats a measurement")
        comb.append(step_set(*kinds))
    return tuple(comb)


# --------------------------------------------------------------------------- the tree


@dataclass(frozen=True)
class TreeNode:
    """One node of the expansion tree of Fig. 2.

    ``verdict`` is one of

    * ``"expand"``: fewer than 6 constraints, first of its class: expanded;
    * ``"base"``: exactly 6 constraints, first of its class: base system
      ``system``;
    * ``"overdetermined"``: more than 6 constraints (removed, Fig. 2(a));
    * ``"equivalent"``: a node of the same Lemma-1 class came first;
      ``equivalent_to`` is that node's combination and ``how`` the
      operation (``"reorder"``, ``"swap"``, ``"swap+reorder"``), ``system``
      its base system when it is a leaf.
    """

    combination: tuple
    verdict: str
    children: tuple = ()
    system: int | None = None
    equivalent_to: tuple | None = None
    how: str | None = None

    @property
    def notation(self) -> str:
        """The combination in the paper's notation (Table I)."""
        return paper_notation(self.combination)

    def walk(self) -> Iterator[TreeNode]:
        """This node and all its descendants, depth first, in tree order."""
        yield self
        for c in self.children:
            yield from c.walk()


@dataclass(frozen=True)
class BaseSystem:
    """One base minimal system (one row of Table I)."""

    number: int
    combination: tuple
    root: int  # index into STEP_SETS of the root it grows from (Fig. 2 (a)-(e))
    discovery: int  # position in the depth-first walk of the tree

    @property
    def notation(self) -> str:
        """The combination in the paper's notation (Table I)."""
        return paper_notation(self.combination)

    @property
    def n_steps(self) -> int:
        """Number of time steps of the system."""
        return len(self.combination)

    def __repr__(self) -> str:
        return f"BaseSystem({self.number}, {self.notation})"


def _grow(comb: tuple, seen: dict, leaves: list) -> TreeNode:
    """Build the subtree under ``comb`` (already accepted for expansion)."""
    children = []
    for s in STEP_SETS:
        child = comb + (s,)
        n = constraints(child)
        if n > N_UNKNOWNS:
            children.append(TreeNode(child, "overdetermined"))
            continue
        key = canonical(child)
        if key in seen:
            first = seen[key]
            children.append(
                TreeNode(child, "equivalent", equivalent_to=first[0], how=equivalence(child, first[0]), system=first[1])
            )
            continue
        if n == N_UNKNOWNS:
            leaves.append(child)
            seen[key] = (child, len(leaves))  # provisional id = discovery order
            children.append(TreeNode(child, "base", system=len(leaves)))
        else:
            seen[key] = (child, None)
            children.append(_grow(child, seen, leaves))
    return TreeNode(comb, "expand", tuple(children))


def _build():
    seen: dict = {}
    leaves: list = []
    roots = []
    for s in STEP_SETS:
        comb = (s,)
        key = canonical(comb)
        if key in seen:  # {d, b2} and {b2}: swap of {d, b1} and {b1} (Section III-A)
            first = seen[key]
            roots.append(TreeNode(comb, "equivalent", equivalent_to=first[0], how=equivalence(comb, first[0])))
            continue
        seen[key] = (comb, None)
        roots.append(_grow(comb, seen, leaves))
    # Table I numbering: by number of time steps, then in tree order (stable sort)
    order = sorted(range(len(leaves)), key=lambda k: len(leaves[k]))
    number_of = {order[n]: n + 1 for n in range(len(order))}  # discovery index -> Table I number

    def renumber(node: TreeNode) -> TreeNode:
        system = None if node.system is None else number_of[node.system - 1]
        return TreeNode(
            node.combination,
            node.verdict,
            tuple(renumber(c) for c in node.children),
            system,
            node.equivalent_to,
            node.how,
        )

    roots = tuple(renumber(r) for r in roots)
    systems = []
    for k in order:
        comb = leaves[k]
        systems.append(BaseSystem(number_of[k], comb, _ORDER[comb[0]], k))
    return roots, tuple(systems)


@lru_cache(maxsize=1)
def _cached():
    return _build()


def expansion_tree() -> tuple[TreeNode, ...]:
    """The seven root nodes of Fig. 2 (two of them pruned by the robot swap)."""
    return _cached()[0]


def base_systems() -> tuple[BaseSystem, ...]:
    """The base systems, numbered as in Table I (derived from the tree, not listed)."""
    return _cached()[1]


def base_system(number: int) -> BaseSystem:
    """Base system ``number`` (1-based, Table I)."""
    systems = base_systems()
    if not 1 <= number <= len(systems):
        raise ValueError(f"there are {len(systems)} base systems, got {number}")
    return systems[number - 1]


@cache
def _class_index() -> dict:
    return {canonical(s.combination): s for s in base_systems()}


def classify(comb: Sequence[Iterable[str]]) -> BaseSystem | None:
    """The base system equivalent to ``comb``; None when it is not minimal."""
    comb = tuple(frozenset(s) for s in comb)
    if constraints(comb) != N_UNKNOWNS:
        return None
    return _class_index().get(canonical(comb))


def enumerate_ordered(max_constraints: int = N_UNKNOWNS) -> Iterator[tuple]:
    """Every ordered combination of the 7 step sets with at most ``max_constraints``.

    This is the paper's "naive analysis" (at most 6 time steps, 7 choices
    each) without the pruning; used to check that the tree misses nothing.
    """
    for n in range(1, max_constraints + 1):
        for comb in itertools.product(STEP_SETS, repeat=n):
            if constraints(comb) <= max_constraints:
                yield comb
