"""policies.same_weights: a checkpoint against itself, against a copy with one weight moved by
one ulp, and bad input."""

from __future__ import annotations

import io
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from policies.residual import DEFAULT_CHECKPOINT, MODEL_FILE
from policies.same_weights import POLICY_ENTRY, compare, differences, main


def _nudged_copy(tmp_path: Path) -> tuple[Path, str]:
    """A copy of the shipped checkpoint with one entry of one tensor moved to the next float."""
    out = tmp_path / "nudged"
    shutil.copytree(DEFAULT_CHECKPOINT, out)
    src = out / MODEL_FILE
    with zipfile.ZipFile(src) as z:
        members = {info: z.read(info.filename) for info in z.infolist()}
    name = ""
    for info, raw in members.items():
        if info.filename.endswith(POLICY_ENTRY):
            state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
            name = sorted(k for k, v in state.items() if v.numel())[0]
            t = state[name]
            flat = t.view(-1)
            flat[0] = torch.nextafter(flat[0], flat[0] + 1)
            buf = io.BytesIO()
            torch.save(state, buf)
            members[info] = buf.getvalue()
    with zipfile.ZipFile(src, "w") as z:
        for info, raw in members.items():
            z.writestr(info, raw)
    return out, name


def test_a_checkpoint_is_identical_to_itself_and_a_one_ulp_change_is_found(tmp_path, capsys):
    assert compare(DEFAULT_CHECKPOINT, DEFAULT_CHECKPOINT) == {}
    assert main([str(DEFAULT_CHECKPOINT), str(DEFAULT_CHECKPOINT)]) == 0
    assert "identical" in capsys.readouterr().out
    nudged, name = _nudged_copy(tmp_path)
    diff = compare(DEFAULT_CHECKPOINT, nudged)
    assert list(diff) == [name]
    assert 0.0 < diff[name] < 1e-6
    assert main([str(DEFAULT_CHECKPOINT), str(nudged)]) == 1
    assert "1 differ" in capsys.readouterr().out


def test_differences_counts_missing_and_reshaped_entries_and_equal_nans():
    a = {"w": np.array([1.0, np.nan]), "only_a": np.zeros(2), "b": np.zeros((2, 2))}
    b = {"w": np.array([1.0, np.nan]), "b": np.zeros(4)}
    assert differences(a, b) == {"b": float("inf"), "only_a": float("inf")}
    assert differences(b, b) == {}


def test_bad_input_exits_2_with_one_line(tmp_path, capsys):
    assert main([str(tmp_path / "missing"), str(DEFAULT_CHECKPOINT)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no such directory" in err[0]
    (tmp_path / "empty").mkdir()
    assert main([str(tmp_path / "empty"), str(DEFAULT_CHECKPOINT)]) == 2
    assert "model.zip" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([])
