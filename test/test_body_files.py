"""Model-file loading: folders, genders, and the messages for bad files."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from muc_ros.body import ModelFileError, load_body_model
from muc_ros.body.embedded import embedded_model_path


def _write_variant(tmp_path, name="SMPLX_NEUTRAL.npz", drop=None, replace=None) -> str:
    data = dict(np.load(embedded_model_path()))
    if drop:
        data.pop(drop)
    data.update(replace or {})
    path = tmp_path / name
    np.savez(path, **data)
    return str(path)


def test_missing_file_names_path_and_expected_names(tmp_path):
    missing = tmp_path / "nowhere" / "SMPLX_NEUTRAL.npz"
    with pytest.raises(ModelFileError) as err:
        load_body_model(str(missing))
    msg = str(err.value)
    assert str(missing) in msg and "SMPLX_NEUTRAL.npz" in msg and "SMPLX_FEMALE.npz" in msg


def test_folder_without_the_gender_file(tmp_path):
    with pytest.raises(ModelFileError) as err:
        load_body_model(str(tmp_path), gender="female")
    assert str(tmp_path) in str(err.value) and "SMPLX_FEMALE.npz" in str(err.value)


def test_folder_and_smplx_subfolder_resolve(tmp_path):
    (tmp_path / "smplx").mkdir()
    shutil.copy(embedded_model_path(), tmp_path / "smplx" / "SMPLX_MALE.npz")
    model = load_body_model(str(tmp_path), gender="male")
    assert model.path == os.path.join(str(tmp_path), "smplx", "SMPLX_MALE.npz")
    assert not model.is_embedded and load_body_model().is_embedded


def test_unknown_gender():
    with pytest.raises(ValueError, match="gender: got 'other', expected one of neutral, male, female"):
        load_body_model(".", gender="other")


def test_missing_key_names_key_and_expected_shape(tmp_path):
    path = _write_variant(tmp_path, drop="J_regressor")
    with pytest.raises(ModelFileError) as err:
        load_body_model(path)
    assert f"{path}: missing key 'J_regressor', expected an array of shape (55, 10475)" == str(err.value)


def test_wrong_shape_names_key_got_and_expected(tmp_path):
    path = _write_variant(tmp_path, replace={"weights": np.zeros((10475, 54))})
    with pytest.raises(ModelFileError) as err:
        load_body_model(path)
    assert str(err.value) == f"{path}: key 'weights' has shape (10475, 54), expected (10475, 55)"


def test_out_of_range_faces(tmp_path):
    f = np.load(embedded_model_path())["f"].copy()
    f[0, 0] = 10475
    path = _write_variant(tmp_path, replace={"f": f})
    with pytest.raises(ModelFileError, match="key 'f' indexes vertex 10475, expected indices in"):
        load_body_model(path)


def test_pkl_and_corrupt_files(tmp_path):
    pkl = tmp_path / "SMPLX_NEUTRAL.pkl"
    pkl.write_bytes(b"\x80\x04junk")
    with pytest.raises(ModelFileError, match="chumpy"):
        load_body_model(str(pkl))
    bad = tmp_path / "SMPLX_NEUTRAL.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ModelFileError, match="not a readable .npz file"):
        load_body_model(str(bad))
