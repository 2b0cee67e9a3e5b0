"""Configs of the perception and planning stages, defaults from the paper (DESIGN.md table).

``full_run()`` gives the values the paper changes for the complete assembly (Fig. 5, Sec. IV-C).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from dlo.config import field
from dlo.perception.embedded import EmbeddedConfig
from dlo.perception.sam2_backend import Sam2Config
from dlo.perception.tactile import TactileConfig
from dlo.world import BIN_CABLE_DIAMETER, FULL_RUN_CABLE_DIAMETER, GripperSpec


@dataclass
class SegmentConfig:
    n_prompts: int = field(20, "point prompts N sampled along the top-layer skeleton", "Fig. 3", ge=1)
    t_merge: float = field(0.40, "merge two masks whose IoU exceeds this", "Alg. 1, Fig. 3 (full run 0.30)", le=1)
    t_discard: float = field(0.10, "keep a mask only if its IoU with every kept mask is at most this", "Alg. 1, Fig. 3")
    a_threshold: int = field(
        15000, "top layer: contiguous area (px) that stops the depth threshold search", "Fig. 3 (full run 4000)"
    )
    a_threshold_resolution: tuple[int, int] = field(
        (1280, 960),
        "image size A_threshold is counted in (the rc_visard 65c's); other sizes scale it by their pixel count",
        gt=0)
    min_mask_area: int = field(
        800, "raw masks smaller than this (px, counted like A_threshold) are dropped before Algorithm 1: "
        "fragments of a walk that could not get going (200 px at 640x480 ~ 6 cm of an 11 mm cable; 2000 "
        "dropped the short cables at the edges of Ariadne's photos and kept the same masks in the bins)"
    )
    min_prompt_path: int = field(
        120, "a skeleton path (a cable between junctions or ends) at least this long (px, counted at "
        "a_threshold_resolution) that none of the N prompts fell on gets one at its middle: spaced over "
        "a photo of 9 cables, N = 20 left 20 of 396 cables of Ariadne's simple set without a prompt")
    min_score: float = field(
        0.5, "raw masks scored below this are dropped before Algorithm 1 (embedded with depth: whether each end of "
        "the walk is where the cable ends, times the height agreement, dlo/perception/embedded.py: a walk "
        "open at one end scores under 0.3; sam2: its predicted IoU)", le=1)
    crop_margin: int = field(40, "px around the workspace polygon that segmentation still looks at")
    max_pixels: int = field(40_000_000, "images with more pixels are refused (memory grows with them: 10000 x "
                            "10000 took 6 GB)", ge=1, limit=True)
    max_prompts: int = field(2000, "n_prompts above this is refused (each prompt's mask is an image)", ge=1,
                             limit=True)
    floor_band: float = field(
        0.004, "where the frame knows the bin's floor: a surface less than this above it is floor, never top "
        "layer, m (a cable lying on the floor rises a diameter above it; depth noise about 1 mm)")
    reuse_radius: float = field(
        1.0, "embedded: a prompt within this many px of an earlier walk's centre line reuses that walk (0: never)"
    )
    backend: str = field("embedded", "segmenter: embedded (no weights, CPU) or sam2", choices=("embedded", "sam2"))
    embedded: EmbeddedConfig = field(EmbeddedConfig(), "the embedded segmenter (dlo/perception/embedded.py)")
    sam2: Sam2Config = field(Sam2Config(), "the SAM2 segmenter (dlo/perception/sam2_backend.py)")

    def scaled_px(self, area: int, width: int, height: int) -> int:
        """An area given at ``a_threshold_resolution``, in pixels of a width x height image."""
        ref_w, ref_h = self.a_threshold_resolution
        return max(1, int(round(area * width * height / (ref_w * ref_h))))

    def scaled_length(self, length: float, width: int, height: int) -> float:
        """A length given at ``a_threshold_resolution``, in pixels of a width x height image."""
        ref_w, ref_h = self.a_threshold_resolution
        return length * math.sqrt(width * height / (ref_w * ref_h))

    def a_threshold_px(self, width: int, height: int) -> int:
        return self.scaled_px(self.a_threshold, width, height)


@dataclass
class SelectGraspConfig:
    r: float = field(
        0.5, "grasp position as a fraction of the visible length, measured from the shape's lower end "
        "(so that at 0.9 the grasp is near the higher, freer end and most of the cable hangs beyond it "
        "for the handover and the clips)", "Fig. 3 (full run 0.9, Sec. IV-C)")
    median_filter: int = field(15, "depth-hole filling median filter size, px", "authors' implementation")
    prune: int = field(20, "skeleton ends pruned by min(prune, n/4) points", "authors' implementation")
    spur: float = field(10.0, "skeleton branches shorter than this (px) that end freely are spurs, pruned")
    spacing: float = field(0.005, "point spacing of the shape S, m", gt=0)
    cable_diameter: float = field(BIN_CABLE_DIAMETER, "diameter of the cables, m: the axis lies a radius "
                                  "below the seen surface; depth jumps of half of it are outliers")
    r_step: float = field(0.05, "alternative grasp positions on a cable: R +- k r_step ...")
    r_range: tuple[float, float] = field((0.05, 0.95), "... within this fraction of the length", le=1, ordered=True)
    jaw_opening: float = field(0.040, "finger opening while descending, m (the 2F-85 opens up to 0.085)")
    height_clearance: float = field(
        0.004, "a finger footprint is blocked where something is higher than the target's top by this, m "
        "(above the depth noise)")
    blocked_fraction: float = field(0.05, "... on this share of the footprint's pixels or more")
    gap_margin: float = field(
        0.003, "between the open fingers, beyond the target's radius plus this (m), another cable is looked for: "
        "the closing jaws sweep in whatever lies there")
    gap_height: float = field(0.0, "... a surface higher than the target's axis by this, m ...")
    gap_fraction: float = field(
        0.25, "... on this share of the gap's pixels or more refuses the position (on 141 picks of a Table I run: "
        "9 of 16 picks that lifted two cables, 1 of 105 that lifted one; at 0.15, 10 and 7, and select-grasp's "
        "20 bins lost one top-layer grasp: seed 108's free cables all refused)")
    wall_clearance: float = field(0.010, "the fingers keep this far from the bin's walls, m")
    wrist_margin: float = field(0.020, "the gripper body keeps this much more: the wrist above it is wider "
                                "(a grasp 45 mm from a wall stopped the descent 14 cm short)")
    alternatives: int = field(8, "ranked alternative grasps kept for retries")
    prefer_free: bool = field(True, "a cable seen to pass under another comes after every one that is not "
                              "(beyond the paper, which takes the longest)")
    gripper: GripperSpec = field(GripperSpec(), "finger geometry (the handling robot's gripper)")


@dataclass
class PickConfig:
    eta_fz: float = field(1.175, "entanglement safety factor: T_Fz = m_DLO g eta_Fz", "Eq. 1, Fig. 3")
    cable_mass: float = field(0.13, "m_DLO: the mass of one cable, kg (a property of the product)", "Sec. IV-A")
    max_grasp_attempts: int = field(2, "a bin is done when no grasp pose is found after this many", "Sec. IV-A", ge=1)
    end: str = field("place", "after isolating the cable: place it on the table (experiment) or hold it (pipeline)",
                     choices=("place", "hold"))
    approach_clearance: float = field(0.12, "the approach pose: TCP this far above the bin's rim, m")
    grasp_depth: float = field(
        -0.005, "the TCP goes this far below p_g (the cable's axis) to close, m; negative: above it. The 2F-85's "
        "fingertips lie 12 mm under its TCP: at -5 mm they close 1.5 mm under the 11 mm cable, not around a cable "
        "it lies on (at +2 mm, 8.5 mm under it, 6 of 16 double lifts in a Table I run were a cable lying under the "
        "target at the grasp)")
    fingertip_clearance: float = field(0.003, "the fingertips stay this far above the bin's floor, m")
    lift: float = field(0.15, "straight lift after closing, m")
    measure_height: float = field(0.85, "the static measurement pose: TCP this high above the bin's centre, m "
                                  "(a whole cable hangs free of the pile below it)")
    settle_time: float = field(0.6, "wait at the measurement pose before measuring, s (the swing dies down)")
    ft_samples: int = field(60, "F/T samples averaged per measurement (one per physics step)", ge=1)
    closed_fraction: float = field(0.3, "jaws closed to less than this fraction of the cable diameter: nothing grasped")
    cable_diameter: float = field(BIN_CABLE_DIAMETER, "diameter of the cables, m (for the closed-jaw test)")
    dropped_fraction: float = field(0.5, "a load below this fraction of m_DLO g at the measurement pose: dropped")
    empty_fraction: float = field(0.1, "... or the jaws closer than this fraction of the cable diameter there: dropped "
                                  "(a cable pinched at the fingertips holds with the jaws at 25-28 % of it)")
    wide_margin: float = field(
        0.09, "jaws stopping wider than the gripper's squeeze (GripperSpec.squeeze) plus this fraction of the cable "
        "diameter squeezed a second cable in beside the target: open and close once more, higher (0: never). "
        "Printed jaws: 0.55 of the diameter, 6 mm; a Table I run's picks: of 10 such closings 4 dropped their cable, "
        "of 56 narrower ones 1")
    regrasp_rise: float = field(
        0.003, "... with the TCP this much higher, m (the neighbour lies lower; replayed, the 3 drops and one double "
        "lift of that run were single picks, one single pick of 4 became a double: at -3 mm 0 of 3, at 0 mm 1 of 3; "
        "Table I with it: 14 of 18 wide closings were successes)")
    max_disentangle: int = field(3, "pendular motions tried before giving up on an entanglement")
    pendulum_amplitude: float = field(0.12, "pendular motion: horizontal swing of the TCP, m", "Fig. 4")
    pendulum_period: float = field(0.9, "... its period, s")
    pendulum_cycles: int = field(2, "... its number of cycles")
    place_offset: tuple[float, float] = field(
        (0.70, 0.0), "the table position: XY from the bin's centre, m (at 0.50 m a cable let go there fell "
        "half back over the bin's wall)", signed=True)
    place_height: float = field(0.30, "TCP height when releasing on the table, m")
    reach_tolerance: float = field(0.01, "a move that ends farther than this from its pose was blocked, m")
    joint_speed: float = field(
        2.0, "joint moves: the fastest joint's mean speed, rad/s (its cosine profile peaks at pi/2 of it: 3.1 rad/s, "
        "the UR10e's elbow and wrist limit; its base and shoulder allow 2.09, so the empty arm's base turns home "
        "and back run up to 1.5x faster than a real UR10e's, the loaded lift to the measurement pose, led by the "
        "elbow, does not)", gt=0)
    linear_speed: float = field(0.25, "TCP speed of straight lines (descend, lift), m/s")
    seed: int = field(0, "seed of the F/T sensor noise")


def _inclined_segment() -> SegmentConfig:
    """The segmenter for the inclined view of a held cable: a cable hanging from the jaws runs away
    from the camera steeply (a vertical cable seen at 45 deg rises by its length's range over 0.7 of
    it), and the D435's depth is noisier than the rc_visard's."""
    base = SegmentConfig()
    return dataclasses.replace(
        base, n_prompts=16, min_mask_area=400, reuse_radius=3.0,
        # no connector growth: at the jaws it took the dark fingers for a connector
        # a single cable with the D435's ~3 mm noise: the height tolerance may reach a diameter
        # (capped at 0.45 of it, the walks on a hanging cable stopped every few centimetres), and
        # at the prompt 1.5 diameters (a cable hanging away from the camera recedes that much
        # across a few pixels, and walks from its prompts did not start)
        embedded=dataclasses.replace(base.embedded, max_slope=3.0, dz_step=0.008, dz_cap=1.0, max_jump=0.010,
                                     start_tolerance=1.5,
                                     connector_length=0.0))


@dataclass
class ReconstructConfig:
    cable_diameter: float = field(BIN_CABLE_DIAMETER, "diameter of the held cable, m: the axis lies a radius "
                                  "beyond the seen surface")
    reach: float = field(0.45, "the held cable's points lie within this of the TCP, m (its free length)")
    table_clearance: float = field(0.03, "... and this far above the table, m (the board, the clips)")
    near_gripper: float = field(0.07, "a region of the image is the held cable's where it comes this near the TCP, m")
    gripper_margin: float = field(0.02, "the gripper's volume is inflated by this before it is cut out, m: more than "
                                  "the inclined camera's calibration error (its points and the TCP disagree by that)")
    depth_window: int = field(5, "each skeleton pixel's depth: median of the mask's valid depths in this square, px")
    prune: int = field(5, "skeleton ends pruned by min(prune, n/4) pixels (the raw points keep the cable's ends)")
    spur: float = field(10.0, "skeleton branches shorter than this that end freely are spurs, px")
    min_piece: int = field(60, "mask pieces smaller than this are not lifted, px")
    dbscan_eps: float = field(0.02, "DBSCAN neighbourhood radius, m", "Alg. 2; authors' implementation", gt=0)
    dbscan_min_samples: int = field(10, "DBSCAN core-point threshold T_n", "Alg. 2; authors' implementation")
    gap_min: float = field(0.01, "gaps longer than this are bridged by a polynomial, m", "authors' implementation")
    max_bridge: float = field(0.12, "gaps longer than this are not bridged: the shape is the chain of stretches "
                              "around the jaws up to such a gap, m")
    poly_order: int = field(5, "order of the bridging polynomial", "authors' implementation")
    poly_support: int = field(20, "points taken on each side of a gap for the fit (at `run_spacing`)",
                              "authors' implementation")
    run_spacing: float = field(0.002, "the observed stretches are resampled at this before bridging, m: 20 "
                               "support points reach 4 cm into each side (at 5 mm, 10 cm of a drooping end "
                               "bent the fit, and the bridge missed the grasp by 4.4 mm instead of 3.0)")
    poly_fill: int = field(100, "points that fill a bridged gap", "authors' implementation")
    spacing: float = field(0.005, "point spacing of the reconstructed shape, m", gt=0)
    segment: SegmentConfig = field(_inclined_segment(), "the segmenter on the inclined view (prompts: step 2)")


@dataclass
class CorrectConfig:
    match: str = field(
        "auto", "p~_c on the bridged gap nearest p_c: auto, the point as far along the jaws' axis as the grasp in "
        "the camera's view (p_c + reconstruct's jaws offset; without one as below), gap-centre (its centre: the "
        "paper's 'nearest cluster centre among the missing segments'), or nearest (its point nearest p_c: blind "
        "to a drift along the cable)", "Alg. 2, Sec. III-B", choices=("auto", "gap-centre", "nearest"))
    symmetric_gap: float = field(
        0.05, "auto without a jaws offset: the centre of a gap up to this long (the jaws' alone: 22 mm pads plus "
        "what the walks leave on each side), else its nearest point, m")
    match_radius: float = field(
        0.05, "only a bridged gap within this of p_c is where the jaws are; with none that near, p~_c is the "
        "nearest point of S~ (the grasp was in view), m", gt=0)
    without_contact: str = field(
        "fail", "when the gel shows no imprint (the cable slid along the fingers): fail (exit 2), or keep the visual "
        "shape, uncorrected (the full run: the handover's ViTac re-grasps then do the correcting)",
        choices=("fail", "keep"))
    tactile: TactileConfig = field(TactileConfig(), "the contact in the ViTac image (dlo/perception/tactile.py)")


@dataclass
class HandoverConfig:
    l_g_min: float = field(0.08, "smallest offset L_g of the second grasp from the first, m", "Sec. IV-B")
    l_g_max: float = field(0.15, "largest offset L_g, m", "Sec. IV-B")
    gap_success: float = field(0.0093, "handover succeeds when the grasp gap is below this, m (ViTac FoV)", "Sec. IV-B")
    max_regrasps: int = field(3, "tactile re-grasps allowed", "Sec. IV-B")


@dataclass
class PaperParams:
    segment: SegmentConfig = field(SegmentConfig(), "segmentation")
    select_grasp: SelectGraspConfig = field(SelectGraspConfig(), "grasp selection")
    pick: PickConfig = field(PickConfig(), "bin picking")
    reconstruct: ReconstructConfig = field(ReconstructConfig(), "handover-area reconstruction")
    correct: CorrectConfig = field(CorrectConfig(), "visual-tactile correction")
    handover: HandoverConfig = field(HandoverConfig(), "handover")


def full_run() -> PaperParams:
    """The full assembly run's settings (Fig. 5 caption, Sec. IV-C)."""
    p = PaperParams()
    return dataclasses.replace(
        p,
        segment=dataclasses.replace(p.segment, t_merge=0.30, a_threshold=4000, embedded=dataclasses.replace(
            p.segment.embedded, cable_diameter=FULL_RUN_CABLE_DIAMETER)),
        select_grasp=dataclasses.replace(p.select_grasp, r=0.9, cable_diameter=FULL_RUN_CABLE_DIAMETER),
        pick=dataclasses.replace(p.pick, cable_diameter=FULL_RUN_CABLE_DIAMETER, cable_mass=0.10),
        reconstruct=dataclasses.replace(p.reconstruct, cable_diameter=FULL_RUN_CABLE_DIAMETER),
    )
