"""The DeepMimic task: a humanoid imitating a motion clip, with an episode-length curriculum."""
