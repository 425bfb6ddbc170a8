"""SimSiam projector g and predictor h (the official layer layout, so SimSiam keys load as they
are), and the linear instance classifier c."""

from __future__ import annotations

from torch import nn

PROJ_DIM = 2048
PRED_HIDDEN = 512


def projector(feature_dim: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(feature_dim, PROJ_DIM, bias=False),
        nn.BatchNorm1d(PROJ_DIM),
        nn.ReLU(inplace=True),
        nn.Linear(PROJ_DIM, PROJ_DIM, bias=False),
        nn.BatchNorm1d(PROJ_DIM),
        nn.ReLU(inplace=True),
        nn.Linear(PROJ_DIM, PROJ_DIM),
        nn.BatchNorm1d(PROJ_DIM, affine=False),
    )


def predictor() -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(PROJ_DIM, PRED_HIDDEN, bias=False),
        nn.BatchNorm1d(PRED_HIDDEN),
        nn.ReLU(inplace=True),
        nn.Linear(PRED_HIDDEN, PROJ_DIM),
    )


def instance_classifier(feature_dim: int, n_instances: int) -> nn.Linear:
    c = nn.Linear(feature_dim, n_instances)
    nn.init.normal_(c.weight, mean=0.0, std=0.01)
    nn.init.zeros_(c.bias)
    return c
