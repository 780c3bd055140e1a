"""The experiment pipeline: PPO training and run folders (`train`), the learning curve,
metrics (`evaluate`), the comparison tables and plots (`compare`), held-out rig sets
(`rigsets`), pressure replay (`replay`) and the `mckibben` command (`cli`)."""
