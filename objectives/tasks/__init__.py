"""The Optuna objectives (morphology, DeepMimic) with their presets, configurations, checkpoints."""
