"""The studies: the paper's tables, the decisive study, learning curves, the investigation, the RL study, and where their jobs run."""
