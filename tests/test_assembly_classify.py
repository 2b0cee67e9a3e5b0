"""The assembly experiment's failure classes (cli/assembly_experiment.py classify)."""

from cli.assembly_experiment import classify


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
