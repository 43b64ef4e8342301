"""What acts, numpy only (a UAV process never imports torch): the baselines (random, hover,
greedy, random_options), the route planner and its route search, the options a choice actor and
the planner act through, the deployed actors (mlp, choice), policy files, weight broadcasts and
their checks, and the evaluator that rolls any of them out
(:func:`uav_wet.act.evaluate.evaluate`)."""
