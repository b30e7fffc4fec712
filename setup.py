"""VB-Com: vision-blind composite humanoid locomotion, reimplemented on MuJoCo and rsl-rl."""
from setuptools import find_packages, setup

setup(
    name="vbcom",
    version="0.1.0",
    description="VB-Com: vision-blind composite humanoid locomotion (MuJoCo + rsl-rl)",
    packages=find_packages(include=["vbcom", "vbcom.*", "envs", "envs.*", "robots", "robots.*"]),
    python_requires=">=3.10",
    # torch's range is open for GPU users; CPU machines pin it first via requirements-cpu.txt.
    install_requires=[
        "torch>=2.4",
        "rsl-rl-lib>=5.0,<6",
        # below 4.2: MuJoCo Warp 4.0 (the gpu extra) reads MjModel fields that MuJoCo 4.2 no longer has
        # (put_model fails on `nefm0dof`); the shipped policies were trained and evaluated on MuJoCo 4.1
        "mujoco>=4.0,<4.2",
        "gymnasium>=1.0",
        "numpy>=1.26",
        "pyyaml>=6",
        "tensorboard>=2.14",
        "matplotlib>=3.8",
        "tqdm>=4.66",
        "imageio>=2.34",
    ],
    extras_require={
        "test": ["pytest>=8"],
        "video": ["imageio-ffmpeg>=0.5"],
        # sim.backend: mjwarp (MuJoCo Warp: GPU, or Warp's CPU device for correctness); Python >= 3.11
        "gpu": ["mujoco-warp>=4.0,<4.1; python_version >= '3.11'", "warp-lang>=1.15; python_version >= '3.11'"],
    },
)
