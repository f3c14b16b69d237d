"""What is computed from states and runs: measurements on a particle state (:mod:`.metrics`:
pressure drop, flow rate, profiles, hematocrits), run and sweep summaries against Pries and
the paper (:mod:`.summary`), figures (:mod:`.plots`), the benchmark table
(:mod:`.benchmarking`), the stability map (:mod:`.stress`) and the explicit-vs-implicit
integrator comparison (:mod:`.integrator_comparison`).
"""
