"""Moved to ``hctsweep compare-integrators`` (hctsweep.analysis.integrator_comparison); same options."""
import sys

from hctsweep.cli import main

if __name__ == "__main__":
    sys.exit(main(["compare-integrators", *sys.argv[1:]]))
