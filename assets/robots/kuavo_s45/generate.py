"""Writes kuavo_s45.urdf, the project's model of the Leju Kuavo 4Pro (biped_s45).

The figures (joint origins, axes, limits, link masses and inertias) are those of Leju's
biped_s45 URDF and kuavo.json (see README.md); the collision geometry is the project's own set of
primitives. There are no meshes. Run from anywhere; the output is byte-for-byte reproducible:

    python assets/robots/kuavo_s45/generate.py
"""

from __future__ import annotations

from pathlib import Path

OUTPUT = Path(__file__).resolve().parent / "kuavo_s45.urdf"

# (name, (mass kg, centre of mass "x y z" in the link frame, (ixx, ixy, ixz, iyy, iyz, izz) kg m^2))
# or (name, None) for a massless frame.
LINKS: list[tuple[str, tuple[float, str, tuple[float, ...]] | None]] = [
    (
        "base_link",
        (
            22.11293803,
            "-0.0185005 0.00031952 0.1929569",
            (0.93103133, 0.00011763, -0.07210993, 0.82590532, 6.88e-06, 0.27686612),
        ),
    ),
    (
        "leg_l1_link",
        (
            1.71093115,
            "-0.00430148 -2.708e-05 -0.00851195",
            (0.00206092, 1.97e-06, 6.944e-05, 0.00277274, -5.1e-06, 0.00370826),
        ),
    ),
    (
        "leg_l2_link",
        (
            0.58029165,
            "0.0 -0.00231118 -0.09062539",
            (0.00223984, 0.0, 3e-08, 0.00123175, -6.98e-06, 0.00146391),
        ),
    ),
    (
        "leg_l3_link",
        (
            4.50393141,
            "0.00150537 0.01199614 -0.08411619",
            (0.0389365, 7.866e-05, 0.00102086, 0.03942609, 0.00219138, 0.00999961),
        ),
    ),
    (
        "leg_l4_link",
        (
            1.62776815,
            "0.00696242 5.314e-05 -0.11549851",
            (0.01243912, -2.29e-06, 5.881e-05, 0.01229563, -2.895e-05, 0.00097937),
        ),
    ),
    ("leg_l5_link", (0.07193524, "0.0 0.0 0.0", (6.92e-06, 0.0, 0.0, 6.92e-06, 0.0, 1.218e-05))),
    (
        "leg_l6_link",
        (
            0.49861272,
            "0.03732754 -2.22e-06 -0.03883977",
            (0.00039242, 3e-08, 4.664e-05, 0.00158655, 0.0, 0.00172576),
        ),
    ),
    ("ll_foot_toe", None),
    ("ll_foot_heel", None),
    ("lr_foot_toe", None),
    ("lr_foot_heel", None),
    ("l_foot_toe", None),
    ("l_foot_heel", None),
    (
        "leg_r1_link",
        (
            1.71093008,
            "-0.00430146 2.709e-05 -0.00851195",
            (0.00206092, -1.97e-06, 6.944e-05, 0.00277274, 5.1e-06, 0.00370826),
        ),
    ),
    (
        "leg_r2_link",
        (
            0.58029165,
            "0.0 0.00231118 -0.09062539",
            (0.00223984, 0.0, -3e-08, 0.00123175, 6.98e-06, 0.00146391),
        ),
    ),
    (
        "leg_r3_link",
        (
            4.50385993,
            "0.00208315 -0.01199644 -0.08411379",
            (0.03893478, -7.792e-05, 0.00103064, 0.03942522, -0.00219154, 0.01000016),
        ),
    ),
    (
        "leg_r4_link",
        (
            1.62655699,
            "0.00743231 -5.343e-05 -0.11558701",
            (0.01241258, 2.28e-06, 6.289e-05, 0.0122692, 2.902e-05, 0.00097927),
        ),
    ),
    ("leg_r5_link", (0.07193524, "0.0 0.0 0.0", (6.92e-06, 0.0, 0.0, 6.92e-06, 0.0, 1.218e-05))),
    (
        "leg_r6_link",
        (
            0.49861272,
            "0.03734098 -2.22e-06 -0.03882684",
            (0.00039238, 3e-08, 4.618e-05, 0.00158655, 0.0, 0.00172579),
        ),
    ),
    ("rl_foot_toe", None),
    ("rl_foot_heel", None),
    ("rr_foot_toe", None),
    ("rr_foot_heel", None),
    ("r_foot_toe", None),
    ("r_foot_heel", None),
    ("zarm_l1_link", (0.962, "-0.00083 -0.02218 0.00035", (0.00225, -3e-05, 0.0, 0.00099, -2e-05, 0.00227))),
    ("zarm_l2_link", (0.57, "-0.00791 0.0 -0.04655", (0.00163, 0.0, 5e-05, 0.00211, 0.0, 0.00122))),
    (
        "zarm_l3_link",
        (1.65, "0.00628 0.00107 -0.20878", (0.00815, -4e-05, 0.00085, 0.00828, 0.00014, 0.00206)),
    ),
    ("zarm_l4_link", (0.429, "-0.01611 0.00143 -0.04857", (0.00135, 0.0, -0.0001, 0.00114, 0.0, 0.00083))),
    ("zarm_l5_link", (0.61, "-0.00207 0.00018 -0.05079", (0.00107, 0.0, -4e-05, 0.00146, 0.0, 0.00083))),
    ("zarm_l6_link", (0.331, "-0.00111 0.00335 -0.01335", (0.00022, 0.0, 0.0, 0.00027, 0.0, 0.00028))),
    ("zarm_l7_link", (0.64, "0.00186 0.01014 -0.09044", (0.00071, 1e-05, 2e-05, 0.0007, -4e-05, 0.00012))),
    ("zarm_l7_end_effector", None),
    ("zarm_r1_link", (0.962, "-0.00083 0.02218 0.00035", (0.00225, 3e-05, 0.0, 0.00099, 2e-05, 0.00227))),
    ("zarm_r2_link", (0.57, "-0.00791 0.0 -0.04655", (0.00163, 0.0, 5e-05, 0.00211, 0.0, 0.00122))),
    (
        "zarm_r3_link",
        (1.65, "0.00628 -0.00107 -0.20878", (0.00815, 4e-05, 0.00085, 0.00828, -0.00014, 0.00206)),
    ),
    ("zarm_r4_link", (0.429, "-0.01611 -0.00143 -0.04857", (0.00135, 0.0, -0.0001, 0.00114, 0.0, 0.00083))),
    ("zarm_r5_link", (0.61, "-0.00207 -0.00018 -0.05079", (0.00107, 0.0, -4e-05, 0.00146, 0.0, 0.00083))),
    ("zarm_r6_link", (0.331, "-0.00111 -0.00335 -0.01335", (0.00022, 0.0, 0.0, 0.00027, 0.0, 0.00028))),
    ("zarm_r7_link", (0.64, "0.00186 -0.01014 -0.09044", (0.00069, -1e-05, 2e-05, 0.00068, 5e-05, 0.00012))),
    ("zarm_r7_end_effector", None),
    ("zhead_1_link", (0.35, "2e-05 0.00605 -0.01052", (7e-05, 0.0, 0.0, 5e-05, 0.0, 5e-05))),
    (
        "zhead_2_link",
        (0.5492, "0.02648 -0.00142 0.10674", (0.00346, -3e-05, 0.00017, 0.00348, -7e-05, 0.00222)),
    ),
    ("camera", (0.047, "-0.04257 -0.01736 -0.01161", (0.00065, 0.0, 0.00015, 0.00091, 0.0, 0.00105))),
    (
        "camera_base",
        (
            0.0170256015508834,
            "0.00354055659132058 0.00140392784997684 0.0124511787517705",
            (
                1.0918264029313e-05,
                1.05354408167889e-07,
                1.05871497323805e-08,
                8.57178950734466e-07,
                1.64018651463453e-08,
                1.02869893338382e-05,
            ),
        ),
    ),
    ("radar", (0.2688, "-0.00018 1e-05 0.01777", (0.00013, 0.0, 0.0, 0.00014, 0.0, 0.00014))),
]

