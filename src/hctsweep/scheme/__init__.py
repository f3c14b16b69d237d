"""The time step: :class:`.solver.Simulation` and the stages it runs (time-step selection,
predictor, projection, particle shifting, per-step guards), the step hooks through which
the RBC membranes and the channel's RBC flow plug in (:mod:`.hooks`, :mod:`.coupling`,
:mod:`.rbc_flow`) and the simulation's checkpointable state (:mod:`.simstate`).
"""
