"""sim.provenance: the one git / sha256 helper, used by the manifests and the checkpoints."""

import hashlib

import bench.manifest
import policies.residual
import policies.train
from sim import provenance


def test_one_helper_everywhere():
    assert bench.manifest.git_info is provenance.git_info
    assert bench.manifest.file_sha256 is provenance.file_sha256
    assert policies.train.git_info is provenance.git_info
    assert policies.residual.file_sha256 is provenance.file_sha256


def test_file_digest_is_plain_sha256_and_directories_hash_names(tmp_path):
    f = tmp_path / "a.bin"
    f.write_bytes(b"abc")
    assert provenance.file_sha256(f) == hashlib.sha256(b"abc").hexdigest()
    d1 = provenance.file_sha256(tmp_path)
    f.rename(tmp_path / "b.bin")
    assert provenance.file_sha256(tmp_path) != d1


def test_git_info_outside_a_checkout(tmp_path):
    info = provenance.git_info(tmp_path)
    assert info["commit"] is None and info["dirty"] is None
