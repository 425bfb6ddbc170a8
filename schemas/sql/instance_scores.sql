-- Instance scores: per query, each map instance scores the best similarity over its crops.
--
-- Reads  similarities(query_idx INTEGER, instance_id INTEGER, sim FLOAT), one row per
--        (query, crop): cosine similarity of the query photo with the crop (or, for the SIFT
--        baseline, the number of matched keypoints).
-- Writes (query_idx, instance_id, score).
--
-- By hand against the catalog, `similarities` can be built from the embeddings view, e.g.
--   SELECT q.item_id AS query_id, c.instance_id,
--          array_cosine_similarity(q.vector::FLOAT[1280], e.vector::FLOAT[1280]) AS sim ...
-- (30-50x slower than a matrix product; fine for spot checks).
SELECT
    query_idx,
    instance_id,
    max(sim) AS score
FROM similarities
GROUP BY query_idx, instance_id
