"""The morphology task: a walker whose limb scales are optimised, with an assistance curriculum."""
