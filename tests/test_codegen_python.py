"""The generated numpy and CasADi functions against the independent evaluation, broadcasting,
no sympy at run time, CasADi serialisation and Jacobians."""

from __future__ import annotations

import importlib.util
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from codegen_reference import Reference, random_inputs
from conftest import STATION_NAMES
from fixturegen.codegen.spec import station_functions

POINTS = 1000
TOLERANCE = 1e-12


def load_module(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def arguments(spec, point):
    columns = {"tilt": 0, "index": 1, "A": 2, "lat": 3, "g": 4}
    return [point[:, 5:] if a.name == "deviations" else point[:, columns[a.name]] for a in spec.inputs]


def expected(reference, name, point):
    values = getattr(reference, name)(point)
    return values if isinstance(values, tuple) else (values,)


@pytest.mark.parametrize("station", STATION_NAMES)
def test_numpy_matches_independent_evaluation(rendered, derivations, station):
    out, _ = rendered
    module = load_module(out / station / "python" / f"{station}.py", f"gen_{station}")
    sd = derivations[station]
    point = random_inputs(sd, POINTS, seed=11)
    reference = Reference(sd)
    for spec in station_functions(sd):
        got = getattr(module, spec.name)(*arguments(spec, point))
        got = got if isinstance(got, tuple) else (got,)
        for argument, g, w in zip(spec.outputs, got, expected(reference, spec.name, point)):
            assert g.shape == (POINTS, *argument.python_shape)
            assert np.max(np.abs(g - w.reshape(g.shape))) <= TOLERANCE, (spec.name, argument.name)
        assert module.METADATA[spec.name]["inputs"][0][0] == spec.inputs[0].name


def test_numpy_broadcasts_scalars_with_arrays(rendered, derivations):
    out, _ = rendered
    module = load_module(out / "special45" / "python" / "special45.py", "gen_broadcast")
    sd = derivations["special45"]
    point = random_inputs(sd, 12, seed=3)
    tilt = point[:, 0].reshape(3, 4)
    f, w = module.reference(tilt, 0.3, 0.2, 0.6, 9.8, point[0, 5:])
    assert f.shape == (3, 4, 3) and w.shape == (3, 4, 3)
    f_one, _ = module.reference(tilt[1, 2], 0.3, 0.2, 0.6, 9.8, point[0, 5:])
    assert f_one.shape == (3,) and np.array_equal(f_one, f[1, 2])
    with pytest.raises(ValueError, match="deviations must have 2"):
        module.reference(0.0, 0.0, 0.0, 0.0, 9.8, [0.0])


def test_numpy_module_does_not_import_sympy(rendered):
    out, _ = rendered
    path = out / "special45" / "python" / "special45.py"
    code = (f"import importlib.util, sys\nspec = importlib.util.spec_from_file_location('m', {str(path)!r})\n"
            "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)\n"
            "m.reference(0.1, 0.2, 0.3, 0.4, 9.8, [0.01, 0.02])\n"
            "assert 'sympy' not in sys.modules and 'casadi' not in sys.modules, sorted(sys.modules)\n")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("station", STATION_NAMES)
def test_casadi_matches_independent_evaluation_and_serialisation(rendered, derivations, station):
    out, _ = rendered
    module = load_module(out / station / "casadi" / f"{station}_casadi.py", f"cas_{station}")
    sd = derivations[station]
    point = random_inputs(sd, POINTS, seed=13)
    reference = Reference(sd)
    functions = module.functions()
    for spec in station_functions(sd):
        function = functions[spec.name]
        assert function.name_in() == [a.name for a in spec.inputs]
        assert function.name_out() == [a.name for a in spec.outputs]
        loaded = ca.Function.load(str(out / station / "casadi" / f"{station}_{spec.name}.casadi"))
        batch = function.map(POINTS)
        args = [np.atleast_2d(a).T if a.ndim == 1 else a.T for a in arguments(spec, point)]
        got = batch(*args)
        got = got if isinstance(got, tuple) else (got,)
        again = loaded.map(POINTS)(*args)
        again = again if isinstance(again, tuple) else (again,)
        for argument, g, h, w in zip(spec.outputs, got, again, expected(reference, spec.name, point)):
            rows, cols = argument.shape
            # map stacks each point's (rows x cols) output side by side
            values = np.array(g).reshape(rows, POINTS, cols).transpose(1, 0, 2)
            assert np.max(np.abs(values - w.reshape(POINTS, rows, cols))) <= TOLERANCE, (spec.name, argument.name)
            assert np.array_equal(np.array(g), np.array(h)), "saved function differs from the built one"


def test_casadi_jacobians_agree_with_the_generated_jacobian(rendered, derivations):
    out, _ = rendered
    module = load_module(out / "special45" / "casadi" / "special45_casadi.py", "cas_jac")
    jacobians = module.jacobians()
    ours = module.functions()["reference_jacobian"]
    point = random_inputs(derivations["special45"], 20, seed=5)
    for row in point:
        args = [row[0], row[1], row[2], row[3], row[4], row[5:]]
        _, _, jf, jw = (np.array(v) for v in ours(*args))
        auto_f, auto_w = (np.array(v) for v in jacobians["reference"](*args))
        assert np.max(np.abs(jf - auto_f)) < 1e-14 and np.max(np.abs(jw - auto_w)) < 1e-18
