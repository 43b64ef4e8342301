"""Learning: networks, replay buffer, MAGRL updates, and the baselines."""
