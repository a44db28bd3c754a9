"""The networks and their layers: MARVIS, the baselines, LME, EGC, optical flow, losses and metrics."""