# Velocity limits, rad/s: kuavo.json `joint_velocity_limits` (the motors' continuous ratings), which
# the policy can actually reach; the Leju URDF's `velocity` attributes (19-41 rad/s) are motor-side
# speeds before the gearbox. The head joints take kuavo.json's `joint_velocities_limit` (+-3 rad/s).
VELOCITY = {
    "leg_1": 6.0,
    "leg_2": 5.0,
    "leg_3": 6.5,
    "leg_4": 6.5,
    "leg_5": 5.0,
    "leg_6": 5.0,
    "zarm_1": 12.0,
    "zarm_2": 6.0,
    "zarm_3": 6.5,
    "zarm_4": 6.0,
    "zarm_5": 10.0,
    "zarm_6": 10.0,
    "zarm_7": 10.0,
    "zhead_1": 3.0,
    "zhead_2": 3.0,
}

# (name, type, parent, child, origin xyz, origin rpy[, axis, (lower rad, upper rad, effort Nm)])
JOINTS: list[tuple] = [
    (
        "leg_l1_joint",
        "revolute",
        "base_link",
        "leg_l1_link",
        "-0.0024999 0.087 -0.066",
        "0 0 0",
        "1 0 0",
        (-0.314159265358979, 0.663225115757845, 180.0),
    ),
    (
        "leg_l2_joint",
        "revolute",
        "leg_l1_link",
        "leg_l2_link",
        "0 0 0",
        "0 0 0",
        "0 0 1",
        (-0.872664625997165, 0.785398163397448, 100.0),
    ),
    (
        "leg_l3_joint",
        "revolute",
        "leg_l2_link",
        "leg_l3_link",
        "0.000500354536093913 -0.00100000000000011 -0.1287",
        "0 0 0",
        "0 1 0",
        (-2.00712863979348, 1.5707963267949, 100.0),
    ),
    (
        "leg_l4_joint",
        "revolute",
        "leg_l3_link",
        "leg_l4_link",
        "-6.87185435835039e-05 0 -0.284",
        "0 0 0",
        "0 1 0",
        (0.0, 2.53072741539178, 180.0),
    ),
    (
        "leg_l5_joint",
        "revolute",
        "leg_l4_link",
        "leg_l5_link",
        "-0.000431635992531742 0 -0.346000000000001",
        "0 0 0",
        "0 1 0",
        (-0.872664625997165, 0.349065850398866, 36.0),
    ),
    (
        "leg_l6_joint",
        "revolute",
        "leg_l5_link",
        "leg_l6_link",
        "0 0 0",
        "0 0 0",
        "1 0 0",
        (-0.261799387799149, 0.261799387799149, 36.0),
    ),
    ("ll_foot_toe_joint", "fixed", "leg_l6_link", "ll_foot_toe", "0.17084 0.04773 -0.0595", "0 0 0"),
    ("ll_foot_heel_joint", "fixed", "leg_l6_link", "ll_foot_heel", "-0.073164 0.04773 -0.0595", "0 0 0"),
    ("lr_foot_toe_joint", "fixed", "leg_l6_link", "lr_foot_toe", "0.17084 -0.04773 -0.0595", "0 0 0"),
    ("lr_foot_heel_joint", "fixed", "leg_l6_link", "lr_foot_heel", "-0.073164 -0.04773 -0.0595", "0 0 0"),
    ("l_foot_toe_joint", "fixed", "leg_l6_link", "l_foot_toe", "0.17084 0.0 -0.0595", "0 0 0"),
    ("l_foot_heel_joint", "fixed", "leg_l6_link", "l_foot_heel", "-0.073164 0.0 -0.0595", "0 0 0"),
    (
        "leg_r1_joint",
        "revolute",
        "base_link",
        "leg_r1_link",
        "-0.0024999 -0.087 -0.066",
        "0 0 0",
        "1 0 0",
        (-0.663225115757845, 0.314159265358979, 180.0),
    ),
    (
        "leg_r2_joint",
        "revolute",
        "leg_r1_link",
        "leg_r2_link",
        "0 0 0",
        "0 0 0",
        "0 0 1",
        (-0.785398163397448, 0.872664625997165, 100.0),
    ),
    (
        "leg_r3_joint",
        "revolute",
        "leg_r2_link",
        "leg_r3_link",
        "-4.88006581312577e-05 0 -0.1287",
        "0 0 0",
        "0 1 0",
        (-2.00712863979348, 1.5707963267949, 100.0),
    ),
    (
        "leg_r4_joint",
        "revolute",
        "leg_r3_link",
        "leg_r4_link",
        "0.000147138572785148 0 -0.283999982974744",
        "0 0 0",
        "0 1 0",
        (0.0, 2.53072741539178, 180.0),
    ),
    (
        "leg_r5_joint",
        "revolute",
        "leg_r4_link",
        "leg_r5_link",
        "0.000119806050928577 0 -0.345999979257963",
        "0 0 0",
        "0 1 0",
        (-0.872664625997165, 0.349065850398866, 36.0),
    ),
    (
        "leg_r6_joint",
        "revolute",
        "leg_r5_link",
        "leg_r6_link",
        "0 0 0",
        "0 0 0",
        "1 0 0",
        (-0.261799387799149, 0.261799387799149, 36.0),
    ),
    ("rl_foot_toe_joint", "fixed", "leg_r6_link", "rl_foot_toe", "0.17084 0.04773 -0.0595", "0 0 0"),
    ("rl_foot_heel_joint", "fixed", "leg_r6_link", "rl_foot_heel", "-0.073164 0.04773 -0.0595", "0 0 0"),
    ("rr_foot_toe_joint", "fixed", "leg_r6_link", "rr_foot_toe", "0.17084 -0.04773 -0.0595", "0 0 0"),
    ("rr_foot_heel_joint", "fixed", "leg_r6_link", "rr_foot_heel", "-0.073164 -0.04773 -0.0595", "0 0 0"),
    ("r_foot_toe_joint", "fixed", "leg_r6_link", "r_foot_toe", "0.17084 0.0 -0.0595", "0 0 0"),
    ("r_foot_heel_joint", "fixed", "leg_r6_link", "r_foot_heel", "-0.073164 0.0 -0.0595", "0 0 0"),
    (
        "zarm_l1_joint",
        "revolute",
        "base_link",
        "zarm_l1_link",
        "-0.017499853 0.29269999999999996 0.4245",
        "0 0 0",
        "0 1 0",
        (-3.14159265358979, 1.5707963267949, 100.0),
    ),
    (
        "zarm_l2_joint",
        "revolute",
        "zarm_l1_link",
        "zarm_l2_link",
        "0 0 0",
        "0 0 0",
        "1 0 0",
        (-0.349065850398866, 2.0943951023932, 50.0),
    ),
    (
        "zarm_l3_joint",
        "revolute",
        "zarm_l2_link",
        "zarm_l3_link",
        "0 0 0",
        "0 0 0",
        "0 0 1",
        (-1.5707963267949, 1.5707963267949, 39.0),
    ),
    (
        "zarm_l4_joint",
        "revolute",
        "zarm_l3_link",
        "zarm_l4_link",
        "0.0200000000000006 0 -0.283699999999996",
        "0 0 0",
        "0 1 0",
        (-2.61799387799149, 0.0, 50.0),
    ),
    (
        "zarm_l5_joint",
        "revolute",
        "zarm_l4_link",
        "zarm_l5_link",
        "-0.0200000000000025 0 -0.127037274261591",
        "0 0 0",
        "0 0 1",
        (-1.5707963267949, 1.5707963267949, 12.0),
    ),
    (
        "zarm_l6_joint",
        "revolute",
        "zarm_l5_link",
        "zarm_l6_link",
        "0.000199999999999079 0 -0.106462725738415",
        "0 0 0",
        "1 0 0",
        (-1.30899693899575, 0.698131700797732, 12.0),
    ),
    (
        "zarm_l7_joint",
        "revolute",
        "zarm_l6_link",
        "zarm_l7_link",
        "0 0 -0.0210004653879916",
        "0 0 0",
        "0 1 0",
        (-0.698131700797732, 0.698131700797732, 12.0),
    ),
    ("zarm_l7_end_effector_joint", "fixed", "zarm_l7_link", "zarm_l7_end_effector", "0 -0.03 -0.17", "0 0 0"),
    (
        "zarm_r1_joint",
        "revolute",
        "base_link",
        "zarm_r1_link",
        "-0.017499853 -0.29269999999999996 0.4245",
        "0 0 0",
        "0 1 0",
        (-3.14159265358979, 1.5707963267949, 100.0),
    ),
    (
        "zarm_r2_joint",
        "revolute",
        "zarm_r1_link",
        "zarm_r2_link",
        "0 0 0",
        "0 0 0",
        "1 0 0",
        (-2.0943951023932, 0.349065850398866, 50.0),
    ),
    (
        "zarm_r3_joint",
        "revolute",
        "zarm_r2_link",
        "zarm_r3_link",
        "0 0 0",
        "0 0 0",
        "0 0 1",
        (-1.5707963267949, 1.5707963267949, 39.0),
    ),
    (
        "zarm_r4_joint",
        "revolute",
        "zarm_r3_link",
        "zarm_r4_link",
        "0.0200000000000024 0 -0.2837",
        "0 0 0",
        "0 1 0",
        (-2.61799387799149, 0.0, 50.0),
    ),
    (
        "zarm_r5_joint",
        "revolute",
        "zarm_r4_link",
        "zarm_r5_link",
        "-0.0200000000000001 0 -0.127037274261587",
        "0 0 0",
        "0 0 1",
        (-1.5707963267949, 1.5707963267949, 12.0),
    ),
    (
        "zarm_r6_joint",
        "revolute",
        "zarm_r5_link",
        "zarm_r6_link",
        "0 0 -0.106462725738415",
        "0 0 0",
        "1 0 0",
        (-0.698131700797732, 1.30899693899575, 12.0),
    ),
    (
        "zarm_r7_joint",
        "revolute",
        "zarm_r6_link",
        "zarm_r7_link",
        "0 0 -0.0209999999999999",
        "0 0 0",
        "0 1 0",
        (-0.698131700797732, 0.698131700797732, 12.0),
    ),
    ("zarm_r7_end_effector_joint", "fixed", "zarm_r7_link", "zarm_r7_end_effector", "0 0.03 -0.17", "0 0 0"),
    (
        "zhead_1_joint",
        "revolute",
        "base_link",
        "zhead_1_link",
        "-0.018499853 0.0 0.6014",
        "0 0 0",
        "0 0 1",
        (-1.5707963267949, 1.5707963267949, 1.5),
    ),
    (
        "zhead_2_joint",
        "revolute",
        "zhead_1_link",
        "zhead_2_link",
        "0 0 0",
        "0 0 0",
        "0 1 0",
        (-0.523598775598299, 0.523598775598299, 12.0),
    ),
    (
        "camera",
        "fixed",
        "zhead_2_link",
        "camera",
        "0.0967509784707853 0.0175003248712456 0.125953265112721",
        "0 0.488692190558413 0",
    ),
    (
        "camera_base",
        "fixed",
        "zhead_2_link",
        "camera_base",
        "0.0828919080642966 0 0.119165137551254",
        "0 0.488692190558416 0",
    ),
    (
        "radar",
        "fixed",
        "zhead_2_link",
        "radar",
        "0.0217799337881943 0 0.105417258037133",
        "0 0.229686043245049 0",
    ),
]

