"""`fixturegen paper`: the paper's evaluation regenerated (`run`), on the evaluation helpers of
`evaluation` (docs/evaluation.md)."""
