"""Reward terms against hand-computed values (the weighted sum and the inputs: test_reward_sum.py).

Every case starts from a neutral state of 2 robots (standing still at the target height, feet apart,
soles flat, joints at default) and changes only what the case is about; the expected numbers are
worked out by hand from the paper's formulas in the comments.
"""
from __future__ import annotations

import math

import pytest
import torch

from envs.rewards import REWARDS, RewardComputer, RewardInputs, RewardParamsCfg

N, A, B, K = 2, 6, 5, 4
DEFAULT_Q = [-0.1, 0.0, 0.0, 0.3, -0.2, 0.1]
# joints: 0, 1 hips; 2 waist; 3 knee (in no group); 4, 5 arms.  bodies: 0 and 3 are feet.


def neutral_state() -> RewardInputs:
    z = lambda *shape: torch.zeros(*shape)  # noqa: E731
    q0 = torch.tensor(DEFAULT_Q)
    return RewardInputs(
        base_lin_vel=z(N, 3), base_lin_vel_world=z(N, 3), base_ang_vel=z(N, 3),
        projected_gravity=torch.tensor([[0.0, 0.0, -1.0]] * N),
        base_height=torch.full((N,), 0.728), base_yaw=z(N),
        joint_pos=q0.repeat(N, 1), joint_vel=z(N, A), joint_acc=z(N, A), torques=z(N, A),
        actions=z(N, A), last_actions=z(N, A),
        default_joint_pos=q0, kp=torch.tensor([100.0, 100.0, 150.0, 200.0, 40.0, 40.0]),
        joint_pos_limits=torch.tensor([[-1.0, 1.0]] * 3 + [[0.0, 2.0]] + [[-1.0, 1.0]] * 2),
        joint_vel_limits=torch.tensor([10.0, 10.0, 5.0, 10.0, 10.0, 10.0]),
        torque_limits=torch.tensor([50.0, 50.0, 50.0, 100.0, 20.0, 20.0]),
        goal_dir=torch.tensor([[1.0, 0.0]] * N), delta_yaw=z(N), command_vel=torch.full((N,), 0.5),
        contact_forces=z(N, B, 3), foot_body_mask=torch.tensor([True, False, False, True, False]),
        feet_contact_forces=z(N, 2, 3), feet_air_time=z(N, 2), first_contact=torch.zeros(N, 2, dtype=torch.bool),
        feet_pos=torch.tensor([[[0.0, 0.1, 0.05], [0.0, -0.1, 0.05]]] * N),
        knee_pos=torch.tensor([[[0.0, 0.1, 0.45], [0.0, -0.1, 0.45]]] * N),
        feet_sole_z=torch.full((N, 2, K), 0.02),
        arm_joint_ids=torch.tensor([4, 5]), hip_joint_ids=torch.tensor([0, 1]), waist_joint_ids=torch.tensor([2]),
        base_height_target=0.728, min_feet_distance=0.18, terminated=torch.zeros(N, dtype=torch.bool),
        feet_sole_on_edge=torch.zeros(N, 2, K, dtype=torch.bool),
    )


def _set(**fields):
    """A case's change to the neutral state: fields replaced by the given values (tensors or lists)."""
    def apply(s: RewardInputs) -> None:
        for name, value in fields.items():
            old = getattr(s, name)
            setattr(s, name, torch.as_tensor(value, dtype=old.dtype) if isinstance(old, torch.Tensor) else value)
    return apply


def _joint_offsets(field: str, offsets: dict[tuple[int, int], float]):
    """Add offsets[(robot, joint)] to `field` (joint_pos by default around the default pose)."""
    def apply(s: RewardInputs) -> None:
        value = getattr(s, field).clone()
        for (i, j), d in offsets.items():
            value[i, j] += d
        setattr(s, field, value)
    return apply


def _params(**kw):
    def apply(s: RewardInputs) -> None:
        s.params = RewardParamsCfg(**kw)
    return apply


def _both(*changes):
    def apply(s: RewardInputs) -> None:
        for c in changes:
            c(s)
    return apply


c60, s60 = math.cos(math.radians(60)), math.sin(math.radians(60))

