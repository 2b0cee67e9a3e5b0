"""A Panda closes its ViTac jaws on a cable and re-grasps from what the gel sees (paper, Sec.
III-B end): the handover's co-grasp and the mounting robots' grasps share it, on the simulated or
the real cell (``cell.tactile_frame``: rendered, or the GelSight's image).

It closes under its force limit; the ViTac finger (dlo/sim/tactile.py) and the joint encoders give
the cable's in-hand position ``tcp_p_g`` (dlo/perception/tactile.py), whose distance from the TCP
across the cable is the **gap**. With correction, while the gap exceeds ``regrasp_above`` and tries
are left, it opens a little, moves the TCP by the measured displacement (the yellow arrow of
Fig. 2b) along a straight line and closes again. Two readings make it re-grasp below the threshold
too: an imprint cut by the gel's end (the axis may lie beyond what is seen, so the gap reads
short; ``regrasp_cut_imprint``), and jaws closed on the cable with no imprint at all (the cable
on the finger's blind part towards the palm: the hand backs off by half the gel's length). Jaws that stop much wider than
the cable (``crossed_above``) hold it crossing the pads at an angle, pinched at their corners: no
move along the fingers helps there, and ``searching_grasp`` turns the hand about its approach
instead.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from dlo.config import field
from dlo.errors import InputError
from dlo.holding import EMPTY_FRACTION
from dlo.perception.tactile import TactileConfig
from dlo.schema import GraspTry
from dlo.model.gel import TactileCaptureConfig

HANDOVER_GAP = 0.0093  # m: half the GelSight Mini's long side, the paper's success gap (Sec. IV-B)


@dataclass
class VitacGraspConfig:
    correction: bool = field(True, "re-grasp from the ViTac gap (off: the first grasp stands)", "Sec. III-B")
    regrasp_above: float = field(HANDOVER_GAP, "re-grasp while the ViTac gap exceeds this, m", "Sec. IV-B")
    max_regrasps: int = field(3, "re-grasps after the first grasp", "Sec. IV-B")
    regrasp_opening: float = field(0.012, "for a re-grasp the jaws open this much wider than the cable, m")
    regrasp_cut_imprint: bool = field(True, "re-grasp on an imprint cut by the gel's end even where its gap reads "
                                      "under regrasp_above (off where opening the jaws loses the cable: a free "
                                      "cable springs away, an experiment's mount join twice)")
    settle_s: float = field(0.3, "after closing, the jaws settle this long before the ViTac is read, s")
    crossed_above: float = field(0.0, "jaws stopping wider than this many of the cable's diameters hold it crossing "
                                 "the pads at an angle, on their corners (an experiment's mount joins: 16-20 mm on "
                                 "the 9.5 mm cable, 53-70 N on the corners, the cable 18-86 deg off the jaws; held "
                                 "across, 0.6-0.7 diameters): the grasp ends 'crossed' (0: not told apart)")
    tactile: TactileConfig = field(TactileConfig(), "contact detection in the ViTac image")
    sensing: TactileCaptureConfig = field(TactileCaptureConfig(), "the ViTac sensor and joint encoder model")


@dataclass
class GraspResult:
    outcome: str  # held | missed (nothing between the jaws) | off-gel (held, no imprint) | crossed (jaws stopped wide)
    tries: list[GraspTry]
    true_gaps: list[float]  # per try: the TCP to the cable's true axis, m


def vitac_grasp(cell, arm, cable_diameter: float, config: VitacGraspConfig, *, seed: int,
                true_gap: Callable[[], float] | None, note: Callable[[str, str], None],
                phase: Callable[[str], None] = lambda name: None, blind_opening: float | None = None) -> GraspResult:
    """Close ``arm``'s jaws where it stands, and re-grasp as above. ``true_gap`` reads the
    simulator's truth after each closing (for the record, never for the decision; None on the real cell); ``note`` logs a
    transition; ``phase`` names the phase for a contact watch. ``blind_opening``: how far the jaws
    open before backing off from a cable on the finger's blind part (default: ``regrasp_opening``
    wider than the cable). A free cable bent against one finger rides up with it: the mount's join:
    in one assembly run five such re-grasps each found the cable 16-20 mm towards the palm again."""
    from dlo.geometry import transform
    from dlo.perception.tactile import axis_in_tcp, find_contact, grasp_centre_in_tcp

    gripper = arm.spec.gripper
    half_gel = gripper.vitac.sensing_area[1] / 2
    tries: list[GraspTry] = []
    gaps: list[float] = []
    outcome = "held"
    for attempt in range(1 + config.max_regrasps):
        reopen = cable_diameter + config.regrasp_opening
        phase("grasp" if attempt == 0 else f"re-grasp {attempt}")
        arm.grip(0.0)
        arm.hold(config.settle_s)
        opening = arm.opening()
        if true_gap is not None:
            gaps.append(round(true_gap(), 6))
        frame = cell.tactile_frame(arm.name, dataclasses.replace(config.sensing,
                                                                 seed=config.sensing.seed + 100 * seed + attempt))
        attempt_log = GraspTry(T_world_tcp=np.asarray(frame.T_world_tcp, float).round(9).tolist(),
                               opening=round(opening, 6), contact=False)
        tries.append(attempt_log)
        last = attempt == config.max_regrasps or not config.correction
        if opening < EMPTY_FRACTION * cable_diameter:
            outcome = "missed"
            note("closed", f"jaws closed to {1000 * opening:.1f} mm: nothing between them")
            break
        if config.crossed_above and opening > config.crossed_above * cable_diameter:
            outcome = "crossed"
            note("closed", f"jaws stopped at {1000 * opening:.1f} mm on the {1000 * cable_diameter:.1f} mm cable: it "
                           "crosses the pads at an angle")
            break
        try:
            contact = find_contact(frame.image, frame.reference, tuple(gripper.vitac.sensing_area), config.tactile)
        except InputError:
            outcome = "off-gel"
            note("closed", f"jaws at {1000 * opening:.1f} mm, no imprint on the gel")
            if last:
                break
            # Held, yet not on the gel: the gel covers the finger to within a few millimetres of
            # its tip, so the cable lies on the blind part towards the palm. Back off by half the
            # gel and look again.
            move = np.array([0.0, 0.0, -half_gel])
            reopen = blind_opening or reopen
        else:
            outcome = "held"
            T_tcp_gel = np.asarray(frame.T_tcp_gel, float)
            centre = grasp_centre_in_tcp(contact, T_tcp_gel)
            along = axis_in_tcp(contact, T_tcp_gel)
            move = centre - (centre @ along) * along  # from the TCP to the cable's axis
            gap = float(np.linalg.norm(move))
            # an imprint cut by the gel's end along the finger: the cable's axis may lie beyond
            # it, and the centroid of what is seen reads the gap short (8.4 mm read, 10.2 true)
            clipped = bool(contact.region[0].any() or contact.region[-1].any())
            attempt_log.contact, attempt_log.gap = True, round(gap, 6)
            attempt_log.centre_in_tcp = centre.round(6).tolist()
            note("closed", f"ViTac gap {1000 * gap:.1f} mm" + (", the imprint cut by the gel's end" if clipped else ""))
            if last or (gap <= config.regrasp_above and not (clipped and config.regrasp_cut_imprint)):
                break
        attempt_log.move = move.round(6).tolist()
        arm.grip(min(gripper.stroke, reopen))
        # the move is measured from the encoders' TCP; the arm's own kinematics carry it out
        T_target = arm.tcp() @ transform(None, move)
        path = arm.line_waypoints(T_target, spacing=0.002)
        if path is None:
            note("re-grasp", "the re-grasp move is out of reach")
            break
        note("re-grasp", f"move {1000 * np.linalg.norm(move):.1f} mm towards the cable")
        arm.line_to(T_target, path)
    return GraspResult(outcome, tries, gaps)


def searching_grasp(cell, arm, cable_diameter: float, config: VitacGraspConfig,
                    search: tuple[tuple[float, float], ...], move: Callable[[np.ndarray], str], *, seed: int,
                    true_gap: Callable[[], float] | None, note: Callable[[str, str], None],
                    phase: Callable[[str], None] = lambda name: None, back_off: float = 0.03,
                    opening: float | None = None, blind_opening: float | None = None,
                    turns: tuple[float, ...] = ()) -> GraspResult:
    """``vitac_grasp`` where the arm stands; after a miss (nothing between the jaws: the cable is not
    where the shape put it) the hand feels for it at each of ``search``'s offsets from that first
    pose in turn, until one closes on something. An offset is (across the jaws, further along the
    approach), m, in the TCP frame: the hand opens, backs off ``back_off`` against its approach,
    comes to the offset pose from as far behind it and closes there. After a closing on a cable
    that crosses the pads (outcome 'crossed'), the hand comes in the same way turned about its
    approach by the next of ``turns`` (rad, from the first pose; the offset it found the cable at
    kept), until the jaws close across the cable. ``move(T)`` takes the TCP to T by the caller's
    means and returns '' or why it could not (that pose is skipped; a back-off refused ends the
    search). ``opening``: how far the jaws open for each new pose (default: the re-grasp's
    ``regrasp_opening`` wider than the cable); ``blind_opening``: before backing off from a cable on
    the fingers' blind part (``vitac_grasp``'s). The result holds every closing's tries and true
    gaps."""
    from dlo.geometry import backed_off, rot_z, transform

    T_first = arm.tcp()
    tries: list[GraspTry] = []
    gaps: list[float] = []
    pending = {"missed": iter(search), "crossed": iter(turns)}
    pose = {"across": 0.0, "deeper": 0.0, "turn": 0.0}

    def next_pose(after: str) -> bool:
        """The next pose to try after a closing that ended ``after``; False where none is left."""
        nxt = next(pending[after], None) if after in pending else None
        if nxt is None:
            return False
        if after == "missed":
            pose["across"], pose["deeper"] = nxt
        else:
            pose["turn"] = nxt
        return True

    result, k = None, 0
    while True:
        if k:
            arm.grip(min(arm.spec.gripper.stroke, opening or cable_diameter + config.regrasp_opening))
            where = (f"{1000 * pose['across']:+.0f} mm across, {1000 * pose['deeper']:+.0f} mm along the approach"
                     + (f", turned {np.degrees(pose['turn']):+.0f} deg" if pose["turn"] else ""))
            why = move(backed_off(arm.tcp(), back_off))
            if why:
                note("search", f"backing off for {where}: {why}")
                break
            T = T_first @ transform(rot_z(pose["turn"]),  # about the approach (the TCP z)
                                    [pose["across"], 0.0, pose["deeper"]])
            why = move(backed_off(T, back_off)) or move(T)
            note("search", where + (f": {why}" if why else ""))
            if why:  # that pose is skipped, the next of the same kind tried
                k += 1
                if not next_pose(result.outcome):
                    break
                continue
        result = vitac_grasp(cell, arm, cable_diameter, config, seed=seed + k, true_gap=true_gap, note=note,
                             phase=phase, blind_opening=blind_opening)
        tries += result.tries
        gaps += result.true_gaps
        k += 1
        if not next_pose(result.outcome):
            break
    return GraspResult(result.outcome, tries, gaps)


def in_hand(cell, arm, config: VitacGraspConfig, *, seed: int) -> tuple[np.ndarray, float, np.ndarray] | None:
    """Where the ViTac sees the held cable now: (its axis point in the TCP frame, the gap, its
    direction in the TCP frame), or None when the gel shows no imprint."""
    from dlo.perception.tactile import axis_in_tcp, find_contact, grasp_centre_in_tcp

    frame = cell.tactile_frame(arm.name, dataclasses.replace(config.sensing, seed=config.sensing.seed + seed))
    try:
        contact = find_contact(frame.image, frame.reference, tuple(arm.spec.gripper.vitac.sensing_area), config.tactile)
    except InputError:
        return None
    T_tcp_gel = np.asarray(frame.T_tcp_gel, float)
    centre = grasp_centre_in_tcp(contact, T_tcp_gel)
    along = axis_in_tcp(contact, T_tcp_gel)
    return centre, float(np.linalg.norm(centre - (centre @ along) * along)), along