# Foot sole box in the ankle-roll link frame: spans the reference toe/heel/side contact points in x and y,
# bottom face on the sole plane.
FOOT_X = (-0.073164, 0.17084)
FOOT_HALF_Y = 0.04773
FOOT_SOLE_Z = -0.0595
FOOT_THICKNESS = 0.03


def _foot_box() -> tuple[str, str, str]:
    length = FOOT_X[1] - FOOT_X[0]
    cx = 0.5 * (FOOT_X[0] + FOOT_X[1])
    cz = FOOT_SOLE_Z + 0.5 * FOOT_THICKNESS
    return ("box", f"{cx:.6f} 0 {cz:.6f}", f"{length:.6f} {2 * FOOT_HALF_Y:.6f} {FOOT_THICKNESS:.6f}")


# Collision primitives per link: (kind, origin xyz, size). Kind "box": size = "sx sy sz";
# "cylinder": size = "radius length" along the link's z; "sphere": size = "radius".
# Limb cylinders stop short of the joints so that neighbouring links do not overlap at the zero pose.
COLLISIONS: dict[str, list[tuple[str, str, str]]] = {
    "base_link": [("box", "-0.02 0 0.2", "0.2 0.26 0.46")],
    "leg_l3_link": [("cylinder", "0 0.01 -0.15", "0.055 0.17")],
    "leg_r3_link": [("cylinder", "0 -0.01 -0.15", "0.055 0.17")],
    "leg_l4_link": [("cylinder", "0.005 0 -0.17", "0.045 0.24")],
    "leg_r4_link": [("cylinder", "0.005 0 -0.17", "0.045 0.24")],
    "leg_l6_link": [_foot_box()],
    "leg_r6_link": [_foot_box()],
    "zarm_l3_link": [("cylinder", "0.005 0 -0.16", "0.045 0.17")],
    "zarm_r3_link": [("cylinder", "0.005 0 -0.16", "0.045 0.17")],
    "zarm_l5_link": [("cylinder", "0 0 -0.06", "0.035 0.09")],
    "zarm_r5_link": [("cylinder", "0 0 -0.06", "0.035 0.09")],
    "zarm_l7_link": [("box", "0 -0.01 -0.1", "0.05 0.08 0.14")],
    "zarm_r7_link": [("box", "0 0.01 -0.1", "0.05 0.08 0.14")],
    "zhead_2_link": [("sphere", "0.02 0 0.11", "0.1")],
}

