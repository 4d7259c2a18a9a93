"""PROBLEM.json: parsing, validation messages that name the file and the field, and `markercl minimal`."""

import copy
import json
import re

import numpy as np
import pytest
from click.testing import CliRunner

from markercl.cli import cli
from markercl.minimal import (
    PoseFamily,
    ProblemError,
    load_problem,
    problem_from_dict,
    problem_to_dict,
    save_problem,
    solve_minimal,
)
from markercl.minimal.problem import ROTATION_TOL, UNIT_TOL
from markercl.minimal.simulate import closest_solution, measure, random_scenario
from tests.tolerances import POSE_EXACT_M, POSE_EXACT_RAD


def _scenario_and_dict(pattern, seed=0, n_steps=4):
    sc = random_scenario(np.random.default_rng(seed), n_steps)
    return sc, problem_to_dict(measure(sc, pattern))


S2_SWAPPED = {1: {"b2"}, 3: {"b1", "b2"}}  # {b2; ...; b7, b8}: System 2 after swap + reorder


def test_dict_round_trip():
    sc, obj = _scenario_and_dict({0: {"d", "b1", "b2"}, 2: {"d"}})
    p = problem_from_dict(obj, "x.json")
    assert problem_to_dict(p) == obj
    assert p.steps == (0, 2) and p.n_constraints == 6 and p.source == "x.json"


def test_file_round_trip(tmp_path):
    sc, obj = _scenario_and_dict(S2_SWAPPED)
    path = tmp_path / "PROBLEM.json"
    save_problem(problem_from_dict(obj), path)
    assert problem_to_dict(load_problem(path)) == obj


def _set(obj, path, value):
    """obj with obj[path] = value (path: keys/indices); value DELETE removes it."""
    obj = copy.deepcopy(obj)
    cur = obj
    for k in path[:-1]:
        cur = cur[k]
    if value is DELETE:
        del cur[path[-1]]
    else:
        cur[path[-1]] = value
    return obj


DELETE = object()
R_SCALED = (1.01 * np.eye(3)).tolist()
R_MIRROR = np.diag([1.0, 1.0, -1.0]).tolist()


@pytest.mark.parametrize(
    "path, value, key, match",
    [
        (("robot1",), DELETE, "robot1", "missing"),
        (("robot1",), {"p": [0, 0, 0]}, "robot1", "non-empty list of poses"),
        (("robot1", 1, "R"), R_SCALED, "robot1[1].R", "not a rotation matrix"),
        (("robot2", 2, "R"), R_MIRROR, "robot2[2].R", "det must be \\+1"),
        (("robot2", 1, "p"), [1.0, 2.0], "robot2[1].p", "expected 3 numbers"),
        (("robot2", 1, "p"), [1.0, "a", 2.0], "robot2[1].p[1]", "expected a number"),
        (("robot1", 0, "p"), [0.1, 0.0, 0.0], "robot1[0]", "step 0 must be the identity"),
        (("robot1", 1, "q"), [0, 0, 0, 1], "robot1[1]", "unknown key"),
        (("measurements", 0, "b3"), [1, 0, 0], "measurements[0]", "unknown key.*'b3'"),
        (("measurements", 0, "step"), DELETE, "measurements[0]", 'missing "step"'),
        (("measurements", 0, "step"), -1, "measurements[0].step", "integer >= 0"),
        (("measurements", 0, "step"), 1.5, "measurements[0].step", "integer >= 0"),
        (("measurements", 0, "step"), 3, "measurements[1].step", "step 3 appears twice \\(also measurements\\[0\\]\\)"),
        (("measurements", 1, "step"), 9, "measurements[1].step", 'step 9 has no pose: "robot1" lists 4'),
        (("measurements", 0, "d"), -2.0, "measurements[0].d", "distance must be positive"),
        (("measurements", 0, "d"), "far", "measurements[0].d", "expected a number"),
        (("measurements", 0, "d"), float("nan"), "measurements[0].d", "finite"),
        (("measurements", 1, "b1"), [0.0, 0.0, 2.0], "measurements[1].b1", "unit vector, got norm 2"),
        (("measurements",), [], "measurements", "non-empty list"),
    ],
)
def test_malformed_problems_name_the_field(path, value, key, match):
    sc, obj = _scenario_and_dict({1: {"d"}, 3: {"b1", "b2"}})
    with pytest.raises(ProblemError, match=match) as exc:
        problem_from_dict(_set(obj, path, value), "PROBLEM.json")
    assert exc.value.key == key
    assert str(exc.value).startswith(f"PROBLEM.json: {key}: ")


