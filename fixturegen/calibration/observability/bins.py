"""Bins: the test data reduced to means over short stretches of table angle (from recorded segments,
or from a plan before any data exist), which is all the observability analysis and the joint estimate read."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Sequence

import numpy as np

from ..estimator import (TRIADS, SegmentLike)
from ...model.plan import DEFAULT_MOUNTING
from ...quadrature import GL_NODES, GL_WEIGHTS

# --- reference functions ---------------------------------------------------------------------------


@dataclass
class Bins:
    """Consecutive samples grouped so that the mean of the model over a bin is computable from a few
    table states: static tests are one bin; rate tests are cut into slices of `bin_angle` of table
    motion, each averaged by 3-point Gauss-Legendre over its angle span (table angles are linear in time
    at a constant rate)."""

    test_id: np.ndarray  # (B,)
    count: np.ndarray  # (B,) samples per bin
    rate_hz: np.ndarray  # (B,) sample rate of the bin's test
    acc_mean: np.ndarray  # (B, 3) measured means (NaN when built from a plan only)
    gyr_mean: np.ndarray  # (B, 3)
    node_tilt: np.ndarray  # (B, m)
    node_index: np.ndarray  # (B, m)
    node_tilt_rate: np.ndarray  # (B, m)
    node_index_rate: np.ndarray  # (B, m)
    node_weight: np.ndarray  # (B, m), rows sum to 1
    mounting: np.ndarray | None = None  # (B,) mounting name of each bin's test; None: all 'default'
    #: (B, 2) whether the bin's test calibrates each triad (TRIADS order; plan `use:`); None: all do.
    use: np.ndarray | None = None
    type: np.ndarray | None = None  # (B,) the test type of each bin; None: unknown
    #: (B,) whether only the bin's test mean is known (a turn without encoders: segments.Segment.mean_only);
    #: None: no such bin.
    mean_only: np.ndarray | None = None

    def __post_init__(self):
        if self.mounting is None:
            self.mounting = np.full(self.test_id.shape, DEFAULT_MOUNTING, dtype=object)
        self.mounting = np.asarray(self.mounting, dtype=object)
        if self.use is None:
            self.use = np.ones((self.test_id.shape[0], len(TRIADS)), bool)
        if self.type is None:
            self.type = np.full(self.test_id.shape, "", dtype=object)
        if self.mean_only is None:
            self.mean_only = np.zeros(self.test_id.shape, bool)

    def residual_rows(self, order: np.ndarray | None = None) -> tuple[np.ndarray | None, np.ndarray, list]:
        """(M, duration, test) of the residuals the data determine, for bins taken in `order` (default: as
        they are): one per bin, except that the bins of a `mean_only` test give one, at its first bin, their
        whitened test mean `sum_b sqrt(d_b / T) r_b` (T = sum_b d_b: the test mean over its white-noise
        sigma) -- its samples were placed at a uniform rate, so only the test mean is right. M (R, B) maps
        whitened bin residuals to these rows (None: the identity, no mean_only bin); duration (R,) s and test
        (R,) (mounting, test id) of each row."""
        order = np.arange(self.test_id.shape[0]) if order is None else np.asarray(order)
        duration = self.duration[order]
        keys = list(zip(self.mounting[order], self.test_id[order]))
        merged = self.mean_only[order]
        if not merged.any():
            return None, duration, keys
        total: dict = {}
        for key, d, flag in zip(keys, duration, merged):
            if flag:
                total[key] = total.get(key, 0.0) + d
        rows: dict = {}  # row key -> row number: a bin's position, or a mean_only test's key
        entries = []
        for position, (key, d, flag) in enumerate(zip(keys, duration, merged)):
            row = rows.setdefault(("test", key) if flag else ("bin", position), len(rows))
            entries.append((row, position, np.sqrt(d / total[key]) if flag else 1.0))
        M = np.zeros((len(rows), len(order)))
        for row, position, weight in entries:
            M[row, position] = weight
        first = {row: position for row, position, _ in reversed(entries)}
        row_keys = [keys[first[r]] for r in range(len(rows))]
        row_duration = np.array([total[k] if merged[first[r]] else duration[first[r]] for r, k in enumerate(row_keys)])
        return M, row_duration, row_keys

    def triad_counts(self) -> str:
        """What each triad has: 'accelerometer 16 tests (16 static); gyroscope 22 tests (16 static, 6 rate)'."""
        parts = []
        for t, triad in enumerate(TRIADS):
            tests = dict.fromkeys(zip(self.mounting[self.use[:, t]], self.test_id[self.use[:, t]],
                                      self.type[self.use[:, t]]))
            kinds = [k for *_, k in tests]
            detail = ", ".join(f"{kinds.count(k)} {k}" for k in dict.fromkeys(kinds) if k)
            parts.append(f"{triad} {len(tests)} tests" + (f" ({detail})" if detail else ""))
        return "; ".join(parts)

    @property
    def duration(self) -> np.ndarray:
        return self.count / self.rate_hz

    def take(self, rows) -> "Bins":
        """The bins at `rows` (an index array or mask), in that order."""
        return Bins(*(getattr(self, f.name)[rows] for f in fields(self)))


def _segment_angles(segment: SegmentLike) -> tuple[np.ndarray, np.ndarray]:
    try:
        return np.asarray(segment.tilt, float), np.asarray(segment.index, float)
    except AttributeError:
        raise ValueError(f"test {segment.test_id}: joint estimation and identifiability need the table angles "
                         "per sample (segment attributes `tilt` and `index`, rad)") from None


def bins_from_segments(segments: Sequence[SegmentLike], bin_angle: float = np.radians(10.0)) -> Bins:
    rows, mountings, uses, types, mean_only = [], [], [], [], []
    for segment in segments:
        tilt, index = _segment_angles(segment)
        start_count = len(rows)
        use = [triad in (getattr(segment, "use", None) or TRIADS) for triad in TRIADS]
        time = np.asarray(segment.time, float)
        acc, gyr = np.asarray(segment.acc, float), np.asarray(segment.gyr, float)
        n = time.shape[0]
        rate_hz = (n - 1) / (time[-1] - time[0])
        moves = segment.type in ("rate", "turn")
        tilt_rate = (tilt[-1] - tilt[0]) / (time[-1] - time[0]) if moves else 0.0
        index_rate = (index[-1] - index[0]) / (time[-1] - time[0]) if moves else 0.0
        if not moves:
            rows.append((segment.test_id, n, rate_hz, acc.mean(0), gyr.mean(0), np.full(3, tilt.mean()),
                         np.full(3, index.mean()), 0.0, 0.0))
            mountings.append(getattr(segment, "mounting", None) or DEFAULT_MOUNTING)
            uses.append(use)
            types.append(segment.type)
            mean_only.append(False)
            continue
        step = max(abs(tilt_rate), abs(index_rate)) / rate_hz  # table angle per sample
        per_bin = max(1, int(round(bin_angle / step)))
        # A turn's rate varies (a hand, an unregulated axis): with its recorded angles each bin takes its own
        # mean rate, which the gyros sense; a rate test keeps the whole test's, less disturbed by encoder noise.
        own_rate = segment.type == "turn" and not getattr(segment, "mean_only", False)
        for start in range(0, n, per_bin):
            part = slice(start, min(n, start + per_bin))
            # Samples stand for the angle span [first - step/2, last + step/2] (midpoint rule).
            t0, t1 = tilt[part][0], tilt[part][-1]
            i0, i1 = index[part][0], index[part][-1]
            count = part.stop - part.start
            half_t = (t1 - t0) / max(count - 1, 1) / 2 if count > 1 else tilt_rate / rate_hz / 2
            half_i = (i1 - i0) / max(count - 1, 1) / 2 if count > 1 else index_rate / rate_hz / 2
            node_t = (t0 - half_t) + (t1 - t0 + 2 * half_t) * GL_NODES
            node_i = (i0 - half_i) + (i1 - i0 + 2 * half_i) * GL_NODES
            rates = ((t1 - t0) * rate_hz / (count - 1), (i1 - i0) * rate_hz / (count - 1)) if own_rate and count > 1 \
                else (tilt_rate, index_rate)
            rows.append((segment.test_id, count, rate_hz, acc[part].mean(0), gyr[part].mean(0), node_t, node_i, *rates))
        mountings += [getattr(segment, "mounting", None) or DEFAULT_MOUNTING] * (len(rows) - start_count)
        uses += [use] * (len(rows) - start_count)
        types += [segment.type] * (len(rows) - start_count)
        mean_only += [bool(getattr(segment, "mean_only", False))] * (len(rows) - start_count)
    return Bins(np.array([r[0] for r in rows]), np.array([r[1] for r in rows], float),
                np.array([r[2] for r in rows]), np.array([r[3] for r in rows]), np.array([r[4] for r in rows]),
                np.array([r[5] for r in rows]), np.array([r[6] for r in rows]),
                np.array([np.full(3, r[7]) for r in rows]), np.array([np.full(3, r[8]) for r in rows]),
                np.tile(GL_WEIGHTS, (len(rows), 1)), np.array(mountings, dtype=object),
                np.array(uses, bool).reshape(-1, len(TRIADS)), np.array(types, dtype=object),
                np.array(mean_only, bool))


@dataclass
class _PlannedSegment:
    test_id: int
    type: str
    axis: str | None
    time: np.ndarray
    acc: np.ndarray
    gyr: np.ndarray
    tilt: np.ndarray
    index: np.ndarray
    mounting: str
    use: tuple[str, ...] = TRIADS


def bins_from_plan(plan, bin_angle: float = np.radians(10.0)) -> Bins:
    """The bins of a plan's tests at their commanded angles and sample times, without data (measured
    means NaN): what `analyse` needs to judge a plan before it is run."""
    segments = []
    for test in plan.tests:
        time = plan.sample_times(test)
        tilt, index = plan.table_angles(test, time)
        empty = np.full((time.shape[0], 3), np.nan)
        segments.append(_PlannedSegment(test.id, test.type, test.axis, time, empty, empty, tilt, index,
                                        test.mounting or DEFAULT_MOUNTING, test.use))
    return bins_from_segments(segments, bin_angle)


# --- the linearised analysis ---------------------------------------------------------------------
