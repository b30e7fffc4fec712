"""Physics and domain-randomisation configuration (`SimCfg`, `DomainRandCfg`), with commented defaults.

Loaded strictly from YAML with robots.configclass (an unknown key is an error). The solver defaults
were chosen for speed with stable standing of the 23-29 DoF humanoids at dt 0.005 (see the benchmark
figures in bench/env_throughput.py and the report of issue 3).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

# MuJoCo enum names accepted in configuration -> MjSpec/MjOption attribute values (see envs/scene.py)
INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")
SOLVERS = ("PGS", "CG", "Newton")
CONES = ("pyramidal", "elliptic")


def _check_range(name: str, lo_hi, lower: float | None = None) -> None:
    if len(lo_hi) != 2 or not lo_hi[0] <= lo_hi[1]:
        raise ValueError(f"{name} must be [low, high] with low <= high, got {list(lo_hi)}")
    if lower is not None and lo_hi[0] < lower:
        raise ValueError(f"{name} must be >= {lower}, got {list(lo_hi)}")


@dataclass
class DynamicObstacleCfg:
    """The one mocap box per model that the env can drop in front of a robot mid-episode."""

    size: tuple[float, float, float] = (0.3, 0.8, 1.6)  # full extent x, y, z (m): a wall 0.3 thick, 0.8 wide, 1.6 tall
    park_pos: tuple[float, float, float] = (0.0, 0.0, -20.0)  # where it waits when unused: far below any terrain

    def __post_init__(self):
        if len(self.size) != 3 or min(self.size) <= 0:
            raise ValueError(f"obstacle size must be 3 positive lengths, got {list(self.size)}")
        if len(self.park_pos) != 3:
            raise ValueError(f"obstacle park_pos must be 3 numbers, got {list(self.park_pos)}")


@dataclass
class SimCfg:
    """Physics options for the whole batch."""

    dt: float = 0.005  # physics timestep (s)
    decimation: int = 4  # physics substeps per policy step (policy at 1 / (dt * decimation) = 50 Hz)
    # threads of the batch (use the machine's physical cores). Unlike torch's OpenMP update threads they
    # did not collapse on busy cores: 1 -> 2 threads scaled the env step x0.79 and x1.27 on 2 cores shared with two training runs
    # (bench/env_throughput.py --robot g1 --num-envs 256 --threads 2), x1.79 on idle ones; so no auto here.
    num_threads: int = 2
    backend: str = "mujoco_batch"  # envs.backend.BACKENDS key: mujoco_batch (CPU) or mjwarp (MuJoCo Warp, the env's device; needs .[gpu])
    integrator: Literal["Euler", "RK4", "implicit", "implicitfast"] = "implicitfast"  # stable with PD damping, cheap
    solver: Literal["PGS", "CG", "Newton"] = "Newton"  # few iterations to converge for contact-rich legs
    cone: Literal["pyramidal", "elliptic"] = "pyramidal"  # cheaper than elliptic, adequate for walking
    iterations: int = 10  # solver iterations (MuJoCo default 100; Newton converges in a few)
    ls_iterations: int = 10  # line-search iterations per solver iteration (MuJoCo default 50)
    tolerance: float = 1e-8  # solver early-exit tolerance (MuJoCo default)
    max_contacts: int = 128  # contact budget per simulation (nconmax): humanoid feet on boxes + a hand on a wall
    max_constraints: int = 512  # constraint rows per simulation (njmax): pyramidal contacts use 2 * condim - 2 rows each
    obstacle: DynamicObstacleCfg = field(default_factory=DynamicObstacleCfg)  # the late obstacle (mocap box)

    def __post_init__(self):
        if not self.dt > 0:
            raise ValueError(f"dt must be > 0, got {self.dt}")
        for name in ("decimation", "num_threads", "iterations", "ls_iterations", "max_contacts", "max_constraints"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")

    @property
    def policy_dt(self) -> float:
        return self.dt * self.decimation


@dataclass
class DomainRandCfg:
    """Per-simulation randomisation (legged_gym / Extreme Parkour style), seeded by the env's seed.

    Friction, added base mass and base CoM shift are drawn once at construction (legged_gym draws
    rigid-shape and body properties when it creates the envs); motor strength is redrawn at every reset
    of a robot when `motor_strength_on_reset`; pushes act on all robots every `push_interval_s`.
    """

    randomize_friction: bool = True
    friction_range: tuple[float, float] = (0.6, 2.0)  # sliding friction of every geom in the sim (Extreme Parkour)
    randomize_base_mass: bool = True
    added_mass_range: tuple[float, float] = (-1.0, 3.0)  # kg added to the base body (pelvis)
    randomize_base_com: bool = True
    base_com_shift_range: tuple[float, float] = (-0.05, 0.05)  # m, per axis, base body CoM (a humanoid tolerates less than a quadruped's 0.2)
    randomize_motor_strength: bool = True
    motor_strength_range: tuple[float, float] = (0.8, 1.2)  # scale of kp and kv, one draw per actuator
    motor_strength_on_reset: bool = True  # redraw the motor strength of a robot when it resets
    push_robots: bool = True
    push_interval_s: float = 8.0  # seconds between pushes (all robots at once, as legged_gym)
    max_push_vel_xy: float = 0.5  # m/s, uniform in [-max, max] added to base x and y velocity

    def __post_init__(self):
        _check_range("friction_range", self.friction_range, lower=0.0)
        _check_range("added_mass_range", self.added_mass_range)
        _check_range("base_com_shift_range", self.base_com_shift_range)
        _check_range("motor_strength_range", self.motor_strength_range, lower=0.0)
        if not self.push_interval_s > 0:
            raise ValueError(f"push_interval_s must be > 0, got {self.push_interval_s}")
        if self.max_push_vel_xy < 0:
            raise ValueError(f"max_push_vel_xy must be >= 0, got {self.max_push_vel_xy}")