# name -> [(what the case shows, change to the neutral state, expected value per robot)]
CASES = {
    "tracking_goal_vel": [
        # robot 0: 0.6 m/s at 60 deg to the goal, v_c 0.5 -> 0.6 cos60 / 0.5 = 0.6
        # robot 1: goal along +y, moving 1.2 m/s along it, v_c 0.8 -> min(1.2, 0.8) / 0.8 = 1
        ("projection onto the goal, capped at v_c",
         _set(base_lin_vel_world=[[0.6 * c60, 0.6 * s60, 0.0], [0.0, 1.2, 0.0]], goal_dir=[[1.0, 0.0], [0.0, 1.0]],
              command_vel=[0.5, 0.8], base_lin_vel=[[5.0, 5.0, 0.0], [5.0, 5.0, 0.0]]),
         [0.6, 1.0]),
        # goal along +y but moving along +x: progress 0 although the speed is 1 m/s
        ("sideways motion earns nothing",
         _set(base_lin_vel_world=[[1.0, 0.0, 0.0], [-0.25, 0.0, 0.0]], goal_dir=[[0.0, 1.0], [1.0, 0.0]]),
         [0.0, -0.5]),  # robot 1: min(-0.25, 0.5) / 0.5
        # v_c = 0: min(p, 0) / floor 0.1 -> forward 0.3 m/s: 0; backward 0.2 m/s: -0.2 / 0.1 = -2
        ("defined and bounded at v_c = 0",
         _set(base_lin_vel_world=[[0.3, 0.0, 0.0], [-0.2, 0.0, 0.0]], command_vel=[0.0, 0.0]),
         [0.0, -2.0]),
    ],
    "termination": [
        ("1 on a failure step, 0 otherwise", _set(terminated=[True, False]), [1.0, 0.0]),
    ],
    "tracking_yaw": [
        ("exp(-|delta_yaw|)", _set(delta_yaw=[0.5, -1.0]), [0.6065306597, 0.3678794412]),
    ],
    "collision": [
        # robot 0: foot 0 at 100 N (excluded), body 1 0.3 N, body 2 |(0.05, 0, 0.05)| = 0.0707 N (below),
        # body 4 |(-2, 1, 0)| = 2.24 N -> 2.   robot 1: only foot 3 touches (50 N) -> 0
        ("non-foot bodies above 0.1 N",
         _set(contact_forces=[[[0, 0, 100.0], [0, 0, 0.3], [0.05, 0, 0.05], [0, 0, 0], [-2.0, 1.0, 0]],
                              [[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 50.0], [0, 0, 0]]]),
         [2.0, 0.0]),
        # same forces, threshold 0.5 N: only body 4 (2.24 N) -> 1
        ("threshold from params",
         _both(_set(contact_forces=[[[0, 0, 100.0], [0, 0, 0.3], [0.05, 0, 0.05], [0, 0, 0], [-2.0, 1.0, 0]],
                                    [[0, 0, 0], [0, 0.6, 0], [0, 0, 0], [0, 0, 50.0], [0, 0, 0]]]),
               _params(collision_force_threshold=0.5)),
         [1.0, 1.0]),
    ],
    "lin_vel_z": [
        ("v_z^2 in the base frame",
         _set(base_lin_vel=[[1.0, 0.0, 0.3], [0.0, 0.0, -2.0]], base_lin_vel_world=[[0, 0, 9.0], [0, 0, 9.0]]),
         [0.09, 4.0]),
    ],
    "ang_vel_xy": [
        ("wx^2 + wy^2", _set(base_ang_vel=[[1.0, 2.0, 5.0], [0.0, -0.5, 3.0]]), [5.0, 0.25]),
    ],
    "orientation": [
        ("gx^2 + gy^2", _set(projected_gravity=[[0.6, 0.0, -0.8], [0.1, 0.2, -math.sqrt(0.95)]]), [0.36, 0.05]),
    ],
    "dof_acc": [
        ("|qdd|^2", _set(joint_acc=[[10.0, 0, 0, -20.0, 0, 0], [1.0] * 6]), [500.0, 6.0]),
    ],
    "dof_vel": [
        ("|qd|^2", _set(joint_vel=[[1.0, 2.0, 0, 0, 0, -2.0], [0.0] * 6]), [9.0, 0.0]),
    ],
    "torques": [
        # kp = 100, 100, 150, 200, 40, 40: (10/100)^2 + (30/150)^2 + (4/40)^2 + (8/40)^2 = .01+.04+.01+.04
        # robot 1: (20/100)^2 + (40/200)^2 = 0.08
        ("|tau / kp|^2", _set(torques=[[10.0, 0, 30.0, 0, 4.0, -8.0], [0, 20.0, 0, -40.0, 0, 0]]), [0.1, 0.08]),
    ],
    "action_rate": [
        ("|a_t - a_t-1|^2",
         _set(actions=[[1.0, 0, 0, 0, 0, 0.5], [0.3] * 6], last_actions=[[0, 0, 0, 0, 0, -0.5], [0.3] * 6]),
         [2.0, 0.0]),
    ],
    "dof_pos_limits": [
        # robot 0: joint 0 at 1.2 (max 1) -> 0.2, joint 3 at -0.5 (min 0) -> 0.5; robot 1: joint 1 at -1.5 -> 0.5
        ("distance outside [min, max]", _joint_offsets("joint_pos", {(0, 0): 1.3, (0, 3): -0.8, (1, 1): -1.5}),
         [0.7, 0.5]),
    ],
    "dof_vel_limits": [
        # robot 0: |12| - 10 = 2, |-6| - 5 = 1; robot 1: 9 < 10 -> 0
        ("speed above the limit", _set(joint_vel=[[12.0, 0, -6.0, 0, 0, 0], [9.0, 0, 0, 0, 0, 0]]), [3.0, 0.0]),
    ],
    "torque_limits": [
        # robot 0: |-110| - 100 = 10, 25 - 20 = 5; robot 1: 49 < 50 -> 0
        ("torque above the limit", _set(torques=[[0, 0, 0, -110.0, 25.0, 0], [49.0, 0, 0, 0, 0, 0]]), [15.0, 0.0]),
    ],
    "base_height": [
        ("(h - 0.728)^2", _set(base_height=[0.628, 0.928]), [0.01, 0.04]),
    ],
    "feet_air_time": [
        # robot 0: left lands after 0.7 s -> 0.2 (right still in the air); robot 1: -0.3 + 0.4 = 0.1
        ("(t_air - 0.5) at first contact",
         _set(feet_air_time=[[0.7, 0.3], [0.2, 0.9]], first_contact=[[True, False], [True, True]]), [0.2, 0.1]),
        # robot 0 commanded 0.05 m/s (< 0.1): nothing; robot 1 as above
        ("zero while the command is ~0",
         _set(feet_air_time=[[0.7, 0.3], [0.2, 0.9]], first_contact=[[True, False], [True, True]],
              command_vel=[0.05, 0.5]), [0.0, 0.1]),
        # target 0.2 s: robot 0: 0.7 - 0.2 = 0.5; robot 1: 0.0 + 0.7 = 0.7
        ("target from params",
         _both(_set(feet_air_time=[[0.7, 0.3], [0.2, 0.9]], first_contact=[[True, False], [True, True]]),
               _params(air_time_target=0.2)), [0.5, 0.7]),
    ],
    "feet_stumble": [
        # robot 0: |(3,4)| = 5 > 3*1 yes; |(1,0)| = 1 > 3 no -> 1
        # robot 1: |(6,8)| = 10 > 9 yes; |(-7,0)| = 7 > 6 yes -> 2
        ("|f_xy| > 3 |f_z| per foot",
         _set(feet_contact_forces=[[[3.0, 4.0, 1.0], [1.0, 0.0, 1.0]], [[6.0, 8.0, 3.0], [-7.0, 0.0, 2.0]]]),
         [1.0, 2.0]),
    ],
    "feet_edge": [
        # robot 0: left foot on the ground (f_z 300 > 1) with one sole corner on an edge -> 1; right foot
        # on an edge but in the air (f_z 0.5) -> 0. robot 1: both feet down, both with corners on edges -> 2
        ("a foot on the ground with a sole point over an edge",
         _set(feet_contact_forces=[[[0.0, 0.0, 300.0], [0.0, 0.0, 0.5]], [[5.0, 0.0, 200.0], [0.0, 0.0, 90.0]]],
              feet_sole_on_edge=[[[False, True, False, False], [True, True, True, True]],
                                 [[True, False, False, False], [False, False, False, True]]]),
         [1.0, 2.0]),
        ("feet on the ground, clear of every edge",
         _set(feet_contact_forces=[[[0.0, 0.0, 300.0], [0.0, 0.0, 300.0]]] * 2), [0.0, 0.0]),
    ],
    "arm_joint_deviation": [
        # robot 0: 0.3^2 + 0.4^2 = 0.25 (the hip offset does not count); robot 1: knee only -> 0
        ("arms only", _joint_offsets("joint_pos", {(0, 4): 0.3, (0, 5): -0.4, (0, 0): 1.0, (1, 3): 2.0}),
         [0.25, 0.0]),
    ],
    "hip_joint_deviation": [
        # robot 0: 0.1^2 + 0.2^2 = 0.05 (arm offset ignored); robot 1: 0.5^2 = 0.25
        ("hips only", _joint_offsets("joint_pos", {(0, 0): 0.1, (0, 1): -0.2, (0, 4): 1.0, (1, 1): 0.5}),
         [0.05, 0.25]),
    ],
    "waist_joint_deviation": [
        ("waist only", _joint_offsets("joint_pos", {(0, 2): 0.5, (0, 0): 1.0, (1, 4): 1.0}), [0.25, 0.0]),
        ("no waist joints (G1)",
         _both(_joint_offsets("joint_pos", {(0, 2): 0.5}), _set(waist_joint_ids=torch.zeros(0, dtype=torch.int64))),
         [0.0, 0.0]),
    ],
    "feet_distance": [
        # robot 0: xy offset (0.06, 0.08) -> 0.1 m (the 0.3 m height difference is ignored): 0.1 - 0.18 = -0.08
        # robot 1: |(0.2, 0.3)| = 0.36 > 0.18 -> 0
        ("xy distance below d_min",
         _set(feet_pos=[[[1.0, 0.05, 0.0], [1.06, -0.03, 0.3]], [[0.0, 0.15, 0.0], [0.2, -0.15, 0.0]]]),
         [-0.08, 0.0]),
    ],
    "feet_lateral_distance": [
        # robot 0, yaw 0: feet 0.1 m apart sideways (0.3 m fore-aft): 0.1 - 0.18 = -0.08
        # robot 1, yaw 90 deg (lateral axis = world -x): world offset (-0.1, 1.0) -> lateral 0.1 -> -0.08
        ("along the base-yaw lateral axis",
         _set(feet_pos=[[[0.3, 0.05, 0.0], [0.0, -0.05, 0.0]], [[-0.05, 0.5, 0.0], [0.05, -0.5, 0.0]]],
              base_yaw=[0.0, math.pi / 2]),
         [-0.08, -0.08]),
        # yaw 90 deg, feet 0.3 m apart along world x = the lateral axis -> 0; robot 0 at yaw 0 as neutral
        ("far enough apart", _set(feet_pos=[[[0.0, 0.1, 0.0], [0.0, -0.1, 0.0]], [[-0.15, 0.0, 0.0], [0.15, 0.0, 0.0]]],
                                  base_yaw=[0.0, math.pi / 2]), [0.0, 0.0]),
    ],
    "knee_lateral_distance": [
        # d_min 0.25 (H1): robot 0: knees 0.3 apart -> 0; robot 1: 0.1 apart -> 0.1 - 0.25 = -0.15
        ("knees, H1 d_min",
         _set(knee_pos=[[[0.0, 0.2, 0.5], [0.0, -0.1, 0.5]], [[0.0, 0.0, 0.4], [0.1, -0.1, 0.45]]],
              min_feet_distance=0.25),
         [0.0, -0.15]),
    ],
    "feet_ground_parallel": [
        # robot 0: left z (0, 0, .02, .02): mean .01, var .0001; right flat -> 0.0001
        # robot 1: left (0, 0, 0, .04): mean .01, (3 * .0001 + .0009) / 4 = .0003; right (.1,.1,.12,.12): .0001
        ("variance of sole heights",
         _set(feet_sole_z=[[[0.0, 0.0, 0.02, 0.02], [0.05] * 4], [[0.0, 0.0, 0.0, 0.04], [0.1, 0.1, 0.12, 0.12]]]),
         [0.0001, 0.0004]),
    ],
}

