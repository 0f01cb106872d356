"""The hyperparameter sweep of the paper's Fig. 6: layers, hidden units, learning rate and epochs.

Each panel varies one setting of the MLP (eqs. 15-16) around the others and reports the training,
validation and test loss of the fitted model: its training objective, the mean one-step MSE of the
changes normalised by the training split's variance (so the three share one scale). Models here are fitted
without best-epoch selection, so the panels show what each setting does, over-fitting included.
Data: noisy-PID hover flights, split by episode into train / validation / test.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from tqdm import tqdm

from mjlearn.data import Dataset
from mjlearn.evaluation import one_step
from mjlearn.experiments.collect import CollectConfig, collect
from mjlearn.models import make_model

PANELS = ("layers", "hidden", "lr", "epochs")


@dataclass(frozen=True)
class SweepConfig:
    """What to sweep (defaults: a few minutes on two cores; Fig. 6's base settings)."""

    robot: str = "ionocraft"  # robot whose noisy-PID flights are learned
    episodes: int = 60  # flights collected, split 70/15/15 by episode
    steps: int = 100  # control steps per flight (Table I: 100)
    seed: int = 0  # seed of the data, the split and every model
    layers: tuple[int, ...] = (1, 2, 3, 4)  # panel a: hidden layers (100 units, lr 1e-3)
    hidden: tuple[int, ...] = (25, 50, 100, 200)  # panel b: units per layer (3 layers, lr 1e-3)
    lr: tuple[float, ...] = (1e-4, 1e-3, 1e-2)  # panel c: learning rate (3 layers of 100)
    epochs: tuple[int, ...] = (5, 10, 25, 50)  # panel d: epochs (lr 1e-3, 100 units), per epoch_layers
    epoch_layers: tuple[int, ...] = (2, 3)  # panel d: one curve per layer count
    base_epochs: int = 25  # epochs of panels a-c
    base_hidden: int = 100  # units per layer where they are not swept
    base_layers: int = 3  # layers of panels b and c (Fig. 6)
    base_lr: float = 1e-3  # learning rate where it is not swept


QUICK = SweepConfig(
    episodes=12,
    steps=50,
    layers=(1, 2),
    hidden=(25, 100),
    lr=(1e-3, 1e-2),
    epochs=(2, 5),
    epoch_layers=(2,),
    base_epochs=3,
)


def _runs(config: SweepConfig) -> list[tuple[str, str, dict]]:
    """(panel, curve, MLP options) for every fit of the sweep."""
    base = {"hidden": config.base_hidden, "lr": config.base_lr, "epochs": config.base_epochs}
    runs = [("layers", "", {**base, "layers": n}) for n in config.layers]
    runs += [("hidden", "", {**base, "layers": config.base_layers, "hidden": n}) for n in config.hidden]
    runs += [("lr", "", {**base, "layers": config.base_layers, "lr": v}) for v in config.lr]
    runs += [
        ("epochs", f"{layers} layers", {**base, "layers": layers, "epochs": n})
        for layers in config.epoch_layers
        for n in config.epochs
    ]
    return runs


def sweep(config: SweepConfig = SweepConfig(), data: Dataset | None = None, progress: bool = False) -> dict:
    """Fit every configuration of the sweep; return the losses per panel."""
    if data is None:
        data = collect(
            CollectConfig(
                robot=config.robot,
                controller="pid-noise",
                episodes=config.episodes,
                steps=config.steps,
                seed=config.seed,
            )
        )[0]
    train, validation, test = data.split((0.7, 0.15, 0.15), seed=config.seed)
    panels: dict = {panel: [] for panel in PANELS}
    for panel, curve, options in tqdm(_runs(config), desc="sweep", disable=not progress):
        model = make_model("mlp", data.robot, data.variables, seed=config.seed, **options)
        model.fit(train)
        panels[panel].append(
            {
                "value": options[panel],
                "curve": curve,
                "options": options,
                **{
                    f"{name}_loss": one_step(model, part, reference=train)["mean_nmse"]
                    for name, part in (("train", train), ("val", validation), ("test", test))
                },
            }
        )
    return {
        "config": dataclasses.asdict(config),
        "episodes": {"train": train.n_episodes, "validation": validation.n_episodes, "test": test.n_episodes},
        "loss": "mean one-step MSE / variance of the training split's true change",
        "panels": panels,
    }
