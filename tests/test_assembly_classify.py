"""The assembly experiment's failure classes (dlo/experiments/assembly.py classify)."""

from dlo.experiments.assembly import classify, left_pockets


def mount_failure(why: str, tried: int, pushes: list[int]) -> dict:
    return {"success": False, "failed_stage": "mount", "failure": why, "mount_clips_tried": tried,
            "mount_pushes": pushes}


def test_a_missed_grasp_at_the_first_clip_is_the_join_only_before_any_push():
    """The carrier's fresh grasp after the first push lost the cable is not the helper's join (an
    experiment's seed 1 was filed as a missed join)."""
    assert "join" in classify(mount_failure("the panda_b's grasp at clip1: missed (after 6 closings)", 1, [0]))
    assert "join" in classify(mount_failure("the panda_b's grasp at clip1 collides (left_finger_0 and board)", 1, [0]))
    after_push = classify(mount_failure("the panda_a's grasp at clip1: missed (after 5 closings)", 1, [1]))
    assert "join" not in after_push and "after a push" in after_push
    assert "later clip" in classify(mount_failure("the panda_b's grasp at clip3: missed (after 6 closings)", 3,
                                                  [1, 1, 0]))


def test_a_clip_empty_at_the_end_says_whether_the_cable_ever_entered_it():
    timeline = [{"after": "push 1 into clip1", "t": 1.0, "clips": {"clip1": True}},
                {"after": "the panda_a letting go at clip1", "t": 2.0, "clips": {"clip1": True}},
                {"after": "push 1 into clip2", "t": 3.0, "clips": {"clip1": False, "clip2": True}},
                {"after": "the release", "t": 4.0, "clips": {"clip1": False, "clip2": True, "clip3": False}}]
    assert left_pockets(timeline, ["clip1", "clip3"]) == {"clip1": "out after push 1 into clip2",
                                                         "clip3": "never in its pocket"}
    # back in after it left: only the last time out counts
    again = timeline[:3] + [{"after": "push 2 into clip2", "t": 3.5, "clips": {"clip1": True}},
                            {"after": "the release", "t": 4.0, "clips": {"clip1": False}}]
    assert left_pockets(again, ["clip1"]) == {"clip1": "out after the release"}
    assert left_pockets(timeline[:2], ["clip1"]) == {"clip1": "in its pocket at the last record"}
    row = mount_failure("the robots found every clip seated, the simulator not clip1", 3, [1, 1, 1])
    assert "check passed, the cable not in a clip" in classify(row)  # a run from before the timeline
    row["clips_left"] = {"clip1": "out after push 1 into clip2"}
    assert classify(row) == "mount: a seated clip lost the cable (push 1 into clip2)"
    row["clips_left"] = {"clip1": "never in its pocket"}
    assert "never entered" in classify(row)


def test_a_clip_the_camera_sees_empty_at_the_end_is_the_robots_own_finding():
    # not the disagreement class: the robots did not believe the clip was seated
    for why in ("the board camera sees clip2 on the lips after the robots let go",
                "the board camera sees clip1 empty; clip3 on the lips after the robots let go"):
        c = classify(mount_failure(why, 3, [1, 1, 1]))
        assert "camera saw a clip without the cable" in c and "check passed" not in c


def test_a_planner_that_found_no_way_is_its_own_class():
    c = classify(mount_failure("the panda_a to clip2: RRTConnect found no way in 0.5 + 2.0 s", 2, [1, 0]))
    assert c == "mount: the planner found no way for an arm's move"
