"""Studies built on the core: weight tuning, stability margins, robustness maps, Monte Carlo,
swing-up and trajectory optimisation, the rig's benchmark scores and identification from
measured data. They take a model by name and return data; drawing it is the paper layer's.
"""
