"""Package data: the demo scan and its truth, default parameters, the IDS file."""
