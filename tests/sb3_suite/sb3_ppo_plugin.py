"""
A pytest plugin that runs Stable-Baselines3's own test suite with ``MultiCriticPPO(critic="single")`` in place of
``PPO`` (``tests/test_sb3_suite.py`` runs it on the tests of SB3's source distribution for the installed version).
Loaded with ``-p sb3_ppo_plugin`` before SB3's test modules are imported, it replaces ``stable_baselines3.PPO``.
"""

import stable_baselines3
import stable_baselines3.ppo

from sb3_multicritic import MultiCriticPPO


class PPO(MultiCriticPPO):
    """``MultiCriticPPO`` with ``critic="single"`` by default: the drop-in replacement SB3's tests check."""

    def __init__(self, *args, critic: str = "single", **kwargs):
        super().__init__(*args, critic=critic, **kwargs)


stable_baselines3.PPO = PPO
stable_baselines3.ppo.PPO = PPO


def pytest_report_header(config) -> str:
    """A line in the report's header that shows the substitution happened."""
    return (
        f"sb3_ppo_plugin: stable_baselines3.PPO is {stable_baselines3.PPO.__module__}.PPO, a MultiCriticPPO(critic='single')"
    )
