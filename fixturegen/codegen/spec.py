"""What each generated function computes: one FunctionSpec per function, built from a station's
derivation in one place (`station_functions`), shared by every backend.

Output expressions are built by pushing vectors through the station's canonical chain
(`P R_n ... R_1`, chain.SimpleChain) rather than by taking columns of the closed-form matrix: the
result is the same closed form, but the nesting is that of rotating a vector one elementary factor
at a time (4 multiplies and 2 adds each), which CSE keeps, so the code stays near the fewest
operations. Every expression uses only the chain's distinct angles, so each needs one sin/cos pair.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from ..derivation.chain import AXES, SimpleChain
from ..derivation.derive import OMEGA, StationDerivation
from ..model.symbols import AZIMUTH, G, INDEX, LAT, TILT

#: The earth rate as a symbol in output expressions (its value: derive.OMEGA, rad/s). A number
#: would be distributed over the sum it multiplies (one multiply per term instead of one).
OMEGA_SYMBOL = sp.Symbol("Omega", positive=True)


@dataclass(frozen=True)
class Argument:
    """One named input or output: a scalar or a vector of symbols, or a matrix of expressions."""

    name: str
    value: tuple  # input: tuple of sympy Symbols; output: tuple of expressions, row-major
    shape: tuple[int, int]  # (rows, columns); a vector is (n, 1)
    unit: str
    doc: str
    element_names: tuple[str, ...] = ()  # names of a vector input's elements (deviations)

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def is_scalar(self) -> bool:
        return self.shape == (1, 1) and not self.element_names

    @property
    def python_shape(self) -> tuple[int, ...]:
        """numpy's trailing shape of an output: (3,) for a vector, (3, 3) for a matrix."""
        return (self.shape[0],) if self.shape[1] == 1 else self.shape


@dataclass(frozen=True)
class FunctionSpec:
    """A function to generate: `name(inputs...) -> outputs...`, the same in every backend."""

    name: str  # without the station prefix
    summary: str
    inputs: tuple[Argument, ...]
    outputs: tuple[Argument, ...]
    #: Symbols that stand for exact constants (earth rate): kept symbolic so that sympy does not
    #: distribute them over sums, printed as literals.
    constants: tuple[tuple[sp.Symbol, sp.Expr], ...] = ()
    #: Optional straight-line form of the outputs: `structured` (flattened like the outputs) over
    #: the symbols of `bindings` (symbol, value; each value over earlier symbols). The outputs'
    #: `value`s stay the closed forms; lowering prints this form where it is given.
    bindings: tuple[tuple[sp.Symbol, sp.Expr], ...] = ()
    structured: tuple[sp.Expr, ...] = ()
    #: sin/cos of `x + c` (c constant) from those of x (printer.lower); off where the float build's
    #: accuracy has no room for the extra rounding (reference_jacobian's df_B_ddev: 2.02e-6 > 2e-6).
    split_offset_angles: bool = True

    def input_symbols(self) -> list[sp.Symbol]:
        return [s for argument in self.inputs for s in argument.value]

    def output_expressions(self) -> list[sp.Expr]:
        return [e for argument in self.outputs for e in argument.value]

    def exact_outputs(self) -> list[sp.Expr]:
        """The outputs with the constants' values put in (for checks against the derivation)."""
        values = dict(self.constants)
        return [e.xreplace(values) for e in self.output_expressions()]


def scalar_argument(symbol: sp.Symbol, unit: str, doc: str) -> Argument:
    return Argument(symbol.name, (symbol,), (1, 1), unit, doc)


def output_argument(name: str, matrix: sp.Matrix, unit: str, doc: str) -> Argument:
    return Argument(name, tuple(sp.sympify(e) for e in matrix), (matrix.rows, matrix.cols), unit, doc)


