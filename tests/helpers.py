"""Small helpers several test files share (tests/ is on pytest's pythonpath)."""

import csv

import numpy as np


def seeded_episode(env, seed, actions):
    """Reset ``env`` with ``seed``, then step ``actions``: (observations including the reset's,
    rewards, infos including the reset's), the arrays as numpy arrays."""
    observation, info = env.reset(seed=seed)
    observations, rewards, infos = [observation], [], [info]
    for action in actions:
        observation, reward, _, _, info = env.step(action)
        observations.append(observation)
        rewards.append(reward)
        infos.append(info)
    return np.array(observations), np.array(rewards), infos


def read_csv(path):
    """The rows of a CSV file with a header, as dicts of strings."""
    with open(path, newline="") as file:
        return list(csv.DictReader(file))
