"""Studies built on the engine: sensitivities, failure rules, Monte Carlo, the ground test and its fit (appendix C)."""
