"""The linear systems of the time step: the pressure Poisson equation's assembly
(:mod:`.pressure`), the viscous term, explicit or as an implicit (backward Euler) system
(:mod:`.viscosity`), and the sparse solvers both use (:mod:`.linsolve`: AMG-preconditioned
CG, Jacobi CG, direct).  What is solved when is the scheme's business; this layer only
builds and solves the matrices.
"""
