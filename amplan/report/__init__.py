"""The report stage: takes a PlanResult (and the verify outcome) and gives what people read:
`summary` (summary.json and the console table), `plots` (plots/*.png), `compare` (two output
folders → regressions)."""