# the neutral state: standing still at the target height, so only tracking_yaw (exp(0) = 1) is non-zero
NEUTRAL = {name: 0.0 for name in CASES} | {"tracking_yaw": 1.0}


def test_every_registered_term_has_a_hand_computed_case():
    assert set(CASES) == set(REWARDS), (
        f"terms without a case: {sorted(set(REWARDS) - set(CASES))}; cases for no term: {sorted(set(CASES) - set(REWARDS))}")


def test_registry_holds_the_paper_table():
    paper = {"tracking_goal_vel", "tracking_yaw", "collision", "lin_vel_z", "ang_vel_xy", "orientation", "dof_acc",
             "dof_vel", "torques", "action_rate", "dof_pos_limits", "dof_vel_limits", "torque_limits", "base_height",
             "feet_air_time", "feet_stumble", "arm_joint_deviation", "hip_joint_deviation", "waist_joint_deviation",
             "feet_distance", "feet_lateral_distance", "knee_lateral_distance", "feet_ground_parallel"}
    # our additions (cfg/robot/*.yaml says why): termination (legged_gym's) and feet_edge (Extreme
    # Parkour's, weight 0 on both robots, so the paper's reward is the default)
    assert set(REWARDS) == paper | {"termination", "feet_edge"}


def test_feet_edge_needs_the_edge_flags_and_is_a_task_term():
    s = neutral_state()
    s.feet_sole_on_edge = None
    with pytest.raises(ValueError, match="feet_edge reward needs RewardInputs.feet_sole_on_edge"):
        REWARDS["feet_edge"](s)
    s = neutral_state()
    s.feet_contact_forces = torch.tensor([[[0.0, 0.0, 300.0], [0.0, 0.0, 300.0]]] * N)
    s.feet_sole_on_edge = torch.ones(N, 2, K, dtype=torch.bool)
    computer = RewardComputer({"tracking_yaw": 2.0, "feet_edge": -2.0}, dt=0.02)
    computer.regularisation_scale = 0.1  # the regularisation curriculum's scale leaves task terms alone
    total, _ = computer.compute(s)
    torch.testing.assert_close(total, torch.full((N,), 2.0 * 0.02 - 2.0 * 0.02 * 2))
    s.feet_sole_on_edge = torch.ones(N, 2, K + 1, dtype=torch.bool)
    with pytest.raises(ValueError, match="feet_sole_on_edge: expected a"):
        s.validate()


