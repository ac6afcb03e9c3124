"""Stage 2, derive and verify: chain algebra (`chain`), the closed forms of a fixture, turntable or
station (`derive`), their proofs and numeric checks (`verify`), metrics of the correction (`metrics`,
`metrics_report`), comparison with a matrix typed in by hand (`compare`) and evaluation at given
inputs (`evaluate`)."""
