"""A robot's collision model in the cell, for planning (pinocchio + coal).

The planning robot is built from the very URDF text the simulated cell loads (dlo/model/robots.py),
its fingers locked open, its self-collision pairs filtered by example-robot-data's SRDF (links
that touch by design). The rest of the cell enters as fixed obstacles, in the robot's base frame:
the workbench, the board and its clips, the bin, every other robot at its present joint angles
(its own collision meshes, placed by its own kinematics), and the held cable as a chain of
capsules along its (corrected) shape — except within ``keep_clear`` of the point the planning
robot is to grasp, which its fingers must reach.

One configuration check (self + obstacles, stopping at the first contact) costs ~30-60 us.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dlo.geometry import invert, transform
from dlo.schema import World


REACH = {"panda": 1.0, "ur10e": 1.45}  # m from the base: the arm and its hand, with a margin


@dataclass
class SceneStats:
    obstacles: int
    pairs: int
    checks: int = 0


def robot_models(spec, world: World):
    """(pinocchio model with the fingers locked, collision model, URDF text) of a robot of the cell."""
    import pinocchio as pin

    from dlo.model import robots

    text = robots.robot_urdf(spec)
    path = robots.urdf_file(text, spec.model)
    model, collision, _ = pin.buildModelsFromUrdf(str(path), geometry_types=[pin.GeometryType.COLLISION,
                                                                             pin.GeometryType.VISUAL])
    n_arm = len(spec.home)
    lock = list(range(n_arm + 1, model.njoints))
    q_ref = pin.neutral(model)
    if lock:
        for j in lock:  # fingers open: the planned approach keeps them clear of the cable
            q_ref[model.joints[j].idx_q] = model.upperPositionLimit[model.joints[j].idx_q]
        model, collision = pin.buildReducedModel(model, collision, lock, q_ref)
    for g in collision.geometryObjects:
        # convex hulls of the link meshes: GJK on a hull is ~10x faster than a BVH traversal of
        # the mesh, and conservative (a hull contains its mesh)
        if hasattr(g.geometry, "buildConvexRepresentation"):
            g.geometry.buildConvexRepresentation(False)
            g.geometry = g.geometry.convex
    return model, collision, text


class PlanningScene:
    def __init__(self, world: World, robot: str, *, cable: np.ndarray | None = None, cable_radius: float = 0.0,
                 grasp_point=None, keep_clear: float = 0.03, cable_margin: float = 0.005,
                 capsule_length: float = 0.04, robot_margin: float = 0.0):
        import coal
        import pinocchio as pin

        from dlo.model import robots

        self.spec = world.robot(robot)
        self.model, self.collision, _ = robot_models(self.spec, world)
        self.data = self.model.createData()
        self.T_world_base = np.asarray(self.spec.T_world_base, float)
        T_base_world = invert(self.T_world_base)
        own = len(self.collision.geometryObjects)
        self.collision.addAllCollisionPairs()
        srdf = robots.srdf_text(self.spec)
        if srdf is not None:
            pin.removeCollisionPairsFromXML(self.model, self.collision, srdf)
        self_pairs = [(p.first, p.second) for p in self.collision.collisionPairs]
        self.collision.removeAllCollisionPairs()
        obstacles, spheres = [], []
        reach = REACH.get(self.spec.model, 1.5)

        def add(name, shape, T_world_obj):
            # what lies beyond the arm's reach cannot be hit: leaving it out keeps a check fast
            # (every pair costs ~0.7 us even when its bounding boxes are apart)
            T = T_base_world @ T_world_obj
            shape.computeLocalAABB()
            box = shape.aabb_local
            centre = T[:3, :3] @ ((box.min_ + box.max_) / 2) + T[:3, 3]
            radius = float(np.linalg.norm(box.max_ - box.min_) / 2)
            if np.linalg.norm(centre) - radius > reach:
                return None
            g = pin.GeometryObject(name, 0, pin.SE3(T), shape)
            obstacles.append(self.collision.addGeometryObject(g))
            spheres.append((np.linalg.norm(centre), radius))
            return obstacles[-1]

        # the workbench (its top is z = 0), the board, the clips, the bin's walls and floor
        add("bench", coal.Box(3.2, 2.8, 0.1), transform(None, [0.6, -0.5, -0.05]))
        sx, sy, sz = world.board.size
        add("board", coal.Box(sx, sy, sz), np.asarray(world.board.T_world_board, float))
        from dlo.model.clips import clip_boxes  # the same boxes the simulated clip is made of

        for clip in world.clips:
            T = np.asarray(clip.T_world_clip, float)
            for box in clip_boxes(clip):
                add(f"{clip.name}/{box.part}", coal.Box(*(2 * np.asarray(box.half_extents))), T @ box.T_clip_box)
        b = world.bin
        L, W, H = b.inner_size
        t = b.wall
        cx, cy = b.centre
        for name, size, centre in (
            ("bin_floor", (L + 2 * t, W + 2 * t, t), (cx, cy, t / 2)),
            ("bin_wall", (t, W + 2 * t, H), (cx + L / 2 + t / 2, cy, t + H / 2)),
            ("bin_wall", (t, W + 2 * t, H), (cx - L / 2 - t / 2, cy, t + H / 2)),
            ("bin_wall", (L, t, H), (cx, cy + W / 2 + t / 2, t + H / 2)),
            ("bin_wall", (L, t, H), (cx, cy - W / 2 - t / 2, t + H / 2)),
        ):
            add(name, coal.Box(*size), transform(None, centre))
        # the other robots where they are (set_robot moves one: dual-arm motions check each waypoint)
        self._others = {}
        for other in world.robots:
            if other.name == robot:
                continue
            m, c, _ = robot_models(other, world)
            d, gd = m.createData(), pin.GeometryData(c)
            q = np.asarray(world.robot_q.get(other.name, other.home), float)
            pin.updateGeometryPlacements(m, d, c, gd, q)
            T_wb = np.asarray(other.T_world_base, float)
            ids = [add(f"{other.name}/{g.name}", g.geometry, T_wb @ placement.homogeneous)
                   for g, placement in zip(c.geometryObjects, gd.oMg)]
            self._others[other.name] = (m, d, c, gd, T_base_world @ T_wb, ids)
        # the held cable as capsules, clear of the grasp
        if cable is not None and len(cable) > 1:
            from dlo.geometry import resample

            pts = resample(np.asarray(cable, float), capsule_length)
            for a, b_ in zip(pts[:-1], pts[1:]):
                mid = (a + b_) / 2
                if grasp_point is not None and np.linalg.norm(mid - np.asarray(grasp_point)) < keep_clear:
                    continue
                axis = b_ - a
                length = float(np.linalg.norm(axis))
                z = axis / length
                helper = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
                x = np.cross(helper, z)
                x /= np.linalg.norm(x)
                add("cable", coal.Capsule(cable_radius + cable_margin, length),
                    transform(np.column_stack([x, np.cross(z, x), z]), mid))
        for a, b_ in self_pairs:
            self.collision.addCollisionPair(pin.CollisionPair(a, b_))
        link_reach = self._link_reach(own)
        movable = {i for *_, ids in self._others.values() for i in ids if i is not None}
        for k in range(own):
            if self.collision.geometryObjects[k].parentJoint == 0:
                continue  # the base link does not move: it rests on the bench by design
            for o, (dist, radius) in zip(obstacles, spheres):
                # a pair that no configuration can bring together is left out (another robot's links
                # stay in: set_robot may bring them nearer)
                if o in movable or dist - radius <= link_reach[k]:
                    self.collision.addCollisionPair(pin.CollisionPair(k, o))
        self.geom_data = pin.GeometryData(self.collision)
        if robot_margin > 0:
            # clearance kept from the other robots: their joint servos lag the planned path, and two
            # arms planned just apart touched at 744 N as they moved
            moving = {i for *_, ids in self._others.values() for i in ids if i is not None}
            for k, pair in enumerate(self.collision.collisionPairs):
                if pair.second in moving or pair.first in moving:
                    self.geom_data.collisionRequests[k].security_margin = robot_margin
        self.stats = SceneStats(obstacles=len(obstacles), pairs=len(self.collision.collisionPairs))
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()

    def _link_reach(self, own: int, samples: int = 300) -> np.ndarray:
        """How far from the base each of the robot's own geometries can get (its bounding sphere's
        far side), over random configurations, plus 5 cm."""
        import pinocchio as pin

        rng = np.random.default_rng(0)
        gd = pin.GeometryData(self.collision)
        far = np.zeros(own)
        radius = []
        for g in self.collision.geometryObjects[:own]:
            g.geometry.computeLocalAABB()
            box = g.geometry.aabb_local
            radius.append((float(np.linalg.norm(box.max_ - box.min_) / 2), (box.min_ + box.max_) / 2))
        for _ in range(samples):
            q = rng.uniform(self.model.lowerPositionLimit, self.model.upperPositionLimit)
            pin.updateGeometryPlacements(self.model, self.data, self.collision, gd, q)
            for k in range(own):
                r, c = radius[k]
                far[k] = max(far[k], float(np.linalg.norm(gd.oMg[k].act(c))) + r)
        return far + 0.05

    def set_robot(self, name: str, q) -> None:
        """Move another robot of the cell to joint angles ``q`` (its links as obstacles follow)."""
        import pinocchio as pin

        m, d, c, gd, T_base_other, ids = self._others[name]
        pin.updateGeometryPlacements(m, d, c, gd, np.asarray(q, float))
        for i, placement in zip(ids, gd.oMg):
            if i is not None:
                self.collision.geometryObjects[i].placement = pin.SE3(T_base_other @ placement.homogeneous)

    def collides(self, q) -> bool:
        import pinocchio as pin

        self.stats.checks += 1
        return bool(pin.computeCollisions(self.model, self.data, self.collision, self.geom_data,
                                          np.asarray(q, float), True))

    def first_contact(self, q) -> str | None:
        """Names of the first colliding pair at ``q`` (for messages), or None."""
        import pinocchio as pin

        pin.computeCollisions(self.model, self.data, self.collision, self.geom_data, np.asarray(q, float), False)
        for k, result in enumerate(self.geom_data.collisionResults):
            if result.isCollision():
                p = self.collision.collisionPairs[k]
                return (f"{self.collision.geometryObjects[p.first].name} and "
                        f"{self.collision.geometryObjects[p.second].name}")
        return None
