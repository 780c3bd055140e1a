"""The environments over the Rust core: the single `gymnasium.Env` (`single`), the native
`gymnasium.vector.VectorEnv` (`vector`), the stable-baselines3 `VecEnv` (`sb3`), RLlib's
creator (`rllib`), their spaces and rendering. Every one builds its `EnvConfig` through
`single.make_config`."""
