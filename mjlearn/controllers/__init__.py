"""Controllers: reset() at episode start, act(observation) -> action once per control step."""
