"""What learns (torch): the settings of a run, the training run and its collectors
(``train`` over VecEnv, the ROS 2 experience stream), the learner, replay buffers, MAGRL and its
ablations, the networks, the choice actor's learner, imitation (DAgger, demonstrations), and the
policy files of trained networks."""
