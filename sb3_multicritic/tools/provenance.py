"""What a run actually trained with: the algorithm's resolved arguments, the precision its hidden layers ran in, the
library versions, the CPU and the project's commit."""

import importlib.metadata
import inspect
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

#: The distributions whose versions can change a run's numbers.
VERSIONED = ("torch", "stable_baselines3", "gymnasium", "numpy", "numba", "pybullet", "sb3_multicritic")
#: Precisions of the hidden layers, as :func:`precision` reports them; ``"unknown"`` for a legacy record that does
#: not say (see :func:`recorded_precision`).
PRECISIONS = ("float32", "bfloat16")


def versions() -> dict[str, str]:
    """The versions of Python and of :data:`VERSIONED` (``"not installed"`` for one that is not)."""
    found = {"python": platform.python_version()}
    for name in VERSIONED:
        try:
            found[name] = importlib.metadata.version(name.replace("_", "-"))
        except importlib.metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; elsewhere :func:`platform.processor`)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def git_commit() -> str | None:
    """The commit of the checkout this package runs from (``+dirty`` with uncommitted changes), None outside one."""
    folder = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=folder, capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=folder, capture_output=True, text=True, timeout=10
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "") if commit else None


def machine() -> dict[str, Any]:
    """Where a run ran: platform, CPU model and count, the versions (:func:`versions`), whether the CPU computes
    bfloat16 natively (if not, a ``mixed_precision`` policy trains in float32), the process's torch threads and the
    project's commit."""
    import torch as th

    from sb3_multicritic.common.policies import native_bfloat16

    return dict(
        platform=platform.platform(),
        processor=platform.processor() or platform.machine(),
        cpu_model=cpu_model(),
        cpus=os.cpu_count(),
        **versions(),
        native_bfloat16=native_bfloat16("cpu"),
        torch_threads=th.get_num_threads(),
        git_commit=git_commit(),
    )


def precision(model: Any) -> str:
    """
    The precision the hidden layers of ``model``'s policy ran in, as it happened: ``"bfloat16"`` for a
    ``mixed_precision`` policy on a device with native bfloat16 products, ``"float32"`` otherwise (including a
    ``mixed_precision`` policy on a CPU without them, which falls back to float32).
    """
    from sb3_multicritic.common.policies import native_bfloat16

    policy = model.policy
    mixed = bool(getattr(policy, "mixed_precision", False))
    return "bfloat16" if mixed and native_bfloat16(policy.device.type) else "float32"


def _plain(value: Any) -> Any:
    """A JSON-ready form of an argument: schedules and classes by their repr, containers element-wise."""
    if isinstance(value, dict):
        return {str(key): _plain(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(item) for item in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if hasattr(value, "item") and callable(value.item):  # numpy and torch scalars
        return value.item()
    return repr(value)


def resolved_arguments(model: Any) -> dict[str, Any]:
    """
    Every argument of ``model``'s constructor (but ``policy`` and ``env``) as the model holds it after setup: the
    defaults resolved (``ratio``, ``action_groups``, ``n_critics``), ``policy_kwargs`` as the policy received them,
    schedules by their repr; plus ``n_envs`` and ``device``.
    """
    parameters = inspect.signature(type(model).__init__).parameters
    arguments = {}
    for name in parameters:
        if name in ("self", "policy", "env", "_init_setup_model") or name.startswith("_"):
            continue
        if name == "policy_kwargs":
            arguments[name] = _plain(model.policy_kwargs)
        elif hasattr(model, name):
            arguments[name] = _plain(getattr(model, name))
    arguments.update(policy=type(model.policy).__name__, n_envs=int(model.n_envs), device=str(model.device))
    return arguments


def provenance(model: Any) -> dict[str, Any]:
    """What ``model`` trained with: ``algorithm``, ``arguments`` (:func:`resolved_arguments`), ``normalize_value``,
    ``ratio``, ``precision`` (:func:`precision`) and ``machine`` (:func:`machine`)."""
    arguments = resolved_arguments(model)
    return dict(
        algorithm=type(model).__name__,
        arguments=arguments,
        ratio=arguments.get("ratio", "joint"),
        normalize_value=bool(arguments.get("normalize_value", False)),
        precision=precision(model),
        machine=machine(),
    )


def recorded_precision(run: dict[str, Any]) -> str:
    """
    The precision of a grid run from its ``metrics.json``: its ``precision`` record; for a run from before that
    record, inferred from its ``mixed_precision`` setting and its machine's ``native_bfloat16`` (float32 without
    ``mixed_precision``; ``"unknown"`` when the machine record does not say).
    """
    if run.get("precision") in PRECISIONS:
        return run["precision"]
    policy_kwargs = (run.get("hyperparams") or {}).get("policy_kwargs") or {}
    if not isinstance(policy_kwargs, dict) or not policy_kwargs.get("mixed_precision"):
        return "float32"
    native = (run.get("machine") or {}).get("native_bfloat16")
    return "unknown" if native is None else ("bfloat16" if native else "float32")


__all__ = ["machine", "precision", "provenance", "recorded_precision", "resolved_arguments", "versions"]
