-- Rank of the true instance per query, with the method's tie rule:
--   rank = 1 + number of OTHER instances whose score >= the true instance's score,
-- so a tie is never a success; n_ties counts the other instances scoring exactly the same.
-- best_instance is the top-scoring instance (the lowest id among equal scores).
--
-- Reads  instance_scores(query_idx, instance_id, score)   -- instance_scores.sql
--        queries(query_idx INTEGER, query_id VARCHAR, true_instance INTEGER)
-- Writes one row per query, in query_idx order.
WITH truth AS (
    SELECT q.query_idx, q.query_id, q.true_instance, s.score AS score_true
    FROM queries AS q
    JOIN instance_scores AS s
        ON s.query_idx = q.query_idx AND s.instance_id = q.true_instance
)
SELECT
    t.query_id,
    t.true_instance,
    arg_max(s.instance_id, (s.score, -s.instance_id)) AS best_instance,
    t.score_true::DOUBLE AS score_true,
    (1 + count(*) FILTER (WHERE s.instance_id <> t.true_instance AND s.score >= t.score_true))
        ::INTEGER AS rank,
    (count(*) FILTER (WHERE s.instance_id <> t.true_instance AND s.score = t.score_true))
        ::INTEGER AS n_ties
FROM truth AS t
JOIN instance_scores AS s ON s.query_idx = t.query_idx
GROUP BY t.query_idx, t.query_id, t.true_instance, t.score_true
ORDER BY t.query_idx
