"""Flying a policy and judging the flight: the one rollout loop (:mod:`quad_mj.eval.rollouts`),
the evaluation suites and criteria (:mod:`quad_mj.eval.evaluation`), the paper's Table II
metrics (:mod:`quad_mj.eval.metrics`) and the baseline controller (:mod:`quad_mj.eval.control`).

Policies here are plain callables from observations to actions: nothing imports a learner.
"""