def test_step_without_measurement_is_refused():
    sc, obj = _scenario_and_dict({1: {"d"}, 3: {"b1", "b2"}})
    obj["measurements"].append({"step": 2})
    with pytest.raises(ProblemError, match="step 2 has no measurement"):
        problem_from_dict(obj, "P.json")


def test_pose_list_of_robot2_too_short():
    sc, obj = _scenario_and_dict({1: {"d"}, 3: {"b1", "b2"}})
    obj["robot2"] = obj["robot2"][:3]
    with pytest.raises(ProblemError, match='step 3 has no pose: "robot2" lists 3 pose'):
        problem_from_dict(obj, "P.json")


def test_nearly_unit_bearings_and_nearly_orthonormal_rotations_are_normalised():
    sc, obj = _scenario_and_dict({1: {"d"}, 3: {"b1", "b2"}})
    b = np.array(obj["measurements"][1]["b1"])
    obj["measurements"][1]["b1"] = (b * (1 + 0.5 * UNIT_TOL)).tolist()
    R = np.array(obj["robot1"][2]["R"])
    obj["robot1"][2]["R"] = np.round(R, 5).tolist()  # printed with 5 decimals
    assert np.max(np.abs(np.round(R, 5).T @ np.round(R, 5) - np.eye(3))) < ROTATION_TOL
    p = problem_from_dict(obj)
    assert abs(np.linalg.norm(p.measurements[1].b1) - 1) < 1e-15
    assert np.allclose(p.R1_k[2].T @ p.R1_k[2], np.eye(3), atol=1e-14)
    assert np.allclose(p.R1_k[2], R, atol=1e-5)


