"""Small fully connected networks with the reference's choices (4.3.2): ReLU hidden layers, he_uniform."""

from __future__ import annotations

from collections.abc import Sequence

from torch import nn


def mlp(n_in: int, hidden: Sequence[int], n_out: int, activation: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """A feed-forward net ``n_in -> hidden... -> n_out`` with he_uniform weights and zero biases.

    The output layer is linear: an actor's softmax is applied by its Categorical distribution
    (logits), a critic's output is the value itself.
    """
    layers: list[nn.Module] = []
    sizes = [n_in, *hidden]
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        layers += [nn.Linear(a, b), activation()]
    layers.append(nn.Linear(sizes[-1], n_out))
    for layer in layers:
        if isinstance(layer, nn.Linear):
            nn.init.kaiming_uniform_(layer.weight, nonlinearity="relu")  # he_uniform
            nn.init.zeros_(layer.bias)
    return nn.Sequential(*layers)


def count_parameters(net: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in net.parameters() if p.requires_grad)
