"""The MPS discretisation: particles' neighbourhoods (:mod:`.neighbors`, the compact neighbour
lists and their builders) and the MPS operators on them (:mod:`.operators`: number density,
Eq. 5 gradient, Eq. 6 Laplacian, divergence and their renormalised forms).
"""
