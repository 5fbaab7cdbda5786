"""Small fully connected networks in numpy with the reference's choices (4.3.2): ReLU hidden layers,
he_uniform initialisation, Adam.

Why numpy and not torch: A2C with experience replay updates after every environment step on a
batch of 50 through networks of a few dozen neurons; there torch spends ~1.2 ms of CPU per
update in dispatch overhead, numpy ~0.1 ms. On a shared 2-core machine that is the difference
between minutes and an hour of training. The gradients are checked against finite differences
in tests/agents/test_algos.py.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class MLP:
    """``n_in -> hidden... -> n_out`` with ReLU between layers and a linear output.

    An actor's softmax is applied on the logits by the caller; a critic's output is the value.
    """

    def __init__(self, n_in: int, hidden: Sequence[int], n_out: int, rng: np.random.Generator):
        self.sizes = [int(n_in), *(int(h) for h in hidden), int(n_out)]
        self.W: list[np.ndarray] = []
        self.b: list[np.ndarray] = []
        for a, b in zip(self.sizes[:-1], self.sizes[1:], strict=True):
            bound = np.sqrt(6.0 / a)  # he_uniform: U(-sqrt(6 / fan_in), +sqrt(6 / fan_in))
            self.W.append(rng.uniform(-bound, bound, (a, b)))
            self.b.append(np.zeros(b))

    @property
    def params(self) -> list[np.ndarray]:
        """Weights and biases, layer by layer (W0, b0, W1, b1, ...)."""
        return [p for pair in zip(self.W, self.b, strict=True) for p in pair]

    def forward(self, x: np.ndarray) -> np.ndarray:
        """Outputs for a batch ``x`` of shape (n, n_in)."""
        h = np.asarray(x, dtype=np.float64)
        for i, (W, b) in enumerate(zip(self.W, self.b, strict=True)):
            h = h @ W + b
            if i < len(self.W) - 1:
                h = np.maximum(h, 0.0)
        return h

    def forward_cached(self, x: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """Outputs and the layer inputs needed by ``backward``."""
        h = np.asarray(x, dtype=np.float64)
        inputs = []
        for i, (W, b) in enumerate(zip(self.W, self.b, strict=True)):
            inputs.append(h)
            h = h @ W + b
            if i < len(self.W) - 1:
                h = np.maximum(h, 0.0)
        return h, inputs

    def backward(self, inputs: list[np.ndarray], grad_out: np.ndarray) -> list[np.ndarray]:
        """Gradients (same order as ``params``) of a loss whose gradient on the outputs is ``grad_out``."""
        grads: list[np.ndarray] = []
        g = grad_out
        for i in range(len(self.W) - 1, -1, -1):
            x = inputs[i]
            grads.append(g.sum(axis=0))  # b_i
            grads.append(x.T @ g)  # W_i
            if i > 0:
                g = (g @ self.W[i].T) * (x > 0.0)  # through the ReLU that produced x
        return grads[::-1]

    def state(self) -> dict[str, np.ndarray]:
        """Weights as arrays named W0, b0, ... (for .npz files)."""
        return {f"{k}{i}": p for i, (W, b) in enumerate(zip(self.W, self.b, strict=True))
                for k, p in (("W", W), ("b", b))}

    def load(self, state) -> None:
        """Restore ``state()``; the layer sizes must match."""
        for i in range(len(self.W)):
            if state[f"W{i}"].shape != self.W[i].shape:
                raise ValueError(f"layer {i}: weights of shape {state[f'W{i}'].shape}, "
                                 f"expected {self.W[i].shape}")
            self.W[i] = np.array(state[f"W{i}"], dtype=np.float64)
            self.b[i] = np.array(state[f"b{i}"], dtype=np.float64)

    def n_parameters(self) -> int:
        """Number of trainable parameters."""
        return sum(p.size for p in self.params)


class Adam:
    """Adam (Kingma and Ba) over a list of arrays, updated in place; torch's defaults."""

    def __init__(self, params: list[np.ndarray], lr: float, betas=(0.9, 0.999), eps: float = 1e-8):
        self.lr, self.b1, self.b2, self.eps = lr, betas[0], betas[1], eps
        self.m = [np.zeros_like(p) for p in params]
        self.v = [np.zeros_like(p) for p in params]
        self.t = 0

    def step(self, params: list[np.ndarray], grads: list[np.ndarray]) -> None:
        """One update of ``params`` (in place) along ``grads``."""
        self.t += 1
        c1 = 1.0 - self.b1 ** self.t
        c2 = 1.0 - self.b2 ** self.t
        for p, g, m, v in zip(params, grads, self.m, self.v, strict=True):
            m *= self.b1
            m += (1.0 - self.b1) * g
            v *= self.b2
            v += (1.0 - self.b2) * g * g
            p -= self.lr * (m / c1) / (np.sqrt(v / c2) + self.eps)

    def state(self) -> dict:
        """Moments and step count."""
        return {"m": [a.copy() for a in self.m], "v": [a.copy() for a in self.v], "t": self.t}

    def load(self, state: dict) -> None:
        """Restore ``state()``."""
        self.m = [np.array(a) for a in state["m"]]
        self.v = [np.array(a) for a in state["v"]]
        self.t = int(state["t"])


def log_softmax(z: np.ndarray) -> np.ndarray:
    """Row-wise log of the softmax, numerically stable."""
    z = z - z.max(axis=-1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=-1, keepdims=True))
