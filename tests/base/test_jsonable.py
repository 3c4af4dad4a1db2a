"""base.jsonable: what metrics.json / trial.json writers may hand to json.dumps."""

import json
from pathlib import Path

import numpy as np
import pytest

from gazeassist.base.jsonable import json_default


def test_numpy_values_tuples_and_paths_become_json():
    doc = {"a": np.float32(0.5), "n": np.int64(3), "ok": np.bool_(True), "arr": np.arange(3),
           "pair": (1.5, 2.5), "path": Path("out") / "x.csv"}
    back = json.loads(json.dumps(doc, default=json_default))
    assert back == {"a": 0.5, "n": 3, "ok": True, "arr": [0, 1, 2], "pair": [1.5, 2.5], "path": str(Path("out") / "x.csv")}


def test_other_objects_are_still_an_error():
    with pytest.raises(TypeError, match="set"):
        json.dumps({"s": {1, 2}}, default=json_default)
