"""Random and human reference scores for the paper's 15 Atari games.

Source: the Atari-57 table of random-agent and professional-human-tester scores in DeepMind's DQN Zoo
(``dqn_zoo/atari_data.py``, "Utilities to compute human-normalized Atari scores"), the same reference
scores the Atari-57 human-normalised results of rliable (Agarwal et al., 2021) are computed with. Per that
file: each score is the undiscounted return averaged over at least 3 episodes, each episode starting after
1-30 random no-ops, capped at 108,000 frames (30 minutes). The random scores equal those of Mnih et al.
(2015, Nature); the human scores are the later Atari-57 "human" figures (not the Nature paper's).

Caveat: the GABRIL protocol differs (sticky actions 0.25, episodes capped at 5000 agent steps = 20,000
frames, no no-op starts), so human-normalised scores here are a convenient common scale, not a claim of
human-level play. The GABRIL demonstrations themselves are human play too (see the task's data).
"""

from __future__ import annotations

SOURCE = "Atari-57 random/human reference scores of DQN Zoo (dqn_zoo/atari_data.py), as used by rliable"

#: game -> (random, human)
REFERENCE_SCORES: dict[str, tuple[float, float]] = {
    "Alien": (227.8, 7127.7),
    "Assault": (222.4, 742.0),
    "Asterix": (210.0, 8503.3),
    "Breakout": (1.7, 30.5),
    "ChopperCommand": (811.0, 7387.8),
    "DemonAttack": (152.1, 1971.0),
    "Enduro": (0.0, 860.5),
    "Freeway": (0.0, 29.6),
    "Frostbite": (65.2, 4334.7),
    "MsPacman": (307.3, 6951.6),
    "Phoenix": (761.4, 7242.6),
    "Qbert": (163.9, 13455.0),
    "RoadRunner": (11.5, 7845.0),
    "Seaquest": (68.4, 42054.7),
    "UpNDown": (533.4, 11693.2),
}


def human_normalised(game: str, score: float) -> float:
    """``(score - random) / (human - random)``; NaN for a game without reference scores."""
    if game not in REFERENCE_SCORES:
        return float("nan")
    random, human = REFERENCE_SCORES[game]
    return (score - random) / (human - random)
