"""Elementary passive rotations written out again for the tests, from docs/conventions.md, so that the
tests do not share code with what they test."""

import numpy as np


def rx(q):
    c, s = np.cos(q), np.sin(q)
    return np.array([[1, 0, 0], [0, c, s], [0, -s, c]])


def ry(q):
    c, s = np.cos(q), np.sin(q)
    return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])


def rz(q):
    c, s = np.cos(q), np.sin(q)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