MUJOCO_COMPILER = (
    '<compiler discardvisual="true" fusestatic="false" balanceinertia="true"'
    ' strippath="false" angle="radian"/>'
)


def _velocity(joint: str) -> float:
    group, side_index = joint.removesuffix("_joint").rsplit("_", 1)
    return VELOCITY[f"{group}_{side_index[-1]}"]


def _geometry(kind: str, size: str) -> str:
    if kind == "box":
        return f'<box size="{size}"/>'
    if kind == "cylinder":
        radius, length = size.split()
        return f'<cylinder radius="{radius}" length="{length}"/>'
    if kind == "sphere":
        return f'<sphere radius="{size}"/>'
    raise ValueError(f"unknown collision kind {kind!r}")


def render() -> str:
    """Returns the URDF text."""
    out = [
        '<?xml version="1.0" encoding="utf-8"?>',
        "<!-- Generated by generate.py: edit that file, not this one. Figures: see README.md. -->",
        '<robot name="kuavo_s45">',
        "  <mujoco>",
        f"    {MUJOCO_COMPILER}",
        "  </mujoco>",
    ]
    for name, inertial in LINKS:
        collisions = COLLISIONS.get(name, [])
        if inertial is None and not collisions:
            out.append(f'  <link name="{name}"/>')
            continue
        out.append(f'  <link name="{name}">')
        if inertial is not None:
            mass, com, (ixx, ixy, ixz, iyy, iyz, izz) = inertial
            out += [
                "    <inertial>",
                f'      <origin xyz="{com}" rpy="0 0 0"/>',
                f'      <mass value="{mass!r}"/>',
                f'      <inertia ixx="{ixx!r}" ixy="{ixy!r}" ixz="{ixz!r}"'
                f' iyy="{iyy!r}" iyz="{iyz!r}" izz="{izz!r}"/>',
                "    </inertial>",
            ]
        for kind, xyz, size in collisions:
            out += [
                "    <collision>",
                f'      <origin xyz="{xyz}" rpy="0 0 0"/>',
                f"      <geometry>{_geometry(kind, size)}</geometry>",
                "    </collision>",
            ]
        out.append("  </link>")
    for joint in JOINTS:
        name, kind, parent, child, xyz, rpy = joint[:6]
        out += [
            f'  <joint name="{name}" type="{kind}">',
            f'    <origin xyz="{xyz}" rpy="{rpy}"/>',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
        ]
        if kind != "fixed":
            axis, (lower, upper, effort) = joint[6:]
            out += [
                f'    <axis xyz="{axis}"/>',
                f'    <limit lower="{lower!r}" upper="{upper!r}" effort="{effort!r}"'
                f' velocity="{_velocity(name)!r}"/>',
            ]
        out.append("  </joint>")
    out.append("</robot>")
    return "\n".join(out) + "\n"


def main() -> None:
    """Writes the URDF next to this script."""
    OUTPUT.write_text(render(), encoding="utf-8")


if __name__ == "__main__":
    main()
