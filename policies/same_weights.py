"""Whether two residual-policy checkpoints hold the same policy, bit for bit.

    python -m policies.same_weights A B

`make train` is meant to give the shipped checkpoint again; its files cannot show that by
their hashes (model.zip carries the zip's own timestamps). This compares what the policy is:
every parameter tensor of the policy (model.zip's ``policy.pth``) and the VecNormalize
statistics (observation and return means, variances and counts, clip and epsilon). It prints
each tensor or statistic that differs with its largest absolute difference, then one line:
"identical" or how many differ. Exit code 0 when identical, 1 when not, 2 on bad input
(a directory without a checkpoint, a checkpoint without the files).
"""

from __future__ import annotations

import argparse
import io
import pickle
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from policies.residual import MODEL_FILE, VECNORM_FILE, checkpoint_dir
from sim.exceptions import ConfigError, StepbenchError

POLICY_ENTRY = "policy.pth"
"""The member of SB3's model.zip that holds the policy's state dict."""


def policy_tensors(directory: Path) -> dict[str, np.ndarray]:
    """The policy's parameter tensors of checkpoint ``directory``, as float64 arrays."""
    import torch

    path = directory / MODEL_FILE
    try:
        with zipfile.ZipFile(path) as z:
            raw = z.read(POLICY_ENTRY)
    except (OSError, KeyError, zipfile.BadZipFile) as exc:
        raise ConfigError(
            f"checkpoint {directory}: no {POLICY_ENTRY} in {MODEL_FILE} ({exc})"
        ) from None
    state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    return {k: v.detach().to(torch.float64).numpy() for k, v in state.items()}


def normalisation(directory: Path) -> dict[str, np.ndarray]:
    """The VecNormalize statistics of checkpoint ``directory`` (name -> array)."""
    path = directory / VECNORM_FILE
    try:
        with path.open("rb") as f:
            vn: Any = pickle.load(f)  # noqa: S301 - a checkpoint this project wrote
    except OSError as exc:
        raise ConfigError(f"checkpoint {directory}: cannot read {VECNORM_FILE} ({exc})") from None
    # the instance's own attributes: an unpickled VecNormalize has no venv, and its
    # __getattr__ forwards a missing name to it (recursing)
    state = vars(vn)
    out: dict[str, np.ndarray] = {}
    for name in ("obs_rms", "ret_rms"):
        rms = state.get(name)
        if rms is None:
            continue
        for field in ("mean", "var", "count"):
            out[f"{name}.{field}"] = np.asarray(vars(rms)[field], dtype=np.float64)
    for name in ("clip_obs", "clip_reward", "epsilon", "gamma"):
        if name in state:
            out[name] = np.asarray(state[name], dtype=np.float64)
    return out


def differences(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> dict[str, float]:
    """name -> largest |a - b| of every entry that differs (inf: present in one only, or of
    another shape; NaN where both are NaN counts as equal)."""
    out: dict[str, float] = {}
    for name in sorted(set(a) | set(b)):
        x, y = a.get(name), b.get(name)
        if x is None or y is None or x.shape != y.shape:
            out[name] = float("inf")
            continue
        same = (x == y) | (np.isnan(x) & np.isnan(y))
        if not same.all():
            out[name] = float(np.nanmax(np.abs(x - y)))
    return out


def compare(a: str | Path, b: str | Path) -> dict[str, float]:
    """The differences (``differences``) between checkpoints ``a`` and ``b``: their policy
    tensors, then their normalisation statistics (prefixed ``vecnormalize.``)."""
    da, db = checkpoint_dir(a), checkpoint_dir(b)
    diff = differences(policy_tensors(da), policy_tensors(db))
    norm = differences(normalisation(da), normalisation(db))
    diff.update({f"vecnormalize.{k}": v for k, v in norm.items()})
    return diff


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m policies.same_weights", description=__doc__)
    p.add_argument("a", help="checkpoint directory")
    p.add_argument("b", help="checkpoint directory")
    args = p.parse_args(argv)
    try:
        diff = compare(args.a, args.b)
    except StepbenchError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for name, d in diff.items():
        print(f"{name}: max |difference| {d:.3g}")
    if not diff:
        print("identical: every policy tensor and the normalisation statistics, bit for bit")
        return 0
    print(f"{len(diff)} differ")
    return 1


if __name__ == "__main__":
    sys.exit(main())
