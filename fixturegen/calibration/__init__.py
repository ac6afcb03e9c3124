"""Stage 4, calibrate: test plans (`plan`), recordings (`recording`), reference values (`reference`,
`segments`), the INS error model (`imu_model`), the estimator (`estimator`), the simulator
(`simulate`), one calibration end to end (`run`), its report and calibration.json (`report`), applying
it (`apply`), and the observability of the fixture's deviations with their joint estimate
(`observability`)."""
