"""searching_grasp: where the hand feels next after a closing. A scripted closing stands in for the
physics: it finds the cable where the hand's jaws lie within 20 deg across a cable that runs 50
deg off the hand's first pose, and jaws that stop wider than the cable otherwise."""

from types import SimpleNamespace

import numpy as np

from dlo.control import vitac_grasp as vg

CABLE_YAW = np.radians(50.0)


class FakeArm:
    def __init__(self):
        self.T = np.eye(4)
        self.openings = []
        self.spec = SimpleNamespace(gripper=SimpleNamespace(stroke=0.08))

    def tcp(self):
        return self.T.copy()

    def grip(self, opening):
        self.openings.append(opening)


def closing_on_a_cable_at(yaw, centred_across=0.0):
    """A stand-in for vitac_grasp: the outcome from the hand's pose alone."""

    def close(cell, arm, cable_diameter, config, **kw):
        jaws_yaw = np.arctan2(arm.T[1, 0], arm.T[0, 0])
        if abs(arm.T[0, 3] - centred_across) > 0.005:  # the cable runs 10 mm across the jaws
            return vg.GraspResult("missed", [], [])
        off = (jaws_yaw - yaw + np.pi / 2) % np.pi - np.pi / 2
        return vg.GraspResult("held" if abs(off) < np.radians(20) else "crossed", [], [])

    return close


def search(monkeypatch, close, search_offsets=(), turns=()):
    arm, moves, notes = FakeArm(), [], []
    monkeypatch.setattr(vg, "vitac_grasp", close)

    def move(T):
        moves.append(T.copy())
        arm.T = T.copy()
        return ""

    result = vg.searching_grasp(None, arm, 0.0095, vg.VitacGraspConfig(), search_offsets, move, seed=0,
                                true_gap=None, note=lambda state, text="": notes.append(f"{state}: {text}"),
                                turns=turns)
    return result, moves, notes


def test_jaws_on_a_crossing_cable_turn_until_they_close_across_it(monkeypatch):
    result, moves, notes = search(monkeypatch, closing_on_a_cable_at(CABLE_YAW),
                                  turns=tuple(np.radians([35.0, -35.0, 65.0])))
    assert result.outcome == "held"
    # +35 deg is 15 off the cable: held at the first turn; each turn backs off, then comes in turned
    final = moves[-1]
    assert np.isclose(np.degrees(np.arctan2(final[1, 0], final[0, 0])), 35.0)
    assert np.allclose(final[:3, 3], 0.0) and np.allclose(final[:3, 2], [0, 0, 1])  # turned about the approach
    assert any("turned +35 deg" in n for n in notes)


def test_turns_run_out_and_the_grasp_ends_crossed(monkeypatch):
    result, moves, notes = search(monkeypatch, closing_on_a_cable_at(np.radians(90.0)),
                                  turns=tuple(np.radians([35.0, -35.0])))
    assert result.outcome == "crossed"
    assert sum("turned" in n for n in notes) == 2


def test_without_turns_a_crossed_grasp_is_not_searched_and_a_miss_still_is(monkeypatch):
    result, moves, _ = search(monkeypatch, closing_on_a_cable_at(CABLE_YAW))
    assert result.outcome == "crossed" and moves == []
    # missed at the first pose: the offsets are felt in turn, the one 10 mm across finds it
    result, moves, notes = search(monkeypatch, closing_on_a_cable_at(0.0, centred_across=0.010),
                                  search_offsets=((0.0, 0.012), (0.010, 0.0)))
    assert result.outcome == "held"
    assert np.isclose(moves[-1][0, 3], 0.010)
    assert sum(n.startswith("search") for n in notes) == 2



class ClosingArm(FakeArm):
    """Jaws that stop on the cable and a straight move that always succeeds."""

    def __init__(self):
        super().__init__()
        self.spec.gripper.vitac = SimpleNamespace(sensing_area=(0.0145, 0.0186))
        self.moves, self.name = [], "panda_b"

    def hold(self, seconds):
        pass

    def opening(self):
        return 0.006

    def line_waypoints(self, T, spacing):
        return [T]

    def line_to(self, T, path):
        self.moves.append(T.copy())


def imprint_cut_by_the_gels_end(monkeypatch, gap=0.0065):
    """Every closing sees the cable ``gap`` from the TCP on an imprint that reaches the gel's end."""
    from dlo.perception import tactile

    region = np.zeros((8, 8), bool)
    region[0, :] = True  # the row at the gel's end
    contact = SimpleNamespace(region=region)
    monkeypatch.setattr(tactile, "find_contact", lambda *a, **k: contact)
    monkeypatch.setattr(tactile, "grasp_centre_in_tcp", lambda c, T: np.array([0.0, 0.0, gap]))
    monkeypatch.setattr(tactile, "axis_in_tcp", lambda c, T: np.array([1.0, 0.0, 0.0]))
    frame = SimpleNamespace(image=None, reference=None, T_world_tcp=np.eye(4), T_tcp_gel=np.eye(4))
    return SimpleNamespace(tactile_frame=lambda name, sensing: frame)


def test_a_short_gap_on_a_cut_imprint_re_grasps_unless_told_not_to(monkeypatch):
    cell = imprint_cut_by_the_gels_end(monkeypatch)
    for regrasp, closings in ((True, 4), (False, 1)):
        arm, notes = ClosingArm(), []
        config = vg.VitacGraspConfig(max_regrasps=3, regrasp_cut_imprint=regrasp)
        result = vg.vitac_grasp(cell, arm, 0.0095, config, seed=0, true_gap=None,
                                note=lambda state, text="": notes.append(text))
        assert result.outcome == "held"
        assert len(result.tries) == closings and len(arm.moves) == closings - 1
        assert all("cut by the gel's end" in n for n in notes if n.startswith("ViTac"))
    # a long gap re-grasps whatever the imprint
    cell = imprint_cut_by_the_gels_end(monkeypatch, gap=0.012)
    arm = ClosingArm()
    result = vg.vitac_grasp(cell, arm, 0.0095, vg.VitacGraspConfig(max_regrasps=2, regrasp_cut_imprint=False),
                            seed=0, true_gap=None, note=lambda *a: None)
    assert len(result.tries) == 3
