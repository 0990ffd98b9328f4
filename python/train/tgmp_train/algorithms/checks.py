"""Fail-loud checks for training tensors: a NaN or inf stops training with a diagnosis.

The runner and the update rules pass every tensor that can go bad (observations, reward terms,
losses, gradients) through :func:`check_finite` with a name that says where it came from, so the
error names the tensor, the term, and the first bad index instead of a later, unrelated crash.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch


class NonFiniteError(FloatingPointError):
    """A training tensor holds NaN or inf.

    Attributes:
        name: What the tensor is, e.g. ``"reward term 'joint_acc'"`` or ``"loss surrogate"``.
        num_bad: Number of non-finite entries.
        first_index: Index (as a tuple) of the first non-finite entry.
    """

    def __init__(
        self, name: str, num_bad: int, numel: int, first_index: tuple[int, ...], value: float
    ) -> None:
        self.name = name
        self.num_bad = num_bad
        self.first_index = first_index
        super().__init__(
            f"{name} is not finite in {num_bad} of {numel} entries (first at index {first_index}: {value})"
        )


def check_finite(name: str, tensor: torch.Tensor) -> None:
    """Raises when a tensor holds NaN or inf.

    Args:
        name: Description used in the error message.
        tensor: Any floating-point tensor.

    Raises:
        NonFiniteError: At least one entry is NaN or infinite.
    """
    if not tensor.is_floating_point():
        return
    finite = torch.isfinite(tensor)
    if bool(finite.all()):
        return
    bad = (~finite).nonzero()
    first = tuple(int(i) for i in bad[0]) if bad.numel() else ()
    raise NonFiniteError(name, int(bad.shape[0]), tensor.numel(), first, float(tensor[first].detach()))


def check_gradients(name: str, named_parameters: Iterable[tuple[str, torch.nn.Parameter]]) -> None:
    """Raises when a parameter gradient holds NaN or inf.

    Args:
        name: The model the parameters belong to (e.g. ``"actor-critic"``).
        named_parameters: ``module.named_parameters()``.

    Raises:
        NonFiniteError: Names the first parameter whose gradient is not finite.
    """
    for param_name, param in named_parameters:
        if param.grad is not None:
            check_finite(f"gradient of {name} parameter '{param_name}'", param.grad)
