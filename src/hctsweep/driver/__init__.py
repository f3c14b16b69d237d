"""Running a simulation: a scene from the config to its records and dataset (:mod:`.run`,
:mod:`.records`), checkpoints and resume (:mod:`.checkpoint`), the search for the box that
delivers a discharge hematocrit (:mod:`.discharge`) and the process set-up (threads, numba
warm-up; :mod:`.runtime`).
"""
