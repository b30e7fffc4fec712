"""Perception deficiency on the actor's heightmap: training noise, evaluation noises, delay (issue 5)."""
from envs.perception.config import MODES, PerceptionCfg, check_noise
from envs.perception.delay import HeightmapDelay
from envs.perception.noises import NOISES
from envs.perception.perception import Perception

__all__ = ["MODES", "NOISES", "HeightmapDelay", "Perception", "PerceptionCfg", "check_noise"]
