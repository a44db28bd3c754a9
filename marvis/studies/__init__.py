"""Studies over many runs: result plans and reports, seed comparisons, flow evaluation, packing the shipped model."""
