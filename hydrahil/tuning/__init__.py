"""Gains from the plant models: the sampled-data design of robust-pi and its cache, robust
stability over the uncertainty grid, closed-form step costs, and the population searches
(SCA, PSO). Below the laws, which take the designed gains; the objectives that run a
law in a simulated loop are in :mod:`hydrahil.gain_search`."""
