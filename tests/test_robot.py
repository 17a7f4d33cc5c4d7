"""PUMA 560 model: published forward kinematics, IK branches, singularity, manipulability,
workspace errors, and the Robotics Toolbox for Python as an oracle."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from workbench.errors import InputError
from workbench.robot import BRANCHES, PUMA560_D1, PUMA560_QD_MAX, Robot, camera_on_approach_axis, puma560

QZ = np.zeros(6)
QR = np.array([0, math.pi / 2, -math.pi / 2, 0, 0, 0])


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def random_q(robot: Robot, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.qlim[:, 0], robot.qlim[:, 1], (n, 6))


def test_fk_matches_the_published_check_with_d1_zero():
    # RTB MATLAB wiki: p560.fkine(qz) = [1 0 0 0.4521; 0 1 0 -0.15005; 0 0 1 0.4318]
    T = puma560(d1=0.0).fk(QZ)
    assert np.allclose(T, [[1, 0, 0, 0.4521], [0, 1, 0, -0.15005], [0, 0, 1, 0.4318], [0, 0, 0, 1]],
                       atol=1e-12)
    # qr: arm straight up, wrist centre at a3 forward, a2 + d4 up
    assert np.allclose(puma560(d1=0.0).fk(QR)[:3, 3], [0.0203, -0.15005, 0.8636], atol=1e-12)


def test_d1_is_a_base_offset():
    q = random_q(puma560(), 20)
    T0, T1 = puma560(d1=0.0).fk_batch(q), puma560().fk_batch(q)
    assert np.allclose(T1[:, :3, :3], T0[:, :3, :3], atol=1e-15)
    assert np.allclose(T1[:, 2, 3] - T0[:, 2, 3], PUMA560_D1, atol=1e-12)
    assert PUMA560_D1 == pytest.approx(0.67183)


def test_fk_matches_the_realdata_table(realdata):
    data = json.loads((realdata / "robot_puma560" / "puma560_corke_rtb.json").read_text())
    robot = puma560(d1=data["dh"][0]["d"])
    for name, q in data["named_configurations_rad"].items():
        want = np.array(data["fk_computed_here_not_from_source"]["d1_0"][name])
        assert np.allclose(robot.fk(q)[:3], want, atol=1e-4), name
    assert np.allclose(np.radians([j["qlim_deg"] for j in data["dh"]]), puma560().qlim)


def test_pinocchio_and_numpy_fk_agree():
    robot = puma560()
    q = random_q(robot, 50, seed=1)
    T = robot.fk_batch(q)
    for i in range(len(q)):
        assert np.abs(robot.fk(q[i]) - T[i]).max() < 1e-14


def test_ik_recovers_the_configuration_and_every_branch_reaches_the_pose():
    robot = puma560()
    q = random_q(robot, 1000, seed=2)
    T = robot.fk_batch(q)
    sol = robot.ik(T)
    assert sol.solved.all()  # generic poses: all 8 branches exist
    assert not sol.singular.any()
    T_fk = robot.fk_batch(sol.q)
    assert np.abs(T_fk[..., :3, 3] - T[:, None, :3, 3]).max() < 1e-9
    assert np.abs(T_fk[..., :3, :3] - T[:, None, :3, :3]).max() < 1e-9
    diff = np.abs(wrap(sol.q - q[:, None])).max(axis=-1)
    found = diff.min(axis=1) < 1e-8
    assert found.all()
    # the original is within limits, so its branch is too, with the very angles
    assert sol.within[np.arange(1000), diff.argmin(axis=1)].all()
    assert robot.within_limits(sol.q[sol.within]).all()
    # the eight branches are distinct joint vectors
    for i in range(0, 1000, 97):
        d = np.abs(wrap(sol.q[i][:, None] - sol.q[i][None])).max(axis=-1)
        assert (d[~np.eye(8, dtype=bool)] > 1e-6).all()


def test_wrist_flip_relation():
    robot = puma560()
    sol = robot.ik(robot.fk(np.radians([10, 60, -120, 30, -40, 50])))
    for b in range(4):  # flip: q4 + 180, q5 negated, q6 + 180, same arm
        n, f = sol.q[0, b], sol.q[0, b + 4]
        assert np.allclose(f[:3], n[:3])
        assert np.allclose(np.abs(wrap(f[[3, 5]] - n[[3, 5]])), np.pi, atol=1e-9)
        assert f[4] == pytest.approx(-n[4], abs=1e-12)


def test_wrist_singularity_puts_the_rotation_into_q6():
    robot = puma560()
    q = np.radians([20, 70, -150, 35, 0, 40])
    T = robot.fk(q)
    sol = robot.ik(T, q_ref=np.radians([0, 0, 0, 12, 0, 0]))
    b = int(np.argmin(np.abs(wrap(sol.q[0, :4, :3] - q[:3])).max(axis=1)))
    assert BRANCHES[b] == "run"
    assert sol.singular[0, b] and not sol.solved[0, b + 4]  # the flip would repeat it
    # the other arm and elbow branches point the forearm elsewhere: not singular
    others = [c for c in range(8) if c not in (b, b + 4)]
    assert sol.solved[0, others].all() and not sol.singular[0, others].any()
    got = sol.q[0, b]
    assert got[3] == pytest.approx(math.radians(12))
    assert got[4] == 0.0
    assert wrap(got[3] + got[5] - q[3] - q[5]) == pytest.approx(0.0, abs=1e-9)
    assert np.abs(robot.fk(got) - T).max() < 1e-9
    assert robot.manipulability(got) == pytest.approx(0.0, abs=1e-12)
    # default reference: q4 = 0
    assert robot.ik(T).q[0, b, 3] == 0.0


def test_manipulability_matches_the_closed_form():
    # |det J| = a2 |u| |a3 s3 + d4 c3| |s5|, u = a2 c2 + a3 c23 - d4 s23 (derived by hand)
    robot = puma560()
    q = random_q(robot, 200, seed=3)
    a2, a3, d4 = 0.4318, 0.0203, 0.4318
    q2, q3, q5 = q[:, 1], q[:, 2], q[:, 4]
    u = a2 * np.cos(q2) + a3 * np.cos(q2 + q3) - d4 * np.sin(q2 + q3)
    want = np.abs(a2 * u * (a3 * np.sin(q3) + d4 * np.cos(q3)) * np.sin(q5))
    assert np.allclose(robot.manipulability(q), want, rtol=1e-10, atol=1e-14)
    assert np.isnan(robot.manipulability(np.full(6, np.nan)))


def test_branch_labels_are_geometric():
    robot = puma560(d1=0.0)
    q = np.radians([30, 40, -100, 20, -50, 10])
    sol = robot.ik(robot.fk(q))
    for b, label in enumerate(BRANCHES):
        qb = sol.q[0, b]
        q2, q3 = qb[1], qb[2]
        u = 0.4318 * np.cos(q2) + 0.0203 * np.cos(q2 + q3) - 0.4318 * np.sin(q2 + q3)
        assert (u < 0) == (label[0] == "l")  # left arm: wrist behind the waist axis in the arm plane
        assert (qb[4] > 0) == (label[2] == "f")


def test_out_of_workspace_errors_name_the_field():
    robot = puma560()
    far = np.eye(4)
    far[:3, 3] = [2.0, 0.0, 0.7]
    with pytest.raises(InputError, match=r"viewpoint 7: pose outside the workspace .*reaches"):
        robot.solve(far, field="viewpoint 7")
    axis = np.eye(4)
    axis[:3, 3] = [0.05, 0.0, 1.2]
    with pytest.raises(InputError, match="T_base_hand: pose outside the workspace .*shoulder offset"):
        robot.solve(axis)
    assert robot.ik(far).reason[0] == "beyond reach"
    narrow = np.radians(np.array([(-160, 160), (-45, 225), (-225, 45), (-110, 170), (-10, 10), (-266, 266)]))
    tight = puma560(qlim=narrow)
    with pytest.raises(InputError, match="pose: every IK branch violates a joint limit .*J5"):
        tight.solve(tight.fk(np.radians([0, 45, -135, 0, -60, 0])), field="pose")
    with pytest.raises(ValueError, match="T_base_hand"):
        robot.ik(np.ones((4, 4)))
    with pytest.raises(ValueError, match=r"T_base_hand\[1\] is not a rigid"):
        robot.ik(np.stack([np.eye(4), np.diag([1.0, 1.0, -1.0, 1.0])]))


def test_robot_rejects_bad_models():
    lim = puma560().qlim.copy()
    lim[1] = lim[1, ::-1]
    with pytest.raises(ValueError, match="joint 2 limit min > max"):
        puma560(qlim=lim)
    with pytest.raises(ValueError, match="PUMA structure"):
        Robot([0, 0.1, 0, 0.4, 0, 0], [0, 0.4, 0.02, 0, 0, 0], [0] * 6, puma560().qlim, PUMA560_QD_MAX)
    with pytest.raises(ValueError, match="speed"):
        puma560(qd_max=np.zeros(6))


def test_move_time_is_set_by_the_slowest_joint():
    robot = puma560()
    # J2 at 150 / 107.815 = 1.3913 rad/s over 1 rad is slower than J1 at 2.396 rad/s over 1 rad
    assert robot.move_time(np.zeros(6), [1, 1, 0, 0, 0, 0]) == pytest.approx(107.815 / 150)
    assert robot.move_time(np.zeros(6), [1, 0, 0, 0, 0, 0], speed=0.5) == pytest.approx(2 * 62.6111 / 150)


# -- oracle: Robotics Toolbox for Python ---------------------------------------

def test_oracle_rtb_ikine_a_fk_and_manipulability():
    rtb = pytest.importorskip("roboticstoolbox")
    p560 = rtb.models.DH.Puma560()
    d1 = p560.links[0].d  # 26.45 in; the MATLAB model has 0: the same arm, offset base
    ours = puma560(d1=d1)
    shoulder = puma560(d1=0.0)
    q = random_q(ours, 1000, seed=4)
    T = ours.fk_batch(q)
    sol = ours.ik(T)
    total = 0
    for i in range(len(q)):
        assert np.abs(p560.fkine(q[i]).A - T[i]).max() < 1e-12
        # the base offset: MATLAB-style model = Tz(-d1) * Python-style model
        Ts = shoulder.fk(q[i])
        assert np.allclose(Ts[:3, 3] + [0, 0, d1], T[i, :3, 3], atol=1e-12)
        for b, label in enumerate(BRANCHES):
            s = p560.ikine_a(T[i], config=label)
            if not s.success:
                continue
            total += 1
            # every rtb solution is among ours, and in our branch of the same name
            assert np.abs(wrap(sol.q[i, b] - s.q)).max() < 1e-7, (i, label)
        # ours are valid by rtb's own forward kinematics
        for b in np.flatnonzero(sol.within[i]):
            assert np.abs(p560.fkine(sol.q[i, b]).A - T[i]).max() < 1e-9
    assert total >= 7000
    w_rtb = np.array([p560.manipulability(qi) for qi in q[:300]])
    assert np.allclose(ours.manipulability(q[:300]), w_rtb, rtol=1e-9, atol=1e-14)


def test_vectorised_manipulability_equals_pinocchios():
    robot = puma560()
    q = random_q(robot, 300)
    q[:5, 4] = 0.0  # wrist singular: w = 0
    w, w_pin = robot.manipulability_batch(q), robot.manipulability(q)
    assert w.shape == (300,) and np.allclose(w[5:], w_pin[5:], rtol=1e-10, atol=1e-12)
    # at the singularity |det J| is rounding; pinocchio's sqrt(det(J J^T)) takes its square root
    assert w[:5].max() < 1e-15 and w_pin[:5].max() < 1e-8
    assert robot.manipulability_batch(q.reshape(30, 10, 6)).shape == (30, 10)


def test_ik_memo_equals_ik_on_new_repeated_and_mixed_poses(monkeypatch):
    import workbench.robot as robot_module

    robot = puma560()
    T = robot.fk_batch(random_q(robot, 300, seed=11))
    q_ref = np.radians([0.0, -30.0, 60.0, 10.0, 20.0, 30.0])
    direct = robot.ik(robot_module.snap_poses(T), q_ref)
    w_direct = np.zeros(direct.within.shape)
    w_direct[direct.within] = robot.manipulability_batch(direct.q[direct.within])
    monkeypatch.setattr(robot_module, "_IK_MEMO", type(robot_module._IK_MEMO)())
    calls = []
    solve = Robot.ik
    monkeypatch.setattr(Robot, "ik", lambda self, T, q_ref=None, **kw: calls.append(len(T)) or solve(self, T, q_ref, **kw))

    def same(got, rows):
        sol, w = got
        for name in ("q", "solved", "within", "singular", "reason"):
            np.testing.assert_array_equal(getattr(sol, name), getattr(direct, name)[rows])
        np.testing.assert_array_equal(w, w_direct[rows])

    twice = np.r_[0:50, 0:50]  # a pose asked twice in one call takes two rows
    same(robot.ik_memo(T[twice], q_ref), twice)
    same(robot.ik_memo(T[50:200], q_ref), np.arange(50, 200))
    same(robot.ik_memo(T[:200], q_ref), np.arange(200))  # the first rows were not overwritten
    same(robot.ik_memo(T[100:], q_ref), np.arange(100, 300))  # half new
    same(robot.ik_memo(T[::-1], q_ref), np.arange(300)[::-1])  # all kept
    nudged = T[:40].copy()
    nudged[:, :3] = np.nextafter(nudged[:, :3], 9.0)
    same(robot.ik_memo(nudged, q_ref), np.arange(40))  # an ulp away: the same pose
    assert calls == [100, 150, 100]
    # a store too small starts over and still answers right
    monkeypatch.setattr(robot_module, "_IK_MEMO", type(robot_module._IK_MEMO)())
    monkeypatch.setattr(robot_module, "IK_MEMO_POSES", 250)
    monkeypatch.setattr(robot_module._IKStore.__init__, "__defaults__", (250,))
    same(robot.ik_memo(T[:200], q_ref), np.arange(200))
    same(robot.ik_memo(T[150:], q_ref), np.arange(150, 300))  # 100 new: 300 > 250, start over
    same(robot.ik_memo(T, q_ref), np.arange(300))  # more than the store holds: solved directly


@pytest.mark.parametrize("joint6_deg", [(-266.0, 266.0), (-20.0, 20.0), (100.0, 200.0)])
def test_half_turned_equals_solving_the_turned_pose(joint6_deg):
    """Joint 6 turned by pi is the solution of the hand turned half a turn about its z, for wide
    and narrow joint-6 limits (where only one of the two poses fits)."""
    robot = puma560()
    robot.qlim[5] = np.radians(joint6_deg)
    T = robot.fk_batch(random_q(puma560(), 400, seed=5))
    half = np.diag([-1.0, -1.0, 1.0, 1.0])  # Rz(pi), exactly
    q_ref = np.radians([0.0, -30.0, 60.0, 10.0, 20.0, 150.0])
    sol, w = robot.ik_memo(T, q_ref)
    got, w_got = robot.half_turned(sol, w, q_ref)
    want = robot.ik(T @ half, q_ref)
    w_want = np.zeros(want.within.shape)
    w_want[want.within] = robot.manipulability_batch(want.q[want.within])
    for name in ("solved", "within", "singular", "reason"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
    ok = want.solved
    assert np.allclose(got.q[ok], want.q[ok], atol=1e-9) and np.isnan(got.q[~ok]).all()
    assert np.allclose(w_got, w_want, rtol=1e-6, atol=1e-10)  # the memo solved snapped poses
    assert 0 < want.within.sum() < want.solved.sum() or joint6_deg[1] > 200  # the limits bite
    pairs, w_pairs = robot.ik_memo_rolls(np.stack([T, T @ half], axis=1), q_ref, half_turn=True)
    np.testing.assert_array_equal(pairs.within[1::2], want.within)
    np.testing.assert_array_equal(w_pairs[0::2], w)


def test_camera_on_approach_axis():
    T = np.eye(4)
    T[2, 3] = 0.2
    assert camera_on_approach_axis(T)
    T[:2, :2] = [[0.0, -1.0], [1.0, 0.0]]  # turned about z: still on the axis
    assert camera_on_approach_axis(T)
    T[0, 3] = 0.01  # off the axis
    assert not camera_on_approach_axis(T)
    tilted = np.eye(4)
    tilted[1:3, 1:3] = [[0.0, -1.0], [1.0, 0.0]]  # looking along the hand's y
    assert not camera_on_approach_axis(tilted)
