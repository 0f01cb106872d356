"""iCEM (Pinneri et al. 2020, "Sample-efficient cross-entropy method for real-time planning").

CEM with four changes that spend fewer samples: time-correlated *colored* noise (power spectrum
1/f^beta along the horizon, so a perturbation lasts long enough to move the robot), a population that
shrinks over iterations (N / gamma^i, at least twice the elites), a fraction xi of the elites kept
into the next iteration, and that fraction of the last elites shifted one step and carried into the
next decision. The mean is added as a candidate in the last iteration; the best sequence seen in any
iteration is the plan (its first action is applied).
"""

from __future__ import annotations

import math

import torch

from mjlearn.mpc.dynamics.base import TrajectoryDynamics
from mjlearn.mpc.planners.base import Plan, Planner
from mjlearn.suite.objectives import Objective


def colored_noise(
    n: int, horizon: int, beta: float, generator: torch.Generator, channels: int = 4
) -> torch.Tensor:
    """(n, horizon, channels) unit-variance Gaussian noise with power spectrum 1/f^beta along the horizon.

    Gaussian Fourier coefficients scaled by f^(-beta/2) (the lowest frequency standing in for f = 0)
    and transformed back, normalised so that each step has unit variance, as in Timmer & Koenig (1995).
    """
    if beta == 0.0 or horizon < 2:
        return torch.randn(n, horizon, channels, generator=generator, dtype=torch.float64)
    frequencies = torch.fft.rfftfreq(horizon, dtype=torch.float64)
    frequencies[0] = frequencies[1]
    scale = frequencies ** (-beta / 2.0)
    shape = (n, channels, frequencies.numel())
    real = torch.randn(*shape, generator=generator, dtype=torch.float64) * scale
    imaginary = torch.randn(*shape, generator=generator, dtype=torch.float64) * scale
    imaginary[..., 0] = 0.0  # the mean and (even horizons) the Nyquist term are real
    real[..., 0] *= math.sqrt(2.0)
    if horizon % 2 == 0:
        imaginary[..., -1] = 0.0
        real[..., -1] *= math.sqrt(2.0)
    signal = torch.fft.irfft(torch.complex(real, imaginary), n=horizon, dim=-1)
    # Step variance: (2 s_0^2 + 4 sum_k s_k^2 [+ 2 s_Nyquist^2]) / horizon^2 over the coefficients.
    weights = 4.0 * scale**2
    weights[0] = 2.0 * scale[0] ** 2
    if horizon % 2 == 0:
        weights[-1] = 2.0 * scale[-1] ** 2
    std = torch.sqrt(weights.sum()) / horizon
    return (signal / std).transpose(1, 2).contiguous()


class ICEMPlanner(Planner):
    """iCEM: `samples` is the first iteration's population N, `iterations` the refinements,
    `noise_beta` the noise colour, `population_decay` gamma, `keep_elites` xi, `smoothing` the
    momentum alpha of mean and std, `min_sigma_fraction` the floor of the refitted std."""

    def reset(self) -> None:
        super().reset()
        self._carried: torch.Tensor | None = None  # elites of the last decision, shifted one step

    def population(self, iteration: int) -> int:
        """New samples drawn in `iteration` (0-based): max(N / gamma^i, 2 x elites), at least 1."""
        config = self.config
        return max(1, round(config.samples / config.population_decay**iteration), 2 * config.elites)

    def _kept(self) -> int:
        return math.ceil(self.config.keep_elites * self.config.elites)

    def plan(
        self,
        dynamics: TrajectoryDynamics,
        objective: Objective,
        x0: torch.Tensor,
        guide: torch.Tensor | None = None,
    ) -> Plan:
        config = self.config
        horizon = config.horizon
        mean = self.nominal()
        std = self.sigma.expand_as(mean).clone()
        kept = self._carried if config.warm_start else None
        best_actions, best_cost, best_states = None, None, None
        elites = None
        for iteration in range(config.iterations):
            noise = colored_noise(
                self.population(iteration), horizon, config.noise_beta, self.generator, self.nu
            )
            samples = self.clamp(mean + std * noise)
            if iteration == config.iterations - 1:
                samples[0] = mean
            if iteration == 0:
                self.with_guide(samples, guide)
            candidates = samples if kept is None else torch.cat([samples, kept])
            cost, states = self.score(dynamics, objective, x0, candidates)
            order = torch.argsort(cost)
            if best_cost is None or cost[order[0]] < best_cost[0]:
                best_actions, best_cost, best_states = (
                    candidates[order[:1]],
                    cost[order[:1]],
                    states[order[:1]],
                )
            elites = candidates[order[: config.elites]]
            kept = elites[: self._kept()] if self._kept() > 0 else None
            refit = elites.std(dim=0) if elites.shape[0] > 1 else torch.zeros_like(std)
            mean = config.smoothing * mean + (1 - config.smoothing) * elites.mean(dim=0)
            std = (config.smoothing * std + (1 - config.smoothing) * refit).clamp_min(
                config.min_sigma_fraction * self.sigma
            )
        carried = elites[: self._kept()] if self._kept() > 0 else None
        self._carried = None if carried is None else torch.cat([carried[:, 1:], carried[:, -1:]], dim=1)
        return self.choose(best_actions, best_cost, best_states)
