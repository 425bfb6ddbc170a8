"""The encoder and its training heads in one module, so one state dict holds them all."""

from __future__ import annotations

from torch import nn

from tasks.encoders import Encoder
from tasks.encoders.checkpoints import CheckpointParts, load_strict
from tasks.train import heads
from tasks.train.dann import domain_head


class FineTuneModel(nn.Module):
    def __init__(
        self,
        encoder: Encoder,
        n_instances: int,
        with_domain_head: bool,
        pretrained: CheckpointParts | None = None,
    ) -> None:
        super().__init__()
        d = encoder.feature_dim
        self.encoder = encoder
        self.projector = heads.projector(d)
        self.predictor = heads.predictor()
        self.classifier = heads.instance_classifier(d, n_instances)
        self.domain_head = domain_head(d) if with_domain_head else None
        if pretrained is not None and pretrained.projector is not None:
            load_strict(self.projector, pretrained.projector, "SimSiam projector")
        if pretrained is not None and pretrained.predictor is not None:
            load_strict(self.predictor, pretrained.predictor, "SimSiam predictor")

    def trainable_parameters(self) -> list[nn.Parameter]:
        modules: list[nn.Module] = [self.encoder.last_stage(), self.projector, self.predictor]
        modules.append(self.classifier)
        if self.domain_head is not None:
            modules.append(self.domain_head)
        return [p for m in modules for p in m.parameters()]
