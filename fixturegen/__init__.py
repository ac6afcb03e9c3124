"""fixturegen: derive, verify and generate code for fixture compensation in INS turntable calibration.

The Python API (docs/api.md), imported lazily so that `import fixturegen` stays cheap:

    import fixturegen as fg
    station = fg.load("fixtures/stations/special45.yaml")
    fg.evaluate(station, tilt="90 deg", index="0 deg")["f_B"]
    recording = fg.simulate("fixtures/plans/standard_special45.yaml", "fixtures/truth/paper_special45.yaml", seed=4)
    run = fg.calibrate("fixtures/plans/standard_special45.yaml", recording)
    calibrated = fg.apply(run.result.imu_model(), recording)

Conventions (frames, DCMs, units): docs/conventions.md.
"""

__version__ = "0.1.0"

#: Public names and the module that defines each.
_PUBLIC = {
    "load": "api", "derive": "api", "verify": "api", "evaluate": "api", "load_plan": "api", "load_truth": "api",
    "simulate": "api", "read_recording": "api", "recording_from_arrays": "api", "write_recording": "api",
    "calibrate": "api", "write_calibration": "api", "load_calibration": "api", "apply": "api",
    "init_workspace": "api", "CalibrationModel": "calibration.estimator", "ImuModel": "calibration.imu_model",
    "FixtureError": "errors",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str):
    if name in _PUBLIC:
        import importlib

        value = getattr(importlib.import_module(f".{_PUBLIC[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'fixturegen' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_PUBLIC))
