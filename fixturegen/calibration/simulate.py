"""Simulated turntable recordings from a plan and a truth file (docs/simulator.md).

The truth file (`kind: truth`) holds what a real test never tells you: the INS error model in
engineering units, its noise, bias instability and quantisation, and the true fixture deviations
and table azimuth (which may differ from the station file's measured values). `simulate` feeds the
true references (ReferenceModel at the true deviations and azimuth) through `ImuModel.forward`,
adds the noise, and returns a Recording exactly as `read_recording` would.

Sampling. A test's sample k has test-relative time t_k = k dt (rates) and the INS outputs the
instantaneous rate plus noise. With `output: increments` sample k is the integral over
[k dt, (k+1) dt], stamped at its end; the integrand (ImuModel.forward of the true f and w) is
integrated with 3-point Gauss-Legendre, exact to ~1e-17 relative for the trigonometric signals of a
constant-rate test. Tests follow each other with `transition_s` between them, over which the bias
instability keeps evolving.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..derivation.chain import product
from ..errors import FixtureError, Location
from .imu_model import DEG_PER_HOUR, G0, MICRO_G, PPM, AccelerometerModel, GyroModel, ImuModel
from ..model.documents import _chain
from ..model.plan import DEFAULT_MOUNTING, Plan, TestSpec
from ..atomic import atomic_write_all, check_folder_name
from .recording import Recording, write_recording
from .reference import ReferenceModel
from ..quadrature import GL_NODES, GL_WEIGHTS
from ..units import ARCMIN, ARCSEC, DEG
from ..model.yamlio import Node, numeric_angle, quantity, quantity_matrix, quantity_vector, read_document
from ..derivation.derive import derive_mounting

ACCELERATION = {"ug": MICRO_G, "micro-g": MICRO_G, "mg": 1e3 * MICRO_G, "g": G0, "m/s^2": 1.0}
DIMENSIONLESS = {"ppm": PPM, "%": 1e-2, "arcsec": ARCSEC, "arcmin": ARCMIN, "urad": 1e-6, "mrad": 1e-3}
QUADRATIC = {"ug/g^2": MICRO_G / G0**2, "s^2/m": 1.0}
ANGULAR_RATE = {"deg/h": DEG_PER_HOUR, "deg/s": DEG, "rad/s": 1.0}
G_SENSITIVITY = {"deg/h/g": DEG_PER_HOUR / G0, "rad*s/m": 1.0}
VRW = {"m/s/sqrt(h)": 1 / 60.0, "ug/sqrt(Hz)": MICRO_G, "m/s/sqrt(s)": 1.0}
ARW = {"deg/sqrt(h)": DEG / 60.0, "deg/h/sqrt(Hz)": DEG_PER_HOUR, "rad/sqrt(s)": 1.0}
TIME = {"s": 1.0, "min": 60.0, "h": 3600.0}
VELOCITY = {"m/s": 1.0, "mm/s": 1e-3, "um/s": 1e-6}

#: Tests longer than this many samples in total get a progress bar (on a terminal).
PROGRESS_SAMPLES = 500_000


@dataclass
class SensorNoise:
    """Noise of one triad, SI: white density (units/sqrt(s): m/s/sqrt(s) or rad/sqrt(s)), first-order
    Gauss-Markov bias instability (sigma in m/s^2 or rad/s, correlation time s), and the quantum of
    the increments (m/s or rad; 0: none)."""

    white: float = 0.0
    instability_sigma: float = 0.0
    correlation_time: float = math.inf
    quantum: float = 0.0

    def to_dict(self) -> dict:
        return {"white_density": self.white, "bias_instability_sigma": self.instability_sigma,
                "correlation_time_s": self.correlation_time if math.isfinite(self.correlation_time) else None,
                "quantum": self.quantum}


@dataclass
class MountingTruth:
    deviations: dict[str, float] = field(default_factory=dict)  # rad
    rotation: np.ndarray | None = None  # C_X^S, overrides the plan's
    locations: dict[str, Location] = field(default_factory=dict)


@dataclass
class Truth:
    name: str
    description: str
    imu: ImuModel
    output: str  # "rates" | "increments"
    accelerometer_noise: SensorNoise
    gyroscope_noise: SensorNoise
    azimuth: float | None  # rad; None: the station's
    deviations: dict[str, float]  # rad, default mounting; names left out: the station's measured value
    mountings: dict[str, MountingTruth]
    encoders: bool
    angle_noise: float  # rad, white noise on the recorded encoder angles
    path: Path
    locations: dict[str, Location] = field(default_factory=dict)


# --- truth files ---------------------------------------------------------------------------------

def _deviation_map(node: Node, key: str) -> tuple[dict[str, float], dict[str, Location]]:
    if key not in node.data:
        return {}, {}
    child = node.child(key)
    values = {name: float(numeric_angle(child, name, f"deviation {name!r}")) for name in child.data}
    return values, {name: child.key_location(name) for name in child.data}


def _sensor(node: Node, key: str, gyro: bool) -> tuple[dict, SensorNoise]:
    if key not in node.data:
        return {}, SensorNoise()
    sensor = node.child(key)
    wrong = ("K2", "vrw") if gyro else ("G", "arw")
    for name in wrong:
        if name in sensor.data:
            raise FixtureError(sensor.key_location(name), f"{name!r} is not a {key} term",
                               "gyroscope: bias, K, G, arw, ...; accelerometer: bias, K, K2, vrw, ...")
    bias_units = ANGULAR_RATE if gyro else ACCELERATION
    model = {}
    if "bias" in sensor.data:
        model["bias"] = quantity_vector(sensor, "bias", bias_units, "bias", "2 deg/h" if gyro else "300 ug")
    if "K" in sensor.data:
        model["K"] = quantity_matrix(sensor, "K", DIMENSIONLESS, "K", "150 ppm or 30 arcsec")
    if "K2" in sensor.data:
        model["K2"] = quantity_vector(sensor, "K2", QUADRATIC, "K2", "10 ug/g^2")
    if "G" in sensor.data:
        model["G"] = quantity_matrix(sensor, "G", G_SENSITIVITY, "G", "0.5 deg/h/g")
    noise = SensorNoise()
    white_key = "arw" if gyro else "vrw"
    if white_key in sensor.data:
        noise.white = quantity(sensor, white_key, ARW if gyro else VRW, white_key,
                               "0.05 deg/sqrt(h)" if gyro else "0.03 m/s/sqrt(h)")
        if noise.white < 0:
            raise FixtureError(sensor.value_location(white_key), "negative noise density", "give a density >= 0")
    if "bias_instability" in sensor.data:
        bi = sensor.child("bias_instability")
        noise.instability_sigma = quantity(bi, "sigma", bias_units, "bias instability sigma",
                                           "0.2 deg/h" if gyro else "20 ug")
        noise.correlation_time = quantity(bi, "correlation_time", TIME, "correlation time", "300 s")
        if noise.instability_sigma < 0:
            raise FixtureError(bi.value_location("sigma"), "negative sigma", "give sigma >= 0")
        if not noise.correlation_time > 0:
            raise FixtureError(bi.value_location("correlation_time"), "correlation time must be positive",
                               "e.g. '300 s'")
    if "quantisation" in sensor.data:
        if gyro:
            noise.quantum = float(numeric_angle(sensor, "quantisation", "quantisation"))
        else:
            noise.quantum = quantity(sensor, "quantisation", VELOCITY, "quantisation", "1 mm/s")
        if noise.quantum < 0:
            raise FixtureError(sensor.value_location("quantisation"), "negative quantum", "give a quantum >= 0")
    return model, noise


def load_truth(path: str | Path) -> Truth:
    """Load and check a truth file (engineering units in, SI out). Raises FixtureError on bad input."""
    root = read_document(path, "truth")
    imu = root.child("imu")
    acc, acc_noise = _sensor(imu, "accelerometer", gyro=False)
    gyr, gyr_noise = _sensor(imu, "gyroscope", gyro=True)
    model = ImuModel(AccelerometerModel(**acc), GyroModel(**gyr))
    output = str(imu.data["output"])
    if output == "rates":
        for name, noise in (("accelerometer", acc_noise), ("gyroscope", gyr_noise)):
            if noise.quantum:
                node = imu.child(name)
                raise FixtureError(node.value_location("quantisation"), "quantisation applies to increments",
                                   "set 'output: increments' or remove 'quantisation'")
    azimuth, deviations, mountings, locations = None, {}, {}, {}
    if "station" in root.data:
        station = root.child("station")
        if "azimuth" in station.data:
            azimuth = float(numeric_angle(station, "azimuth", "azimuth"))
        deviations, locations = _deviation_map(station, "deviations")
        if "mountings" in station.data:
            node = station.child("mountings")
            for name in node.data:
                item = node.child(name)
                values, where = _deviation_map(item, "deviations")
                rotation = None
                if "rotation" in item.data:
                    rotation = np.array(product(_chain(item, "rotation", {})).evalf(20), dtype=float)
                mountings[str(name)] = MountingTruth(values, rotation, {**where, "": node.key_location(name)})
    encoders, angle_noise = True, 0.0
    if "table" in root.data:
        table = root.child("table")
        encoders = bool(table.get("encoders", True))
        if "angle_noise" in table.data:
            angle_noise = float(numeric_angle(table, "angle_noise", "angle noise"))
            if angle_noise < 0:
                raise FixtureError(table.value_location("angle_noise"), "negative angle noise", "give a value >= 0")
    return Truth(str(root.data["name"]), str(root.get("description", "")), model, output, acc_noise, gyr_noise,
                 azimuth, deviations, mountings, encoders, angle_noise, Path(path), locations)


# --- the true references -------------------------------------------------------------------------

def true_deviations(plan: Plan, truth: Truth, mounting: str | None) -> dict[str, float]:
    """The true deviations of a mounting: the truth file's where it gives them, else the fixture's
    declared values (for the default mounting: the station's measured values). The truth's station
    deviations of the table (turntable and station files) hold in every mounting, on any fixture (one table),
    unless the plan declares them anew for the mounting."""
    mount = plan.mounting(mounting)
    names = set(mount.deviations)
    table = {d.name for d in plan.station.turntable.deviations + plan.station.own_deviations} - set(mount.declared)
    given = {name: value for name, value in truth.deviations.items()
             if mount.fixture is plan.station.fixture or name in table}
    where = dict(truth.locations)
    if mount.name in truth.mountings:
        given.update(truth.mountings[mount.name].deviations)
        where.update(truth.mountings[mount.name].locations)
    for name in given:
        if name not in names:
            raise FixtureError(where.get(name, Location(truth.path)),
                               f"fixture {mount.fixture.name!r} (mounting {mount.name!r}) has no deviation {name!r}",
                               f"its deviations: {', '.join(sorted(names)) or 'none'}")
    return {**mount.deviations, **given}


def true_reference_models(plan: Plan, truth: Truth) -> dict[str, ReferenceModel]:
    """ReferenceModel of every mounting at its true deviations, azimuth and mounting rotation."""
    for name, mounting in truth.mountings.items():
        if name not in plan.mountings:
            raise FixtureError(mounting.locations.get("", Location(truth.path)),
                               f"plan {plan.name!r} has no mounting {name!r}",
                               f"its mountings: {', '.join(plan.mountings)}")
    models = {}
    for name, mount in plan.mountings.items():
        rotation = mount.rotation if mount.rotation_chain else None
        if name in truth.mountings and truth.mountings[name].rotation is not None:
            rotation = truth.mountings[name].rotation
        models[name] = ReferenceModel(derive_mounting(plan, name), true_deviations(plan, truth, name), truth.azimuth,
                                      rotation)
    return models


# --- noise processes -----------------------------------------------------------------------------

class _GaussMarkov:
    """The discretisation of one first-order Gauss-Markov process at one step dt (see gauss_markov), with
    the powers phi^k of each block length kept: a simulator reuses them test after test, seed after seed."""

    def __init__(self, dt: float, sigma: float, tau: float):
        self.phi = math.exp(-dt / tau)
        self.drive_sigma = sigma * math.sqrt(1.0 - self.phi * self.phi)
        self.block = max(1, int(5.0 * tau / dt))
        self._powers: dict[int, np.ndarray] = {}

    def powers(self, m: int) -> np.ndarray:
        if m not in self._powers:
            self._powers[m] = self.phi ** np.arange(1, m + 1)[:, None]
        return self._powers[m]

    def run(self, normals: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The samples (n, 3) driven by standard normals (n, 3), computed in their place; the last state."""
        n = normals.shape[0]
        if n == 0:
            return normals, state
        normals *= self.drive_sigma
        for start in range(0, n, self.block):
            block = normals[start:start + self.block]
            powers = self.powers(block.shape[0])
            # In place, the same operations as powers * (state + cumsum(drive / powers)): the same floats.
            block /= powers
            np.cumsum(block, axis=0, out=block)
            block += state
            block *= powers
            state = block[-1].copy()
        return normals, state


def gauss_markov(rng: np.random.Generator, n: int, dt: float, sigma: float, tau: float,
                 state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """n samples (n, 3) of a first-order Gauss-Markov process b_k = phi b_(k-1) + w_k, phi = exp(-dt/tau),
    var(w) = sigma^2 (1 - phi^2), continuing from `state` (the previous sample). Exact discretisation.

    Vectorised in blocks with b_k = phi^k (b_0 + sum_j phi^-j w_j); blocks of at most 5 tau keep
    phi^-j below e^5, so the cumulative sum loses no precision.
    """
    if sigma == 0 or n == 0:
        return np.zeros((n, 3)), state
    return _GaussMarkov(dt, sigma, tau).run(rng.standard_normal((n, 3)), state)


def quantise(increments: np.ndarray, quantum: float, residual: np.ndarray,
             out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Quantise increments (n, 3) to whole multiples of `quantum`, carrying the remainder from sample
    to sample (as an INS's accumulator does), so that the error of a sum never exceeds one quantum.
    `out`: where to write the quantised increments (default: a new array)."""
    if quantum == 0 or len(increments) == 0:
        if out is None:
            return increments, residual
        out[...] = increments
        return out, residual
    total = np.cumsum(increments, axis=0)
    total += residual
    last = total[-1].copy()
    counts = np.round(np.divide(total, quantum, out=total), out=total)
    out = np.empty_like(counts) if out is None else out
    out[0] = counts[0]
    np.subtract(counts[1:], counts[:-1], out=out[1:])
    out *= quantum
    return out, last - counts[-1] * quantum


# --- simulation ----------------------------------------------------------------------------------

def _ideal_outputs(model: ReferenceModel, imu: ImuModel, plan: Plan, test, times: np.ndarray,
                   increments: bool, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free sensor outputs as rates: instantaneous at `times`, or the mean over [t - dt, t].

    A static test's outputs are constant (its interval mean is the value at any point): they come back as
    one row (1, 3) that broadcasts against the test's samples. It is evaluated on two identical points:
    numpy multiplies a single row by a matrix on another BLAS path (gemv), whose last bit can differ from
    the matrix product of many rows that evaluating every sample would use.
    """
    tilt_rate, index_rate = plan.table_rates(test)
    if not test.moves:
        nodes = np.zeros(2)
    elif increments:
        nodes = (times[:, None] - dt + GL_NODES[None, :] * dt).ravel()
    else:
        nodes = times
    tilt, index = plan.table_angles(test, nodes)
    f, w = model.motion(tilt, index, tilt_rate, index_rate)
    acc = imu.accelerometer.forward(f)
    gyr = imu.gyroscope.forward(w, f)
    if not test.moves:
        return acc[:1], gyr[:1]
    if increments:
        acc = np.einsum("nkj,k->nj", acc.reshape(-1, 3, 3), GL_WEIGHTS)
        gyr = np.einsum("nkj,k->nj", gyr.reshape(-1, 3, 3), GL_WEIGHTS)
    return acc, gyr


def _check_seed(seed: int) -> None:
    if not 0 <= seed < 2 ** 128:  # what numpy's seed sequence takes
        raise FixtureError(Location("--seed"), f"seed {seed} is out of range",
                           "give a whole number from 0 to 2^128 - 1")


class _Draws:
    """Standard normals drawn at once, handed out in order."""

    def __init__(self, normals: np.ndarray):
        self.normals, self.used = normals, 0

    def take(self, count: int) -> np.ndarray:
        self.used += count
        return self.normals[self.used - count:self.used]


@dataclass
class _TestSamples:
    """What every recording of a test shares: its rows, time stamps, commanded angles, ideal outputs."""

    test: TestSpec
    rows: slice
    relative: np.ndarray  # (n,) s, test-relative time stamps
    ideal: tuple[np.ndarray, np.ndarray]  # accelerometer, gyro: (n, 3), or (1, 3) for a static test
    angles: tuple[np.ndarray, np.ndarray] | None  # (tilt, index) (n,) rad when the truth has encoders


class Simulator:
    """Recordings of one plan by one truth's INS, one per seed.

    The true references and the noise-free outputs of every test (the expensive part of a rate test
    with increments) are computed once, here; `simulate(seed)` adds the noise. The recording of a seed
    is the same as `simulate(plan, truth, seed, transition_s)` gives.
    """

    def __init__(self, plan: Plan, truth: Truth, transition_s: float = 10.0):
        self.plan, self.truth, self.transition_s = plan, truth, transition_s
        self.increments = truth.output == "increments"
        models = true_reference_models(plan, truth)
        dt = plan.dt
        self.noises = (truth.accelerometer_noise, truth.gyroscope_noise)
        self.processes = [_GaussMarkov(dt, noise.instability_sigma, noise.correlation_time)
                          if noise.instability_sigma else None for noise in self.noises]
        self.transitions = [_GaussMarkov(transition_s, noise.instability_sigma, noise.correlation_time)
                            if noise.instability_sigma else None for noise in self.noises]
        self.tests, start = [], 0
        for test in plan.tests:
            n = plan.n_samples(test)
            relative = (np.arange(n) + (1 if self.increments else 0)) * dt
            ideal = _ideal_outputs(models[test.mounting or DEFAULT_MOUNTING], truth.imu, plan, test, relative,
                                   self.increments, dt)
            angles = plan.table_angles(test, relative) if truth.encoders else None
            self.tests.append(_TestSamples(test, slice(start, start + n), relative, ideal, angles))
            start += n
        self.n = start

    def _normals_per_test(self, number: int, n: int) -> int:
        """How many standard normals the test draws, in the order simulate uses them."""
        transition = 3 * sum(p is not None for p in self.transitions) if number else 0
        sensors = sum(3 * n * (2 if p is not None else 1) for p in self.processes)
        return transition + sensors + (2 * n if self.truth.encoders else 0)

    def simulate(self, seed: int, progress: bool | None = None) -> Recording:
        """The recording of `seed` (see `simulate`)."""
        from tqdm import tqdm

        _check_seed(seed)
        rng = np.random.default_rng(seed)
        plan, truth, dt, increments, total = self.plan, self.truth, self.plan.dt, self.increments, self.n
        # Stationary start: the bias instability has been running since the INS was switched on.
        states = [rng.standard_normal(3) * noise.instability_sigma for noise in self.noises]
        residuals = [np.zeros(3), np.zeros(3)]
        time, test_id = np.empty(total), np.empty(total, dtype=np.int64)
        outputs = (np.empty((total, 3)), np.empty((total, 3)))
        raw_increments = (np.empty((total, 3)), np.empty((total, 3))) if increments else None
        encoders = (np.empty(total), np.empty(total)) if truth.encoders else None
        first_time = {}
        start = 0.0
        # tqdm: disable=None shows the bar only on a terminal.
        hide = (None if total > PROGRESS_SAMPLES else True) if progress is None else not progress
        with tqdm(total=total, unit="sample", disable=hide, desc=f"simulate {plan.name}", leave=False) as bar:
            for number, samples in enumerate(self.tests):
                n, rows = len(samples.relative), samples.rows
                # One draw per test, split in the order of the draws it replaces (the same stream).
                take = _Draws(rng.standard_normal(self._normals_per_test(number, n))).take

                if number:  # the bias wanders on while the table moves to the next position
                    for k, transition in enumerate(self.transitions):
                        if transition is not None:
                            _, states[k] = transition.run(take(3).reshape(1, 3), states[k])
                for k, (noise, process) in enumerate(zip(self.noises, self.processes)):
                    if process is not None:
                        bias, states[k] = process.run(take(3 * n).reshape(n, 3), states[k])
                        rate = np.add(bias, samples.ideal[k], out=bias)
                    else:
                        rate = samples.ideal[k] + 0.0  # as adding a zero bias: -0.0 becomes 0.0
                    white = take(3 * n).reshape(n, 3)
                    if increments:
                        white *= noise.white * math.sqrt(dt)
                        increment = np.add(np.multiply(rate, dt, out=rate), white, out=white)
                        increment, residuals[k] = quantise(increment, noise.quantum, residuals[k],
                                                           out=raw_increments[k][rows])
                        np.divide(increment, dt, out=outputs[k][rows])
                    else:
                        white *= noise.white / math.sqrt(dt)
                        np.add(rate, white, out=outputs[k][rows])
                if encoders:
                    for angle, column in zip(samples.angles, encoders):
                        np.add(angle, take(n) * truth.angle_noise, out=column[rows])
                np.add(start, samples.relative, out=time[rows])
                test_id[rows] = samples.test.id
                first_time[samples.test.id] = start + samples.relative[0]
                start += n * dt + self.transition_s
                bar.update(n)
        return Recording(
            time=time, test_id=test_id, acc=outputs[0], gyr=outputs[1],
            tilt=encoders[0] if encoders else None, index=encoders[1] if encoders else None,
            dv=raw_increments[0] if increments else None, dth=raw_increments[1] if increments else None,
            dt=dt, from_increments=increments, source=f"simulate({plan.name}, {truth.name}, seed={seed})",
            first_time=first_time)


def simulate(plan: Plan, truth: Truth, seed: int, transition_s: float = 10.0, progress: bool | None = None) -> Recording:
    """A recording of every test of the plan, in order, by an INS with the truth's errors.

    Deterministic for a seed. `progress`: True/False forces the tqdm bar on/off; None shows it on a
    terminal when the plan has more than PROGRESS_SAMPLES samples. Several seeds of one plan and truth:
    `Simulator(plan, truth).simulate(seed)` computes the noise-free outputs once.
    """
    _check_seed(seed)
    return Simulator(plan, truth, transition_s).simulate(seed, progress)


def truth_record(plan: Plan, truth: Truth, seed: int, transition_s: float = 10.0) -> dict:
    """What truth.json holds: the true model in SI, deviations and azimuth per mounting, the seed."""
    models = true_reference_models(plan, truth)
    return {
        "fixturegen_version": __version__,
        "plan": {"name": plan.name, "path": str(plan.path), "sample_rate_hz": plan.sample_rate_hz},
        "truth": {"name": truth.name, "path": str(truth.path)},
        "seed": seed,
        "output": truth.output,
        "transition_s": transition_s,
        "imu": truth.imu.to_dict(),
        "noise": {"accelerometer": truth.accelerometer_noise.to_dict(),
                  "gyroscope": truth.gyroscope_noise.to_dict()},
        "azimuth_rad": models[DEFAULT_MOUNTING].azimuth,
        "latitude_rad": models[DEFAULT_MOUNTING].latitude,
        "gravity_m_s2": models[DEFAULT_MOUNTING].gravity,
        "mountings": {name: {"deviations_rad": model.deviations,
                             "rotation": None if model.mounting_rotation is None else model.mounting_rotation.tolist()}
                      for name, model in models.items()},
        "table": {"encoders": truth.encoders, "angle_noise_rad": truth.angle_noise},
        "units": "SI: m/s^2, rad/s, rad, s; white densities in m/s/sqrt(s) and rad/sqrt(s)",
    }


def run(plan: Plan, truth: Truth, seed: int, out_dir: str | Path, csv: bool = False,
        progress: bool | None = None) -> list[Path]:
    """Simulate and write recording.npz (and recording.csv) and truth.json into `out_dir`, atomically.

    Everything is computed before the first file is written, and each file goes to a temporary name
    first: an error leaves no half-written file behind.
    """
    out_dir = Path(out_dir)
    check_folder_name(out_dir)  # before the simulation: --out naming a file is an input error, found at once
    recording = simulate(plan, truth, seed, progress=progress)
    record = truth_record(plan, truth, seed)  # no run time or date in it: the same seed, the same bytes
    text = json.dumps(record, indent=2) + "\n"
    writers = {out_dir / "recording.npz": lambda tmp: write_recording(tmp, recording, suffix=".npz")}
    if csv:
        writers[out_dir / "recording.csv"] = lambda tmp: write_recording(tmp, recording, suffix=".csv")
    writers[out_dir / "truth.json"] = lambda tmp: tmp.write_text(text)
    atomic_write_all(writers)
    return list(writers)


__all__ = ["Truth", "SensorNoise", "MountingTruth", "load_truth", "simulate", "Simulator", "truth_record", "run",
           "true_reference_models", "true_deviations", "gauss_markov", "quantise"]
