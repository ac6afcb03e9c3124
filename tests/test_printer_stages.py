"""The printer's stages one at a time, on small expressions: what goes in, what comes out (so a change
to one stage shows which stage broke), and a value check of the whole lowering that catches a wrong
order of temporaries, which the golden files see only as text."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from fixturegen.codegen.printer import (TEMPORARY_PREFIX, ExpressionPrinter, common_subexpressions, fold_trivial,
                                        freeze_constants, hoist_trig, lower, prepend_offset_trig, renumber,
                                        _fewer_negations)
from fixturegen.codegen.spec import station_functions

a, b, x, y = sp.symbols("a b x y", real=True)


def test_hoist_trig_names_one_symbol_per_sin_and_cos_and_splits_constant_offsets():
    hoisted = hoist_trig([sp.sin(a) * sp.cos(a) + x, sp.cos(b + sp.pi / 4)], split_offsets=True)
    assert hoisted.angles == [a, b]  # b + pi/4 is b's pair turned by exact constants
    assert not any(e.atoms(sp.sin, sp.cos) for e in hoisted.expressions)
    s_a, c_a = sp.Symbol("s_a", real=True), sp.Symbol("c_a", real=True)
    assert hoisted.expressions[0] == s_a * c_a + x
    definitions = dict(hoisted.derived)
    c_q = hoisted.expressions[1]
    s_b, c_b = sp.Symbol("s_b", real=True), sp.Symbol("c_b", real=True)
    assert sp.simplify(definitions[c_q] - (c_b - s_b) * sp.sqrt(2) / 2) == 0
    # Without splitting, the compound angle is an angle of its own, local q0.
    plain = hoist_trig([sp.cos(b + sp.pi / 4)], split_offsets=False)
    assert plain.compound == [("q0", b + sp.pi / 4)] and plain.derived == []


def test_freeze_constants_turns_irrationals_into_symbols_with_exact_values():
    constants = {}
    (frozen,), derived = freeze_constants([x * sp.sqrt(2) / 2 + y], [], constants)
    assert not frozen.has(sp.sqrt(2)) and len(constants) == 1  # one symbol stands for the irrational
    assert sp.simplify(frozen.xreplace(constants) - (x * sp.sqrt(2) / 2 + y)) == 0
    assert derived == []


def test_common_subexpressions_computes_a_repeated_product_once_and_returns_bindings():
    u = sp.Symbol("u", real=True)
    temporaries, reduced, bound = common_subexpressions([x + 1, (x * y + 1) ** 2, (x * y + 1) * a], [u])
    assert bound[0][0] == u and bound[0][1] == x + 1
    assert len(reduced) == 2
    shared = [s for s, e in temporaries if e == x * y + 1]
    assert len(shared) == 1 and all(shared[0] in e.free_symbols for e in reduced)


def test_fold_trivial_folds_constants_and_aliases_and_orders_by_dependency():
    t = sp.symbols(f"{TEMPORARY_PREFIX}0:4", real=True)
    k = sp.Symbol("k_c", real=True)
    definitions = [(t[0], t[2] * y), (t[1], k * 2), (t[2], x + a), (t[3], x)]
    folded, kept = fold_trivial(definitions, {k: sp.sqrt(3)})
    assert folded == {t[1]: 2 * k, t[3]: x}
    assert [s for s, _ in kept] == [t[2], t[0]]  # t0 uses t2: t2 first


def test_renumber_gives_gapless_names_in_order_and_substitutes_folded_symbols():
    old = sp.symbols("w5 w9", real=True)
    kept = [(old[1], x + a), (old[0], old[1] * y)]
    temporaries, reduced = renumber(kept, {sp.Symbol("w7", real=True): x}, [old[0] + sp.Symbol("w7", real=True)])
    t0, t1 = sp.symbols(f"{TEMPORARY_PREFIX}0 {TEMPORARY_PREFIX}1", real=True)
    assert temporaries == [(t0, x + a), (t1, t0 * y)]
    assert reduced == [t1 + x]


def test_prepend_offset_trig_keeps_only_the_used_and_outputs_read_existing_temporaries():
    s_q, c_q, t0 = sp.symbols(f"s_q0 c_q0 {TEMPORARY_PREFIX}0", real=True)
    temporaries, reduced = prepend_offset_trig([(s_q, a), (c_q, b)], [(t0, s_q * x)], [s_q * x, y])
    assert temporaries == [(s_q, a), (t0, s_q * x)]  # c_q0 unused: dropped
    assert reduced == [t0, y]


def test_fewer_negations_prints_fewer_minus_signs_and_keeps_every_value():
    t0 = sp.Symbol(f"{TEMPORARY_PREFIX}0", real=True)
    temporaries, outputs = [(t0, -x - y)], [-t0 * a, -t0 * b]

    def count(temps, outs):
        printer = ExpressionPrinter(lambda v: v, {})
        for expression in [e for _, e in temps] + outs:
            printer.print(expression)
        return printer.ops.neg

    new_temps, new_outs = _fewer_negations(temporaries, outputs, {})
    assert count(new_temps, new_outs) < count(temporaries, outputs)
    values = {x: 0.3, y: -1.7, a: 2.5, b: -0.25}
    for before, after in zip(outputs, new_outs):
        assert float(before.subs(t0, temporaries[0][1]).subs(values)) == float(after.subs(t0, new_temps[0][1]).subs(values))


def evaluate_model(model, values: dict) -> list[float]:
    """Run a CodeModel's statements in order, as the generated code does, with math's sin/cos."""
    env = {**{s: float(v) for s, v in values.items()}, **{s: float(v) for s, v in model.constants.items()}}
    for name, argument, i in model.unpack:
        env[sp.Symbol(name, real=True)] = float(values[argument.value[i]])
    angle_values = {}
    for name, angle in model.angles:
        angle_values[name] = float(angle.xreplace(env))
    for trig in model.trig:
        angle = angle_values.get(trig.angle, env.get(sp.Symbol(trig.angle, real=True)))
        if angle is None:
            angle = float(next(v for s, v in env.items() if s.name == trig.angle))
        env[sp.Symbol(trig.name, real=True)] = (math.sin if trig.function == "sin" else math.cos)(angle)
    for symbol, expression in model.temporaries:
        missing = expression.free_symbols - set(env)
        assert not missing, f"{symbol} uses {missing} before they are defined"
        env[symbol] = float(expression.xreplace(env))
    return [float(expression.xreplace(env)) for _, _, expression in model.outputs]


@pytest.mark.parametrize("station", ["flat", "special45"])
def test_lowered_statements_compute_the_spec_outputs_and_a_swap_of_temporaries_is_caught(derivations, station):
    spec = next(s for s in station_functions(derivations[station]) if s.name == "reference")
    model = lower(spec)
    rng = np.random.default_rng(4)
    outputs = [e.xreplace(model.constants) for e in spec.output_expressions()]  # Omega and the like: exact
    symbols = sorted(set().union(*[e.free_symbols for e in outputs]), key=lambda s: s.name)
    for _ in range(5):
        values = {s: rng.uniform(-1.5, 1.5) for s in symbols}
        want = [float(e.xreplace(values)) for e in outputs]
        np.testing.assert_allclose(evaluate_model(model, values), want, rtol=0, atol=1e-12)
    # The mutation the issue names: two temporaries' definitions swapped. The check fails on it.
    swapped = lower(spec)
    (s0, e0), (s1, e1) = swapped.temporaries[-2], swapped.temporaries[-1]
    swapped.temporaries[-2:] = [(s0, e1), (s1, e0)]
    values = {s: rng.uniform(-1.5, 1.5) for s in symbols}
    want = [float(e.xreplace(values)) for e in outputs]
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(evaluate_model(swapped, values), want, rtol=0, atol=1e-12)