def test_top_level_errors(tmp_path):
    with pytest.raises(ProblemError, match="missing.json: file not found"):
        load_problem(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"robot1": [')
    with pytest.raises(ProblemError, match="bad.json: not valid JSON"):
        load_problem(bad)
    with pytest.raises(ProblemError, match="expected a JSON object"):
        problem_from_dict([1, 2], "l.json")
    sc, obj = _scenario_and_dict({1: {"d"}, 3: {"b1", "b2"}})
    obj["robots"] = []
    with pytest.raises(ProblemError, match="unknown top-level key"):
        problem_from_dict(obj, "l.json")


# --------------------------------------------------------------------------- the command line


def _write(tmp_path, obj, name="PROBLEM.json"):
    path = tmp_path / name
    path.write_text(json.dumps(obj))
    return path


def _run(*args):
    return CliRunner().invoke(cli, ["minimal", *map(str, args)])


def test_cli_prints_the_documented_json_with_the_truth(tmp_path):
    for seed in range(5):
        sc, obj = _scenario_and_dict(S2_SWAPPED, seed=seed)
        r = _run(_write(tmp_path, obj))
        assert r.exit_code == 0, r.output
        out = json.loads(r.stdout)
        assert set(out) == {"system", "solutions"} and out["system"] == 2
        assert r.stdout.count("\n") == 1  # one line
        for s in out["solutions"]:
            assert set(s) == {"p", "R"} and len(s["p"]) == 3 and np.array(s["R"]).shape == (3, 3)

        class Sol:
            def __init__(self, d):
                self.t_12, self.R_12 = np.array(d["p"]), np.array(d["R"])

        best, err = closest_solution([Sol(s) for s in out["solutions"]], sc)
        assert err[0] <= POSE_EXACT_RAD and err[1] <= POSE_EXACT_M


def test_cli_all_real_includes_the_sign_flipped_roots(tmp_path):
    # System 5 often has real roots with d12 < 0; --all-real prints them too
    for seed in range(40):
        sc, obj = _scenario_and_dict({0: {"b1", "b2"}, 1: {"d"}, 2: {"d"}}, seed=seed)
        result = solve_minimal(problem_from_dict(obj))
        if len(result.solutions) > len(result.feasible):
            break
    path = _write(tmp_path, obj)
    feasible = json.loads(_run(path).stdout)["solutions"]
    every = json.loads(_run(path, "--all-real").stdout)["solutions"]
    assert len(every) == len(result.solutions) > len(feasible) == len(result.feasible)


@pytest.mark.parametrize(
    "pattern, match",
    [
        ({0: {"b1", "b2"}, 1: {"d"}}, "5 constraints .*under-determined; a minimal problem needs exactly 6"),
        ({0: {"b1", "b2", "d"}, 2: {"b1", "b2"}}, "9 constraints .*over-determined; a minimal problem needs exactly 6"),
    ],
)
def test_cli_rejects_problems_it_cannot_solve(tmp_path, pattern, match):
    sc, obj = _scenario_and_dict(pattern, n_steps=5)
    r = _run(_write(tmp_path, obj))
    assert r.exit_code == 1
    assert "Traceback" not in r.output
    assert "PROBLEM.json" in r.output
    assert re.search(match, r.output), r.output


@pytest.mark.parametrize(
    "pattern, system", [({0: {"d", "b1"}, 1: {"d", "b1"}}, 3), ({2: {"d", "b2"}, 4: {"d", "b1"}}, 4)]
)
def test_cli_systems_3_and_4_print_the_family_that_holds_the_truth(tmp_path, pattern, system):
    sc, obj = _scenario_and_dict(pattern, n_steps=5)
    r = _run(_write(tmp_path, obj))
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["system"] == system and out["solutions"] == []
    assert set(out["family"]) == {"R0", "p0", "axis", "point", "inconsistency"}
    assert "only up to a rotation about the line" in r.stderr
    f = out["family"]
    fam = PoseFamily(np.array(f["R0"]), np.array(f["p0"]), np.array(f["axis"]), np.array(f["point"]))
    rot, pos = fam.distance_to(sc.R_12, sc.t_12)
    assert rot <= 1e-6 and pos <= 1e-6  # 6-decimal JSON input


def test_cli_names_the_faulty_field(tmp_path):
    sc, obj = _scenario_and_dict(S2_SWAPPED)
    obj["measurements"][0]["b2"] = [3.0, 0.0, 0.0]
    r = _run(_write(tmp_path, obj))
    assert r.exit_code == 1 and "Traceback" not in r.output
    assert "PROBLEM.json: measurements[0].b2: a bearing must be a unit vector" in r.output


def test_cli_no_real_solution_prints_an_empty_list_and_a_note(tmp_path):
    sc, obj = _scenario_and_dict({0: {"d", "b1", "b2"}, 1: {"d"}})
    obj["measurements"][1]["d"] = 1000.0  # beyond reach: Delta^2 < 0
    r = _run(_write(tmp_path, obj))
    assert r.exit_code == 0
    assert json.loads(r.stdout) == {"system": 1, "solutions": []}
    assert "delta_negative" in r.stderr


def test_cli_missing_file(tmp_path):
    r = _run(tmp_path / "nope.json")
    assert r.exit_code == 1 and "nope.json: file not found" in r.output


@pytest.mark.parametrize("system", range(1, 15))
def test_cli_answers_every_base_system_in_a_swapped_reordered_form(tmp_path, system):
    from markercl.minimal import base_system
    from markercl.minimal.taxonomy import swap_robots

    comb = swap_robots(base_system(system).combination)[::-1]  # robots swapped, steps reversed
    sc = random_scenario(np.random.default_rng(50 + system), len(comb) + 1)
    obj = problem_to_dict(measure(sc, dict(zip(range(1, len(comb) + 1), comb))))
    r = _run(_write(tmp_path, obj))
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["system"] == system
    assert set(out) == ({"system", "solutions", "family"} if system in (3, 4) else {"system", "solutions"})
    if system in (3, 4):
        return
    for s in out["solutions"]:
        assert set(s) == {"p", "R"}

    class Sol:
        def __init__(self, d):
            self.t_12, self.R_12 = np.array(d["p"]), np.array(d["R"])

    best, err = closest_solution([Sol(s) for s in out["solutions"]], sc)
    assert best is not None and err[0] <= POSE_EXACT_RAD and err[1] <= POSE_EXACT_M
