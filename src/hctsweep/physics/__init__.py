"""The model's physics, independent of the discretisation: the membrane's springs and their
energy (Eqs. 1-4, :mod:`.membrane`), the RBC rest shape by relaxation from a circle (paper
Appendix, :mod:`.shape`) and the in-vitro formulas of Pries et al. the sweep is compared
with (:mod:`.pries`).
"""