def rotate(simple: SimpleChain, vector: sp.Matrix) -> sp.Matrix:
    """`C v` for the chain's matrix C, one elementary factor at a time, then the permutation."""
    for rotation in simple.rotations:
        vector = rotation.matrix() * vector
    return sp.Matrix(simple.permutation) * vector


class Bindings:
    """Straight-line code under construction: `bind(value)` names a value `_v<k>`.

    sympy flattens products (`c*(s*g)` is `c*s*g`), after which CSE no longer sees the rotation
    nesting; naming each rotated component keeps it, 4 multiplies and 2 adds per factor. Signs are
    kept out of the names (`-(a*b)` is bound as `a*b` and used as `-_v`), so that they become
    subtractions in the next factor instead of negations.
    """

    def __init__(self) -> None:
        self.items: list[tuple[sp.Symbol, sp.Expr]] = []

    def bind(self, value: sp.Expr, keep_sign: bool = False) -> sp.Expr:
        value = sp.sympify(value)
        negated_atom = value.is_Mul and len(value.args) == 2 and value.args[0] == -1 and value.args[1].is_Atom
        if value.is_Atom or (negated_atom and not keep_sign):
            return value
        if not keep_sign and value.could_extract_minus_sign():
            return -self.bind(-value)
        symbol = sp.Symbol(f"_v{len(self.items)}", real=True)
        self.items.append((symbol, value))
        return symbol

    def closed(self, expression: sp.Expr) -> sp.Expr:
        """The expression with every binding put in."""
        for symbol, value in reversed(self.items):
            expression = expression.xreplace({symbol: value})
        return expression


def rotate_bound(simple: SimpleChain, vector: sp.Matrix, bindings: Bindings) -> sp.Matrix:
    """`rotate`, with each component named after each factor but the last (bindings.closed of the
    result is rotate's closed form). The starting components are named as they are: `-g` once,
    rather than a negation in every product that uses it."""
    vector = sp.Matrix([bindings.bind(e, keep_sign=True) for e in vector])
    for k, rotation in enumerate(simple.rotations):
        vector = rotation.matrix() * vector
        if k + 1 < len(simple.rotations):
            vector = sp.Matrix([bindings.bind(e) for e in vector])
    return sp.Matrix(simple.permutation) * vector


def chain_rate_axes(simple: SimpleChain, variable: sp.Symbol) -> sp.Matrix:
    """Angular velocity of the chain's last frame per unit rate of `variable`, in that frame.

    For C = P R_n ... R_1 (passive): omega = P sum_k (R_n ... R_{k+1}) e_k d(theta_k)/d(variable);
    the canonical chain gives the same vector as the file's chain, over the canonical angles.
    """
    omega = sp.zeros(3, 1)
    for k, rotation in enumerate(simple.rotations):
        weight = sp.diff(rotation.angle, variable)
        if weight == 0:
            continue
        vector = sp.zeros(3, 1)
        vector[AXES.index(rotation.axis)] = weight
        for later in simple.rotations[k + 1:]:
            vector = later.matrix() * vector
        omega += vector
    return sp.Matrix(simple.permutation) * omega


#: Chains of more factors than this are generated from straight-line forms (Bindings) in every function,
#: and their Jacobian from the chain's structure (deviation_axes) rather than by differentiating the
#: closed form: lowering and differentiating a closed form walks its ~3^n-node tree (41 s at 12
#: rotations). The shipped stations stay below it, so their generated code is the same as before.
STRUCTURED_FACTORS = 8


def matrix_bound(simple: SimpleChain, bindings: Bindings | None = None) -> sp.Matrix:
    """The chain's matrix, column by column (`C e_i`): named in `bindings` when given, else closed."""
    columns = []
    for i in range(3):
        unit = sp.zeros(3, 1)
        unit[i] = 1
        columns.append(rotate_bound(simple, unit, bindings) if bindings is not None else rotate(simple, unit))
    return sp.Matrix.hstack(*columns)


