# Helpers shared by the rules: config validation and how a rule hands config to the CLI.
import json

from snakemake.utils import validate

import hctsweep
from hctsweep.config import ConfigError, config_from_dict

# The package's strict loader first (one-line errors; it also reads YAML-1.1 numbers such as
# 1e-6, which PyYAML leaves as strings), then the JSON Schema on the resolved values.
try:
    _resolved = config_from_dict(config)
except ConfigError as exc:
    raise WorkflowError(f"invalid config: {exc}") from None
config.update(_resolved.to_dict())
validate(config, schema="../schemas/config.schema.yaml")

RESULTS = "results"
LOGS = "logs"
VERSION = hctsweep.__version__
# the plasma run: workflow.plasma_scene (periodic channel by default; the open channel is not yet stable)
PLASMA_SCENE = config["workflow"]["plasma_scene"]


def config_json(*sections):
    """The named config sections as a JSON string for `hctsweep --config-json`.

    A rule gets only the sections it reads, so that changing, say, the Hct list does not
    rerun the rest-shape relaxation (Snakemake reruns a rule when its params change).
    """
    return json.dumps({s: config[s] for s in sections}, sort_keys=True)


def config_hash(*sections):
    """Short hash of the named config sections (names files that depend on them)."""
    import hashlib

    return hashlib.sha1(config_json(*sections).encode()).hexdigest()[:12]
