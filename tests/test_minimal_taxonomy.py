"""Table I of Zhou & Roumeliotis comes out of the expansion tree + Lemma 1, not out of a list."""

import itertools

import pytest

from markercl.minimal.taxonomy import (
    N_UNKNOWNS,
    STEP_SETS,
    base_system,
    base_systems,
    canonical,
    classify,
    constraints,
    enumerate_ordered,
    equivalence,
    expansion_tree,
    paper_notation,
    parse_paper_notation,
    swap_robots,
)

# Table I, transcribed cell by cell from the paper's text (columns t1 .. t6).
TABLE_I = {
    1: ["d12, b1, b2", "d34"],
    2: ["b1, b2", "b3"],
    3: ["d12, b1", "d34, b3"],
    4: ["d12, b1", "d34, b4"],
    5: ["b1, b2", "d34", "d56"],
    6: ["d12, b1", "b3", "d56"],
    7: ["d12, b1", "b4", "d56"],
    8: ["b1", "b3", "b5"],
    9: ["b1", "b3", "b6"],
    10: ["d12, b1", "d34", "d56", "d78"],
    11: ["b1", "b3", "d56", "d78"],
    12: ["b1", "b4", "d56", "d78"],
    13: ["b1", "d34", "d56", "d78", "d9,10"],
    14: ["d12", "d34", "d56", "d78", "d9,10", "d11,12"],
}


def table_i():
    return {n: parse_paper_notation("{" + "; ".join(cells) + "}") for n, cells in TABLE_I.items()}


def test_tree_yields_exactly_the_classes_of_table_i():
    derived = {canonical(s.combination) for s in base_systems()}
    table = {canonical(c) for c in table_i().values()}
    assert len(base_systems()) == 14 and len(table) == 14
    assert derived == table


def test_tree_yields_table_i_rows_in_table_i_form_and_numbering():
    for number, comb in table_i().items():
        s = base_system(number)
        assert s.combination == comb, (number, s.notation, paper_notation(comb))
        assert constraints(s.combination) == N_UNKNOWNS


def test_brute_force_every_ordered_combination_reduces_to_one_of_the_14():
    """The paper's naive 7^6 analysis: every minimal ordered combination falls in a tree class."""
    classes = {}
    n_minimal = 0
    for comb in enumerate_ordered():
        if constraints(comb) != N_UNKNOWNS:
            assert classify(comb) is None
            continue
        n_minimal += 1
        s = classify(comb)
        assert s is not None, paper_notation(comb)
        assert equivalence(comb, s.combination) is not None
        classes.setdefault(canonical(comb), set()).add(s.number)
    assert all(len(v) == 1 for v in classes.values())
    assert {next(iter(v)) for v in classes.values()} == set(range(1, 15))
    assert len(classes) == 14 and n_minimal > 14


def test_brute_force_classes_are_exactly_the_lemma_1_orbits():
    """Two minimal ordered combinations share a class iff a swap and/or a permutation maps one to the other."""
    minimal = [c for c in enumerate_ordered() if constraints(c) == N_UNKNOWNS]
    by_class = {}
    for c in minimal:
        by_class.setdefault(canonical(c), []).append(c)
    for members in by_class.values():
        rep = members[0]
        orbit = set()
        for cand in (rep, swap_robots(rep)):
            orbit.update(itertools.permutations(cand))
        assert set(members) == orbit


@pytest.mark.parametrize(
    "comb, verdict, system, how",
    [
        # Fig. 2(a): everything but {d34} after {d12, b1, b2} is over-determined
        ("{d12, b1, b2; b3}", "overdetermined", None, None),
        # Fig. 2(b): {b4} is removed by exchanging the robots
        ("{b1, b2; b4}", "equivalent", 2, "swap"),
        # Fig. 2(c): the two second-level expansions of {d34}
        ("{d12, b1; d34; b5}", "equivalent", 6, "reorder"),
        ("{d12, b1; d34; b6}", "equivalent", 7, "reorder"),
        # Fig. 2(d)
        ("{b1; b4; b5}", "equivalent", 9, "reorder"),
        ("{b1; b4; b6}", "equivalent", 9, "swap+reorder"),
        ("{b1; b3, b4}", "equivalent", 2, "reorder"),
        # red boxes
        ("{b1, b2; d34; d56}", "base", 5, None),
        ("{d12; d34; d56; d78; d9,10; d11,12}", "base", 14, None),
    ],
)
def test_fig2_prunings(comb, verdict, system, how):
    nodes = {n.combination: n for r in expansion_tree() for n in r.walk()}
    node = nodes[parse_paper_notation(comb)]
    assert node.verdict == verdict
    assert node.system == system
    assert node.how == how


def test_first_step_roots_b2_and_d12_b2_are_removed_by_the_swap():
    roots = {r.combination[0]: r for r in expansion_tree()}
    assert len(roots) == len(STEP_SETS) == 7
    assert roots[frozenset({"b2"})].verdict == "equivalent" and roots[frozenset({"b2"})].how == "swap"
    assert roots[frozenset({"d", "b2"})].verdict == "equivalent"
    assert sum(r.verdict == "expand" for r in roots.values()) == 5


def test_notation_round_trip():
    for s in base_systems():
        assert parse_paper_notation(s.notation) == s.combination
    assert paper_notation(parse_paper_notation("{b1; d34; d56; d78; d9,10}")) == "{b1; d34; d56; d78; d9,10}"
    with pytest.raises(ValueError, match="expected d34"):
        parse_paper_notation("{b1; d12}")
    with pytest.raises(ValueError, match="b3 or b4"):
        parse_paper_notation("{b1; b5}")
