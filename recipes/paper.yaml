description: >-
  MAGRL as the paper describes it (Sec. IV-V, Table II): the defaults of every setting (the
  paper's Actor_L, an MLP, 4 x 256 local networks, gamma 0.985, epsilon 0.8, tau 0.999,
  learning rates 2e-4 (actor 3e-4), replay 2^17, batch 128, the paper's reward unshaped), with
  the actor reading the local state s_u alone, as printed. The one setting that is not the paper's is the SAC target entropy, -dim(A) = -3
  (docs/model.md: the printed |s_u| makes alpha diverge). What the paper leaves open (episodes,
  environments, warm-up, update ratio) is this project's choice.
obs_mode: paper
