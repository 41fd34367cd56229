"""The verify stage: takes a plan.mcap and gives a verdict (`VerifyOutcome`, verify.json) from
flying it in closed loop against the vehicle's plant FMU.

`run` (read, settle, fly, measure, report), `cosim` (the FMU driven through FMPy), `types`,
`study` (the paper's Fig. 4 feedforward comparison), `cli` (the click commands).
"""
