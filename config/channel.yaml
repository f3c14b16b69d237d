# The paper's channel with RBCs entering and leaving (scene `channel`; its fluid
# recirculates: what leaves at x = L enters at x = 0), for the periodic-vs-channel
# comparison:
#   snakemake --cores 2 --configfile config/channel.yaml
# Overlaid on config/config.yaml. Everything goes under results/channel/ (runs, summary,
# figures) and logs/channel/; (Δp)0 comes from the periodic plasma run with the same
# numerics, as in the periodic sweep. The channel has no transit window: the middle part
# selects the RBC ages, averages over t/T0 in [t_start, t_end].
# Cost at the paper's resolution: docs/performance.md#channel-scene.
workflow:
  rbc_scene: channel
  calibration_overlay: ''  # the printed constants only (a calibrated series would double the channel runs)
analysis:
  window: time
