"""mount: the two Pandas press the cable into the clips, one clip after another (paper, Sec. III-C).

world (both Pandas hold the cable: one near the handover grasp, the other further along it, beyond
the row of clips) + the cable's shape -> new world + mount log (+ truth).

The paper's approach-and-fix routine with two roles. The **anchor** holds the cable beyond the last
clip throughout and carries it to the fixtures; the **walker** joins at each clip: it grasps the
cable just before the clip (``grasp_beside`` along the row), and both push the co-grasped segment
into it.

1. **formation** (both arms at once, one cable between them): the walker over the first clip's
   grasp point, the anchor beyond the last clip, both jaws vertical and closing across the row,
   ``approach_height`` above the push height, the TCPs as far apart as the cable between them is
   long less ``slack`` (the arc between the two grasps on the shape: a shorter cable than the row
   needs is refused before anything moves). Cartesian straight lines for both, IK per waypoint,
   every waypoint of each arm checked against the cell and the other arm where it then stands
   (dlo/planning/scene.py).
2. **push**, per clip: both TCPs go down together to the push height — the cable's axis (where the
   ViTac puts it in each hand) ``push_below`` under the lips' underside — at ``push_speed``, a
   feedforward push: the descent pauses while the walker feels more than ``feedforward_force``
   (its external force estimated from the joint torques, as a Panda does) and gives up after
   ``push_timeout``.
3. **seat check** (the robots' own, no truth): the pushing hand reached the push height under the
   feedforward cap (geometry and force: a push that jams against the clip stalls short of it), and
   its ViTac still sees the cable in its hand (tactile). The force is logged, peak and end, but
   cannot confirm the snap by itself: the first clip's 5 N reached the walker as under 1 N (the
   taut cable between the hands carries most of it), and a seated cable pressed onto the slot's
   floor reads 12 N.
4. **walk**: the walker opens, backs off up, moves over the next clip's grasp point (the cable
   there predicted from the seated clip behind and the next clip's lips, which the lowered cable
   rests on) and grasps it with the ViTac re-grasps of the handover (dlo/sim/vitac_grasp.py).
5. **release**: after the last clip both open and back off; the cable must stay in the clips.

The simulator's truth (``MountTruth``): for each clip whether the cable's true centreline lies in
its pocket after both let go (dlo/sim/clips.py), the true gaps of the walker's grasps, and every
contact of either Panda that is not part of the task (dlo/sim/contacts.py).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from dlo.config import field
from dlo.errors import ActionError, InputError
from dlo.geometry import arc_length, distance_to_polyline
from dlo.schema import ClipPush, HeldShape, MountLog, MountTruth, Transition, World
from dlo.sim.vitac_grasp import VitacGraspConfig


@dataclasses.dataclass
class MountConfig:
    clips: tuple[str, ...] = field((), "the clips in mounting order (empty: all of the world's, along the row from "
                                   "the walker's side)")
    grasp_beside: float = field(0.025, "the walker grasps the cable this far before each clip along the row, m "
                                "(its fingers are 24 mm wide, a clip 16 mm long)")
    grasp_bias: float = field(0.006, "a grasp of the lowered cable puts the TCP this far below where the cable "
                              "should lie, m: a cable too near the fingertips squeezes out (the grasp is lost), one "
                              "towards the palm is found and re-grasped")
    anchor_beyond: float = field(0.025, "the anchor holds at least this far beyond the last clip, m")
    slack: float = field(0.01, "the formation sets the TCPs this much closer together than the cable between them "
                         "is long, m; then the anchor draws the cable taut")
    tension_force: float = field(1.0, "the anchor draws the cable straight until it pulls back with this, N")
    tension_travel: float = field(0.04, "... moving out along the row at most this far, m")
    approach_height: float = field(0.06, "formations and grasps come down from this far above the push height, m")
    push_below: float = field(0.005, "the push brings the cable's axis this far under the lips' underside, m")
    reach_tolerance: float = field(0.003, "the push counts as reaching the push height within this, m (short of it "
                                   "by less than push_below, the axis is under the lips)")
    push_speed: float = field(0.01, "descent speed of the push, m/s")
    feedforward_force: float = field(10.0, "the push pauses while the walker feels more than this, N", "Sec. III-C")
    give_travel: float = field(0.01, "... the other hand easing the cable towards the pusher at most this far, m")
    push_timeout: float = field(3.0, "a push that has not reached the push height after this long fails, s")
    linear_speed: float = field(0.06, "TCP speed of the formation and walking moves, m/s")
    release_opening: float = field(0.015, "a robot letting go opens this much wider than the cable, m")
    retreat: float = field(0.06, "after letting go, a robot backs off this far up, m")
    hold_s: float = field(1.0, "after both let go, the cable is left this long before the clips are judged, s")
    grasp: VitacGraspConfig = field(VitacGraspConfig(max_regrasps=5), "a grasp beside a clip and its re-grasps (5: "
                                    "the first guess of where the lowered cable lies can be 2-3 cm off)")
    seed: int = field(0, "seed of the sensor noise")


@dataclasses.dataclass
class _Role:
    name: str
    arm: object  # SimArm
    scene: object  # PlanningScene


def holding_pandas(world: World) -> dict[str, int]:
    """Which Pandas hold which cable (by the true centreline within the jaws' reach of the TCP and
    the jaws closed on it; the simulated cell's own bookkeeping, like handover's holder check)."""
    from dlo.planning.kinematics import Arm
    from dlo.sim.cable import world_centrelines

    lines = world_centrelines(world)
    out = {}
    for spec in world.robots:
        if spec.model != "panda" or spec.gripper is None:
            continue
        if world.gripper_command.get(spec.name, spec.gripper.stroke) >= spec.gripper.stroke:
            continue
        tcp = Arm.for_robot(spec).fk(world.robot_q.get(spec.name, spec.home))[:3, 3]
        near = [(distance_to_polyline(tcp[None], line)[0][0], i) for i, line in enumerate(lines)
                if i not in world.removed]
        if near and min(near)[0] < spec.gripper.finger_length / 2:
            out[spec.name] = min(near)[1]
    return out


def too_short(span: float, needed: float, n_clips: int) -> str:
    return (f"the cable between the Pandas' grasps is {100 * span:.1f} cm long; the row of {n_clips} clip(s) needs "
            f"{100 * needed:.1f} cm (the bin grasp left too little free cable beyond the handover)")


def mount(world: World, shape: HeldShape | None, config: MountConfig, world_hash: str | None = None,
          ) -> tuple[World, MountLog, MountTruth]:
    from dlo.planning.kinematics import Arm
    from dlo.planning.scene import PlanningScene
    from dlo.sim import clips as clip_model
    from dlo.sim.cell import SimCell
    from dlo.sim.contacts import ContactWatch
    from dlo.sim.robot import SimArm
    from dlo.sim.vitac_grasp import in_hand, vitac_grasp

    if world.backend != "sim":
        raise InputError(f"backend {world.backend!r}: only the simulated cell mounts here")
    held = holding_pandas(world)
    if not held:
        raise InputError("no Panda holds a cable in this world")
    if len(held) < 2 or len(set(held.values())) != 1:
        raise InputError(f"mounting needs both Pandas holding one cable, the second beyond the clips; this world "
                         f"has {', '.join(f'{r} holding cable {c}' for r, c in held.items())}")
    names = list(config.clips) or [c.name for c in world.clips]
    by_name = {c.name: c for c in world.clips}
    unknown = [n for n in names if n not in by_name]
    if unknown or not names:
        raise InputError(f"unknown clip(s) {', '.join(unknown) or '(none given)'}; this world has "
                         f"{', '.join(by_name) or 'no clips'}")
    fixtures = [by_name[n] for n in names]
    cable_index = next(iter(held.values()))
    cable = world.cables[cable_index]

    # the row: its direction from the first clip to the last, the robots' roles along it
    origins = np.array([np.asarray(c.T_world_clip, float)[:3, 3] for c in fixtures])
    along = np.asarray(fixtures[0].T_world_clip, float)[:3, 1].copy()  # the clip's cable direction
    along[2] = 0.0
    along /= np.linalg.norm(along)
    if len(fixtures) > 1:
        if (origins[-1] - origins[0]) @ along < 0:
            along = -along
        offsets = (origins - origins[0]) @ along
        if np.any(np.diff(offsets) <= 0):
            raise InputError(f"the clips {', '.join(names)} do not follow each other along one row")
    kins = {r: Arm.for_robot(world.robot(r)) for r in held}
    tcps = {r: kins[r].fk(world.robot_q[r]) for r in held}
    walker, anchor = sorted(held, key=lambda r: float(tcps[r][:3, 3] @ along))

    # the cable between the two grasps: from the shape the co-grasps were planned on, else the
    # hands' present distance (a lower bound; drawing the cable taut measures it)
    row = float((origins[-1] - origins[0]) @ along)
    needed = row + config.grasp_beside + config.anchor_beyond + config.slack
    if shape is not None:
        if len(shape.points) < 3:
            raise InputError("the shape has fewer than 3 points")
        S = np.asarray(shape.points, float)
        s = arc_length(S)
        k_w = int(np.argmin(np.linalg.norm(S - tcps[walker][:3, 3], axis=1)))
        k_a = int(np.argmin(np.linalg.norm(S - tcps[anchor][:3, 3], axis=1)))
        span = float(abs(s[k_a] - s[k_w]))
        if span < needed:
            raise ActionError(too_short(span, needed, len(fixtures)))
        chord = span - config.slack
    else:
        span = None
        chord = float(np.linalg.norm(tcps[anchor][:3, 3] - tcps[walker][:3, 3]))
    anchor_out = max(chord - row - config.grasp_beside, 0.0)  # beyond the last clip
    r = cable.radius
    top_of = {c.name: float(np.asarray(c.T_world_clip, float)[2, 3]) for c in fixtures}

    def push_axis_z(clip) -> float:
        return top_of[clip.name] + clip.base_height + clip.slot_depth - clip.lip_height - config.push_below

    # where each TCP pushes, top-down, jaws closing across the row (PANDA_JAWS close along TCP x)
    across = np.cross([0.0, 0.0, 1.0], along)

    def top_down(p, sign: float) -> np.ndarray:
        T = np.eye(4)
        x = sign * across
        z = np.array([0.0, 0.0, -1.0])
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, p
        return T

    def walker_point(i: int) -> np.ndarray:
        """Where the walker holds the cable for clip i: before the first clip; after each middle
        one, so that the clip lies between the seated clip behind and the walker's hand."""
        side = -1.0 if i == 0 else 1.0
        return np.asarray(fixtures[i].T_world_clip, float)[:3, 3] * [1, 1, 0] + side * config.grasp_beside * along

    anchor_xy = origins[-1] * [1, 1, 0] + anchor_out * along

    # every fixture within reach before anything moves (exit 1, the world unchanged)
    for i, clip in enumerate(fixtures[:-1] if len(fixtures) > 1 else fixtures):
        p = walker_point(i) + [0, 0, push_axis_z(clip)]
        if not any(kins[walker].ik(top_down(p, sg), world.robot_q[walker], restarts=8, seed=config.seed).q is not None
                   for sg in (1, -1)):
            raise ActionError(f"{clip.name} is out of the {walker}'s reach (its grasp beside it at "
                              f"{np.round(p, 3).tolist()} m)")
    p = origins[-1] * [1, 1, 0] + max(anchor_out, config.anchor_beyond) * along + [0, 0, push_axis_z(fixtures[-1])]
    if not any(kins[anchor].ik(top_down(p, sg), world.robot_q[anchor], restarts=8, seed=config.seed).q is not None
               for sg in (1, -1)):
        raise ActionError(f"the {anchor} cannot hold the cable beyond {fixtures[-1].name} (at "
                          f"{np.round(p, 3).tolist()} m): out of reach")

    rng = np.random.default_rng([world.seed, config.seed, 31])
    log = MountLog(walker=walker, anchor=anchor, world_hash=world_hash, clips=names, outcome="failed")
    truth = MountTruth()
    with SimCell(world) as cell:
        roles = {}
        for name in (walker, anchor):
            arm = SimArm(cell, name, kins[name], rng, linear_speed=config.linear_speed)
            arm.finger_target = world.gripper_command.get(name, 0.0) / 2
            roles[name] = _Role(name, arm, PlanningScene(world, name))
        W, A = roles[walker], roles[anchor]
        watch = ContactWatch(cell, [walker, anchor])
        dt = world.sim.timestep
        built = [c.index for c in cell.cables]

        def note(state: str, text: str = "", role: _Role | None = None) -> None:
            """A transition, with the TCP and jaws of the hand it concerns (the walker's by default)."""
            role = role or W
            log.transitions.append(Transition(state, round(W.arm.steps * dt, 4),
                                              [round(float(v), 5) for v in role.arm.tcp()[:3, 3]],
                                              round(role.arm.opening(), 5), note=f"{role.name}: {text}"))

        def axis_now() -> np.ndarray:
            return cell.cable_nodes()[built.index(cable_index)]

        def offset_in_hand(role: _Role) -> np.ndarray:
            """The cable's axis in the TCP frame from the ViTac (zero when the gel sees nothing)."""
            seen = in_hand(cell, role.arm, config.grasp, seed=config.seed + len(log.transitions))
            return np.zeros(3) if seen is None else seen[0]

        def free(role: _Role, other: _Role, q_self, q_other) -> str | None:
            role.scene.set_robot(other.name, q_other)
            return role.scene.first_contact(q_self) if role.scene.collides(q_self) else None

        def ik_path(role: _Role, poses: list[np.ndarray]) -> list[np.ndarray] | None:
            q, out = role.arm.q(), []
            for T in poses:
                res = role.arm.kin.ik(T, q, restarts=0)
                if res.q is None or np.max(np.abs(res.q - q)) > 0.3:
                    return None
                q = res.q
                out.append(q)
            return out

        def lerp_poses(T0, T1, n) -> list[np.ndarray]:
            from scipy.spatial.transform import Rotation, Slerp

            slerp = Slerp([0, 1], Rotation.from_matrix([T0[:3, :3], T1[:3, :3]]))
            poses = []
            for t in np.linspace(0, 1, n + 1)[1:]:
                T = np.eye(4)
                T[:3, :3] = slerp([t]).as_matrix()[0]
                T[:3, 3] = T0[:3, 3] + t * (T1[:3, 3] - T0[:3, 3])
                poses.append(T)
            return poses

        def move_pair(targets: dict[str, np.ndarray], what: str, speed: float | None = None) -> None:
            """Both arms along straight lines to their targets at once, checked waypoint by waypoint."""
            from dlo.sim.robot import move_together

            starts = {n: roles[n].arm.tcp() for n in targets}
            length = max(float(np.linalg.norm(targets[n][:3, 3] - starts[n][:3, 3])) for n in targets)
            n_way = max(2, int(np.ceil(length / 0.005)))
            paths = {}
            for n in targets:
                path = ik_path(roles[n], lerp_poses(starts[n], targets[n], n_way))
                if path is None:
                    raise _Failed(f"{what}: the {n} has no IK along its straight line")
                paths[n] = path
            names_ = list(targets)
            for i in range(n_way):
                for n in names_:
                    other = walker if n == anchor else anchor
                    q_other = paths[other][i] if other in paths else roles[other].arm.q()
                    hit = free(roles[n], roles[other], paths[n][i], q_other)
                    if hit:
                        raise _Failed(f"{what}: the {n}'s path collides ({hit})")
            steps = max(1, int(np.ceil(length / (speed or config.linear_speed) / dt / n_way)))
            move_together([roles[n].arm for n in names_], [paths[n] for n in names_], steps)

        def move_one(role: _Role, T_target: np.ndarray, what: str) -> None:
            move_pair({role.name: T_target}, what)

        def orient_like(role: _Role, p) -> np.ndarray:
            """The top-down pose at p nearest the role's present hand orientation."""
            R = role.arm.tcp()[:3, :3]
            return max((top_down(p, sg) for sg in (1, -1)), key=lambda T: float(np.trace(R.T @ T[:3, :3])))

        holding = {walker, anchor}
        watch.grasping = set(holding)

        def let_go(role: _Role, what: str, make_room: float = 0.0) -> None:
            """Open a little, back off up (then ``make_room`` m back along the row, out of the other
            hand's way)."""
            watch.letting_go = {role.name}
            role.arm.grip(min(role.arm.spec.gripper.stroke, cable.diameter + config.release_opening))
            T = role.arm.tcp()
            T[2, 3] += config.retreat
            move_one(role, T, what)
            if make_room:
                T[:3, 3] -= make_room * along
                move_one(role, T, what)
            holding.discard(role.name)
            watch.grasping, watch.letting_go = set(holding), set()

        def walk(mover: _Role, stays: _Role, i: int, point: np.ndarray, record: ClipPush) -> None:
            """Let go, back off up, move over ``point``, down to where the cable should be, grasp
            (ViTac re-grasps find it along the fingers)."""
            clip, prev = fixtures[i], fixtures[i - 1]
            watch.phase = f"walk to {clip.name}"
            let_go(mover, f"the {mover.name} backing off")
            # the lowered cable runs from the seated clip behind over this clip's lips: just past
            # them it lies about as high as their top (the ViTac search corrects the guess)
            z = top_of[clip.name] + clip.base_height + clip.slot_depth + r
            T_over = orient_like(mover, point + [0, 0, z + config.approach_height])
            move_one(mover, T_over, f"the {mover.name} over {clip.name}")
            T_grasp = T_over.copy()
            T_grasp[2, 3] = z - config.grasp_bias
            mover.arm.grip(min(mover.arm.spec.gripper.stroke, cable.diameter + config.grasp.regrasp_opening))
            holding.add(mover.name)
            watch.phase, watch.grasping = f"grasp at {clip.name}", set(holding)
            move_one(mover, T_grasp, f"the {mover.name} down to the cable at {clip.name}")

            def true_gap() -> float:
                return float(distance_to_polyline(mover.arm.tcp()[:3, 3][None], axis_now())[0][0])

            def phase(p: str) -> None:
                watch.phase = f"{p} at {clip.name}"

            result = vitac_grasp(cell, mover.arm, cable.diameter, config.grasp, seed=config.seed + 10 * i,
                                 true_gap=true_gap, note=lambda st, tx="": note(st, tx, mover), phase=phase)
            record.grasp, record.grasp_outcome = result.tries, result.outcome
            truth.grasp_gaps[clip.name] = result.true_gaps
            if result.outcome != "held":
                raise _Failed(f"the {mover.name}'s grasp at {clip.name}: {result.outcome} (after "
                              f"{len(result.tries)} tries; it let go at {prev.name})")

        def tension(travel: float) -> None:
            """The anchor moves out along the row in 2 mm steps until the cable pulls it back: a
            cable compressed between two grasps bows out of the row (1 cm too little apart over
            26 cm: a 3 cm bow)."""
            tare = A.arm.external_force(np.zeros(3))
            moved = 0.0
            while moved < travel:
                pull = -float(A.arm.external_force(tare, samples=12) @ along)
                if pull >= config.tension_force:
                    note("taut", f"the {anchor} drew the cable taut: out {1000 * moved:.0f} mm, pulled back "
                                 f"with {pull:.1f} N")
                    return
                T = A.arm.tcp()
                T[:3, 3] += 0.002 * along
                move_one(A, T, "drawing the cable taut")
                moved += 0.002
            raise _Failed(f"the cable did not come taut: the {anchor} moved out {100 * moved:.0f} cm")

        def push(clip, record: ClipPush, movers: list[_Role], giver: _Role | None = None) -> None:
            """The movers' TCPs down to the push height under the feedforward force. ``giver``, the
            hand holding the cable further along, eases towards the pusher while the push is capped:
            pressing a taut cable into a clip needs a few millimetres more of it (measured: the push
            stalled at 13 N against the tension, the anchor holding still)."""
            z_axis = push_axis_z(clip)
            feeler = movers[0]  # whose hand tells the force and the height reached
            targets, start_z = {}, feeler.arm.tcp()[2, 3]
            for role in movers:
                T = role.arm.tcp().copy()
                T[2, 3] = z_axis - (T[:3, :3] @ offset_in_hand(role))[2]  # the axis, not the TCP, to z_axis
                targets[role.name] = T
            # quickly down to 5 mm above where the cable meets the lips, then the push proper
            lips = top_of[clip.name] + clip.base_height + clip.slot_depth + r + 0.005
            near = {}
            for n, T in targets.items():
                Tn = roles[n].arm.tcp().copy()
                Tn[:3, :3] = T[:3, :3]
                Tn[2, 3] = max(T[2, 3], min(Tn[2, 3], T[2, 3] + (lips - z_axis)))
                near[n] = Tn
            move_pair(near, f"down to {clip.name}")
            tare = feeler.arm.external_force(np.zeros(3))
            peak, force, waited, gave = 0.0, 0.0, 0.0, 0.0
            # quasi-static, in 1 mm legs: the force is read with the arm at rest after each (moving,
            # the servos' damping reads as a push), and the feedforward cap holds the descent
            total = max(float(roles[n].arm.tcp()[2, 3] - targets[n][2, 3]) for n in targets)
            legs = max(1, int(np.ceil(total / 0.001)))
            for leg in range(1, legs + 1):
                step_targets = {}
                for n, T in targets.items():
                    Tn = roles[n].arm.tcp().copy()
                    Tn[:3, :3] = T[:3, :3]
                    Tn[2, 3] = max(T[2, 3], Tn[2, 3] - total / legs)
                    step_targets[n] = Tn
                move_pair(step_targets, f"push into {clip.name}", speed=config.push_speed)
                force = float(feeler.arm.external_force(tare, samples=12)[2])  # up on the hand: the clip resisting
                peak = max(peak, force)
                while force > config.feedforward_force and waited < config.push_timeout:
                    if giver is not None and gave < config.give_travel:
                        T = giver.arm.tcp()
                        towards = np.sign((feeler.arm.tcp()[:3, 3] - T[:3, 3]) @ along) * along
                        T[:3, 3] += 0.001 * towards
                        move_one(giver, T, f"the {giver.name} easing the cable")
                        gave += 0.001
                    else:
                        feeler.arm.hold(0.05)  # the cap: wait for the clip to give
                        waited += 0.05
                    force = float(feeler.arm.external_force(tare, samples=12)[2])
                if waited >= config.push_timeout:
                    break
            felt = {"peak": peak, "f": force}
            feeler.arm.hold(0.3)
            record.push_depth = round(float(start_z - feeler.arm.tcp()[2, 3]), 5)
            record.reached = bool(feeler.arm.tcp()[2, 3] <= targets[feeler.name][2, 3] + config.reach_tolerance)
            record.peak_force = round(felt["peak"], 3)
            record.end_force = round(felt["f"], 3)

        try:
            # 1. formation over the first clip
            watch.phase = "formation"
            h = config.approach_height
            first = fixtures[0]
            T_w = orient_like(W, walker_point(0) + [0, 0, push_axis_z(first) + h])
            T_a = orient_like(A, anchor_xy + [0, 0, push_axis_z(fixtures[-1]) + h])
            note("formation", f"{walker} {config.grasp_beside * 100:.1f} cm before {first.name}, {anchor} "
                              f"{anchor_out * 100:.1f} cm beyond {fixtures[-1].name}; " +
                              (f"{100 * span:.1f} cm of cable between them (shape)" if span is not None else
                               f"{100 * chord:.1f} cm apart (no shape: the cable's length between them unknown)"))
            move_pair({walker: T_w, anchor: T_a}, "formation")
            tension(config.tension_travel if span is not None else needed - chord + config.tension_travel)
            beyond = float((A.arm.tcp()[:3, 3] - origins[-1]) @ along)
            if beyond < config.anchor_beyond:
                taut = float((A.arm.tcp()[:3, 3] - W.arm.tcp()[:3, 3]) @ along)
                raise _Failed(too_short(taut, needed - config.slack, len(fixtures)) + " (measured drawing it taut)")
            for i, clip in enumerate(fixtures):
                record = ClipPush(clip=clip.name)
                log.pushes.append(record)
                last = i == len(fixtures) - 1
                if i > 0:
                    # 4. walk: a middle clip, the walker moves to after it; the last, the walker lets
                    # go and makes room, and the anchor re-grasps just beyond it (two hands 10 cm
                    # apart meet at the wrists)
                    mover, stays = (A, W) if last else (W, A)
                    if last:
                        let_go(W, f"making room at {clip.name}", make_room=0.10)
                    point = (np.asarray(clip.T_world_clip, float)[:3, 3] * [1, 1, 0] + config.grasp_beside * along
                             if last else walker_point(i))
                    walk(mover, stays, i, point, record)
                # 2. push
                watch.phase = f"push into {clip.name}"
                # the first clip: both hands, either side of the whole row; a middle clip: the walker
                # after it; the last: the anchor beyond it (the walker stays after the one before)
                pusher = A if last and i > 0 else W
                push(clip, record, [W, A] if i == 0 else [pusher], giver=A if 0 < i and not last else None)
                contact = in_hand(cell, pusher.arm, config.grasp, seed=config.seed + 1000 + i)
                record.gap_after = None if contact is None else round(contact[1], 6)
                # 3. seat check
                record.seated = bool(record.reached and contact is not None)
                record.note = (f"down {1000 * (record.push_depth or 0):.1f} mm"
                               f"{'' if record.reached else ' (short of the push height)'}, force peak "
                               f"{record.peak_force:.1f} N, end {record.end_force:.1f} N, ViTac "
                               f"{'sees the cable' if contact is not None else 'sees nothing'}")
                note("pushed", f"{clip.name}: {record.note}", pusher)
                if not record.seated:
                    raise _Failed(f"{clip.name} not seated ({record.note})")
            # 5. release
            watch.phase, watch.letting_go = "release", set(holding)
            last_hands = [roles[n] for n in (walker, anchor) if n in holding]
            for role in last_hands:
                role.arm.grip(min(role.arm.spec.gripper.stroke, cable.diameter + config.release_opening))
            targets = {}
            for role in last_hands:
                T = role.arm.tcp().copy()
                T[2, 3] += config.retreat
                targets[role.name] = T
            move_pair(targets, "back off after the last clip")
            watch.grasping, watch.letting_go = set(), set()
            W.arm.hold(config.hold_s)
            log.released = True
            log.outcome = "mounted"
            note("released", "both let go and backed off")
        except _Failed as e:
            log.failure = str(e)
            note("failed", str(e))
        nodes = axis_now()
        for clip in fixtures:
            seat = clip_model.seat(nodes, clip)
            truth.mounted[clip.name] = bool(seat.mounted and log.released)
            truth.depth[clip.name] = None if seat.depth is None else round(seat.depth, 6)
        truth.collisions = [dataclasses.asdict(c) for c in watch.collisions()]
        log.sim_steps = W.arm.steps
        new_world = cell.to_world()
    return new_world, log, truth


class _Failed(Exception):
    """A step of the mount that did not work out: the log says which, and the stage exits 1."""