def deviation_axes(simple: SimpleChain, deviations, bindings: Bindings | None = None) -> list[sp.Matrix]:
    """psi_j = sum_k (d theta_k / d delta_j) a_k with a_k = P R_n ... R_{k+1} e_k, for each deviation.

    `R_k' = -[e_k x] R_k` gives dC/d theta_k = -[a_k x] C, so d(C v)/d delta_j = (C v) x psi_j: the
    Jacobian of f_B and w_B as cross products, over rotations of unit vectors (named in `bindings`
    when given, the closed form otherwise), at any deviations."""
    axes = [sp.zeros(3, 1) for _ in deviations]
    for k, rotation in enumerate(simple.rotations):
        weights = [sp.diff(rotation.angle, d) for d in deviations]
        if not any(w != 0 for w in weights):
            continue
        unit = sp.zeros(3, 1)
        unit[AXES.index(rotation.axis)] = 1
        later = SimpleChain(simple.rotations[k + 1:], simple.permutation)
        axis = rotate_bound(later, unit, bindings) if bindings is not None else rotate(later, unit)
        for j, weight in enumerate(weights):
            if weight != 0:
                axes[j] += weight * axis
    return axes


def station_functions(sd: StationDerivation) -> list[FunctionSpec]:
    """The functions every station gets, in the order they are generated and documented."""
    deviations = sd.deviation_symbols
    dev_names = tuple(d.name for d in deviations)
    whose = "fixture" if len(deviations) == len(sd.station.fixture.deviations) else "turntable, station and fixture"
    dev = (Argument("deviations", tuple(deviations), (len(deviations), 1), "rad",
                    f"measured {whose} deviations, in this order: " + ", ".join(dev_names), dev_names),) \
        if deviations else ()
    tilt = scalar_argument(TILT, "rad", "outer (tilt) axis angle of the turntable")
    index = scalar_argument(INDEX, "rad", "inner (index) axis angle of the turntable")
    azimuth = scalar_argument(AZIMUTH, "rad", "table azimuth: from true North to the tilt axis, about Down")
    lat = scalar_argument(LAT, "rad", "site geodetic latitude")
    g = scalar_argument(G, "m/s^2", "local gravity magnitude")

    simple = sd.simple["C_N_X"]
    f_B = -G * rotate(simple, sp.Matrix([0, 0, 1]))
    w_B = OMEGA_SYMBOL * rotate(simple, sp.Matrix([sp.cos(LAT), 0, -sp.sin(LAT)]))
    # `reference` is printed from the straight-line form: every rotation 4 multiplies and 2 adds,
    # Omega enters at the start (2 multiplies instead of 3). g stays at the end: entering at the
    # start too would save one more multiply but round f_B three more times, which the float
    # build's accuracy (2e-6 m/s^2) does not leave room for.
    bindings = Bindings()
    f_bound = -G * rotate_bound(simple, sp.Matrix([0, 0, 1]), bindings)
    w_bound = rotate_bound(simple, sp.Matrix([OMEGA_SYMBOL * sp.cos(LAT), 0, -OMEGA_SYMBOL * sp.sin(LAT)]),
                           bindings)
    long_chain = len(simple.rotations) > STRUCTURED_FACTORS
    correction_simple = sd.fixture.simple["C_B_X"]
    correction = matrix_bound(correction_simple) if long_chain else correction_simple.matrix()
    dcm = matrix_bound(simple) if long_chain else simple.matrix()
    u_tilt = chain_rate_axes(simple, TILT)
    u_index = chain_rate_axes(simple, INDEX)
    # Straight-line forms of long chains (STRUCTURED_FACTORS): (bindings, flattened outputs) per function.
    straight = {}
    if long_chain:
        for name, make in (("correction", lambda b: [matrix_bound(correction_simple, b)]),
                           ("dcm", lambda b: [matrix_bound(simple, b)]),
                           ("rate_axes", lambda b: deviation_axes(simple, [TILT, INDEX], b))):
            bindings_of = Bindings()
            parts = make(bindings_of)
            straight[name] = (tuple(bindings_of.items), tuple(e for part in parts for e in part))

    earth_rate = ((OMEGA_SYMBOL, OMEGA),)
    f_doc = "specific force sensed at rest in the body frame X: -C_N^X [0, 0, g]"
    w_doc = "earth rate in the body frame X: C_N^X Omega [cos lat, 0, -sin lat]"
    functions = [
        FunctionSpec("correction", "Correction matrix C_B^X of the fixture (identity at zero deviations).",
                     dev, (output_argument("C_B_X", correction, "1", "correction DCM C_B^X, row-major"),),
                     (), *straight.get("correction", ())),
        FunctionSpec("dcm", "Full DCM C_N^X from navigation frame N (NED) to the actual body frame X.",
                     (tilt, index, azimuth) + dev, (output_argument("C_N_X", dcm, "1", "DCM C_N^X, row-major"),),
                     (), *straight.get("dcm", ())),
        FunctionSpec("reference", "Reference values of a static test: specific force and earth rate in X.",
                     (tilt, index, azimuth, lat, g) + dev,
                     (output_argument("f_B", f_B, "m/s^2", f_doc), output_argument("w_B", w_B, "rad/s", w_doc)),
                     earth_rate, tuple(bindings.items), tuple(f_bound) + tuple(w_bound)),
        FunctionSpec("rate_axes", "Table-rate terms of rate tests: body angular velocity per unit table "
                     "rate about each table axis; the gyros sense w_B + rate * u_axis.",
                     (tilt, index) + dev,
                     (output_argument("u_tilt", u_tilt, "rad/s per rad/s", "body rate per unit tilt-axis rate"),
                      output_argument("u_index", u_index, "rad/s per rad/s", "body rate per unit index-axis rate")),
                     (), *straight.get("rate_axes", ())),
    ]
    if deviations and long_chain:
        jac_f = sp.Matrix.hstack(*[f_B.cross(psi) for psi in deviation_axes(simple, deviations)])
        jac_w = sp.Matrix.hstack(*[w_B.cross(psi) for psi in deviation_axes(simple, deviations)])
        jacobian_bindings = Bindings()
        f_jb = -G * rotate_bound(simple, sp.Matrix([0, 0, 1]), jacobian_bindings)
        w_jb = rotate_bound(simple, sp.Matrix([OMEGA_SYMBOL * sp.cos(LAT), 0, -OMEGA_SYMBOL * sp.sin(LAT)]),
                            jacobian_bindings)
        f_jb, w_jb = (sp.Matrix([jacobian_bindings.bind(e) for e in v]) for v in (f_jb, w_jb))
        axes = deviation_axes(simple, deviations, jacobian_bindings)
        structured = (tuple(f_jb) + tuple(w_jb) + tuple(sp.Matrix.hstack(*[f_jb.cross(a) for a in axes]))
                      + tuple(sp.Matrix.hstack(*[w_jb.cross(a) for a in axes])))
        extra = (tuple(jacobian_bindings.items), structured)
    elif deviations:
        jac_f = f_B.jacobian(sp.Matrix(deviations))
        jac_w = w_B.jacobian(sp.Matrix(deviations))
        extra = ()
    if deviations:
        functions.append(FunctionSpec(
            "reference_jacobian", "Reference values and their Jacobian with respect to the deviations "
            "(one CSE over values and derivatives).",
            (tilt, index, azimuth, lat, g) + dev,
            (output_argument("f_B", f_B, "m/s^2", f_doc), output_argument("w_B", w_B, "rad/s", w_doc),
             output_argument("df_B_ddev", jac_f, "m/s^2/rad", "d f_B / d deviations, row-major 3 x n"),
             output_argument("dw_B_ddev", jac_w, "rad/s/rad", "d w_B / d deviations, row-major 3 x n")),
            earth_rate, *extra, split_offset_angles=False))
    return functions
