"""The dynamics stage: takes flat-output jets σ, σ̇ … σ⁽⁴⁾ and a VehicleModel and gives the full
state and inputs (attitude, ω_b, α_b, base motion, f_t, τ_b, τ_η, rotor thrusts).

`flatness` is the numpy reference (Pinocchio as its oracle in the tests); `flatmap` is the same
map and the Table I values compiled from `flatmap.c` for the temporal search.
"""
