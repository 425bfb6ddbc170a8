"""The batched SIFT matcher gives exactly the per-pair BFMatcher counts."""

from __future__ import annotations

import numpy as np
from PIL import Image

from tasks.evaluate import numpy_reference, rank_queries
from tasks.evaluate.sift import pair_match_count, sift_descriptors, sift_scores
from tasks.import_crops import degrade_like_robot
from tests.conftest import require_data


def test_batched_counts_equal_bfmatcher() -> None:
    eth80 = require_data("eth80")
    rng = np.random.default_rng(0)
    views = {name: sorted((eth80 / name).glob("*.jpg")) for name in ("cup1", "car2", "dog3")}
    load = lambda p: np.asarray(Image.open(p).convert("RGB"))  # noqa: E731
    queries = [load(v[i]) for v in views.values() for i in (0, 20)]
    crops = [degrade_like_robot(load(v[i]), rng) for v in views.values() for i in range(5, 11)]
    crops.append(np.zeros((40, 40, 3), np.uint8))  # no keypoints at all
    scores = sift_scores(queries, crops, max_keypoints=150)
    q_desc = [sift_descriptors(q, 150, 480) for q in queries]
    c_desc = [sift_descriptors(c) for c in crops]
    naive = np.array([[pair_match_count(q, c) for c in c_desc] for q in q_desc], np.float32)
    np.testing.assert_array_equal(scores, naive)
    assert scores.sum() > 0 and scores[:, -1].sum() == 0

    crop_instance = np.repeat(np.arange(4, dtype=np.int32), [6, 6, 6, 1])
    true = np.repeat(np.arange(3, dtype=np.int32), 2)
    ranks = rank_queries(scores, crop_instance, true, [str(i) for i in range(6)])
    assert ranks.num_rows == 6
    assert numpy_reference(scores, crop_instance, true)["n_queries"] == 6
