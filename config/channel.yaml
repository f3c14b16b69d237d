# The paper's open channel with RBC inflow (scene `channel`), for the periodic-vs-channel
# comparison:
#   snakemake --cores 2 --configfile config/channel.yaml
# Overlaid on config/config.yaml. Everything goes under results/channel/ (runs, summary,
# figures) and logs/channel/; (Δp)0 comes from the open-channel plasma run with the same
# numerics (the workflow pins numerics.gradient = min for both). The channel has no transit
# window: the middle part selects the RBC ages, averages over t/T0 in [t_start, t_end].
# Cost at the paper's resolution: docs/performance.md#open-channel.
workflow:
  rbc_scene: channel
analysis:
  window: time