def test_termination_needs_the_failure_flags_and_is_never_clipped():
    s = neutral_state()
    s.terminated = None
    with pytest.raises(ValueError, match="termination reward term needs RewardInputs.terminated"):
        REWARDS["termination"](s)
    s = neutral_state()
    s.terminated = torch.tensor([True, False])
    # a task term: counted in full even where the regularisation clip floors the rest (-200 x 0.02 = -4)
    total, _ = RewardComputer({"tracking_yaw": 2.0, "termination": -200.0, "orientation": -2.0}, dt=0.02).compute(s)
    torch.testing.assert_close(total, torch.tensor([2.0 * 0.02 - 4.0, 2.0 * 0.02]))


@pytest.mark.parametrize("name", sorted(NEUTRAL))
def test_neutral_state(name):
    value = REWARDS[name](neutral_state())
    assert value.shape == (N,) and value.dtype == torch.float32
    torch.testing.assert_close(value, torch.full((N,), NEUTRAL[name]))


@pytest.mark.parametrize("name,label,change,expected",
                         [(name, *case) for name, cases in CASES.items() for case in cases],
                         ids=[f"{name}:{case[0]}" for name, cases in CASES.items() for case in cases])
def test_term_matches_hand_computation(name, label, change, expected):
    s = neutral_state()
    change(s)
    s.validate()
    value = REWARDS[name](s)
    assert value.shape == (N,) and value.dtype == torch.float32, label
    torch.testing.assert_close(value, torch.tensor(expected), rtol=1e-4, atol=1e-6)
