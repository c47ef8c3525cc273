"""vesicle_common.checkpoint: nested state round-trips bit for bit; writes are atomic."""
import os

import numpy as np
import pytest

from vesicle_common import checkpoint as C


def test_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    state = {"t": 0.1 + 0.2, "h": np.nextafter(1.0, 2.0), "n": 7, "ok": True, "none": None,
             "nan": float("nan"), "inf": -np.inf, "msg": "reached t_bound", "np": np.float64(1 / 3),
             "y": rng.standard_normal(17), "J": rng.standard_normal((5, 5)),
             "Z": (rng.standard_normal((3, 4)), 0.25), "lists": [1.5, [2, "x"], ()],
             "nested": {"a": np.arange(3), "empty": np.zeros((0, 2))}}
    C.write(tmp_path / "c.npz", state)
    back = C.read(tmp_path / "c.npz")
    assert back["t"] == state["t"] and back["h"] == state["h"] and back["np"] == 1 / 3
    assert np.isnan(back["nan"]) and back["inf"] == -np.inf
    assert back["n"] == 7 and back["ok"] is True and back["none"] is None
    assert back["msg"] == "reached t_bound" and back["lists"] == [1.5, [2, "x"], ()]
    assert np.array_equal(back["y"], state["y"]) and np.array_equal(back["J"], state["J"])
    assert isinstance(back["Z"], tuple) and np.array_equal(back["Z"][0], state["Z"][0])
    assert back["nested"]["empty"].shape == (0, 2)
    # readable without pickle
    with np.load(tmp_path / "c.npz", allow_pickle=False) as d:
        assert "tree" in d.files


def test_failed_write_keeps_the_old_file_and_no_temporary(tmp_path):
    path = tmp_path / "c.npz"
    C.write(path, {"v": 1})

    def broken(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        C.atomic_write(path, broken)
    assert C.read(path) == {"v": 1}
    assert os.listdir(tmp_path) == ["c.npz"]


def test_bad_input():
    with pytest.raises(TypeError):
        C.write("/nonexistent/x.npz", {"f": lambda: 0})
    with pytest.raises(ValueError, match="not a readable checkpoint"):
        C.read(__file__)
