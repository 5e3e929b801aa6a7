"""Environments of the course: the Safety-Gym-style Goal task on MuJoCo (thesis 3.1) and a
numpy point-mass CMDP for the first planning lessons."""
