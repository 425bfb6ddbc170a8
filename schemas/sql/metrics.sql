-- Retrieval metrics per evaluation run, from the per-query ranks (the eval_ranks view):
--   SR        share of queries whose true instance ranks first (ties are not successes)
--   MRR       mean of 1 / rank
--   MR        1 / MRR (the paper's definition; not the mean rank)
--   mean_rank arithmetic mean of the rank, reported beside MR so the two are not confused
-- Sums use fsum (compensated) so the numbers do not depend on summation order.
SELECT
    run_id,
    count(*)::INTEGER AS n_queries,
    (count(*) FILTER (WHERE rank = 1))::DOUBLE / count(*) AS sr,
    fsum(1.0::DOUBLE / rank) / count(*) AS mrr,
    count(*) / fsum(1.0::DOUBLE / rank) AS mr,
    sum(rank)::DOUBLE / count(*) AS mean_rank,
    (count(*) FILTER (WHERE n_ties > 0))::INTEGER AS n_tied_queries
FROM eval_ranks
GROUP BY run_id
ORDER BY run_id
