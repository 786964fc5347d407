#!/usr/bin/env python3
"""Converts DeepMimic's motion-capture clips into the body model's joint rotations.

The clips come with the pybullet wheel (pybullet_data/data/motions/, DeepMimic, Peng et al.
2018, distributed with Bullet under the zlib licence). Each frame is
  [duration, root position (3), root rotation (w,x,y,z), chest, neck, right hip (quaternions),
   right knee (angle), right ankle, right shoulder (quaternions), right elbow (angle),
   left hip, left knee, left ankle, left shoulder, left elbow]
for a humanoid whose rest pose stands upright with the arms hanging, y up, facing +x, its right
side towards +z. The body model (SMPL layout) rests in a T-pose facing +z with its left side
towards +x. Written out: per frame the root position in the body model's world axes (metres of
the DeepMimic humanoid, whose hip-to-ankle leg is LEG_M long) and 24 axis-angle rotations, the
first being the global orientation.

Retargeting, joint by joint (C maps DeepMimic axes to the body model's: x -> z, y -> y, z -> -x):
  * root, hips, knees, ankles: C R C^T (the rest directions agree);
  * chest: split in three equal rotations about its axis over spine1, spine2, spine3;
  * neck: split in two over neck and head;
  * shoulders: C R C^T A, where A lowers the T-pose arm to hanging (so the rest pose maps to the
    rest pose); elbows: A^-1 C R C^T A; collars, wrists, hands and toes stay at rest.

Usage: python3 deepmimic_to_smpl.py --wheel pybullet-3.2.7-...whl --out assets/motions
(without --wheel it runs `pip download --no-deps pybullet==3.2.7` into a temporary folder).
Python and numpy only; the product reads the JSON it writes and never runs this.
"""

import argparse
import hashlib
import json
import math
import pathlib
import subprocess
import sys
import tempfile
import zipfile

import numpy as np

# DeepMimic's humanoid at the scale pybullet loads it (0.25 of the URDF): thigh 0.4215 m, shin
# 0.4099 m.
LEG_M = 0.25 * (1.686184 + 1.639480)

# The clips kept, by what they show, and the name each gets.
CLIPS = {
    "walk": "humanoid3d_walk.txt",
    "run": "humanoid3d_run.txt",
    "jump": "humanoid3d_jump.txt",
    "turn_left": "walker/turn_left1.txt",
    "turn_right": "walker/turn_right0.txt",
    "spin": "humanoid3d_spin.txt",
    "dance_a": "humanoid3d_dance_a.txt",
    "dance_b": "humanoid3d_dance_b.txt",
}

C = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])


def quat_matrix(w, x, y, z):
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rot_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def axis_angle(r):
    """The rotation vector of a rotation matrix, robust near 0 and pi."""
    cos = max(-1.0, min(1.0, (np.trace(r) - 1.0) / 2.0))
    angle = math.acos(cos)
    if angle < 1e-8:
        return np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2.0
    if math.pi - angle < 1e-4:
        # Near a half turn the axis is the column of (R + I) / 2 with the largest diagonal.
        b = (r + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(b)))
        axis = b[:, k] / math.sqrt(max(b[k, k], 1e-12))
        return axis / np.linalg.norm(axis) * angle
    axis = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / (2.0 * math.sin(angle))
    return axis * angle


def convert_frame(values):
    """One DeepMimic frame -> (root position, 24 x 3 axis-angle) in the body model's axes."""
    v = list(values)
    at = 1
    position = C @ np.array(v[at : at + 3])
    at += 3

    def quat():
        nonlocal at
        q = quat_matrix(*v[at : at + 4])
        at += 4
        return C @ q @ C.T

    def hinge():
        nonlocal at
        angle = v[at]
        at += 1
        return C @ rot_z(angle) @ C.T

    root, chest, neck = quat(), quat(), quat()
    r_hip, r_knee, r_ankle, r_shoulder, r_elbow = quat(), hinge(), quat(), quat(), hinge()
    l_hip, l_knee, l_ankle, l_shoulder, l_elbow = quat(), hinge(), quat(), quat(), hinge()
    assert at == 44, at

    # The T-pose's arms lowered to hanging: the left arm (+x) to -y, the right (-x) to -y.
    lower_left, lower_right = rot_z(-math.pi / 2), rot_z(math.pi / 2)
    pose = np.zeros((24, 3))
    pose[0] = axis_angle(root)
    for j in (3, 6, 9):
        pose[j] = axis_angle(chest) / 3.0
    for j in (12, 15):
        pose[j] = axis_angle(neck) / 2.0
    pose[1], pose[2] = axis_angle(l_hip), axis_angle(r_hip)
    pose[4], pose[5] = axis_angle(l_knee), axis_angle(r_knee)
    pose[7], pose[8] = axis_angle(l_ankle), axis_angle(r_ankle)
    pose[16] = axis_angle(l_shoulder @ lower_left)
    pose[17] = axis_angle(r_shoulder @ lower_right)
    pose[18] = axis_angle(lower_left.T @ l_elbow @ lower_left)
    pose[19] = axis_angle(lower_right.T @ r_elbow @ lower_right)
    return position, pose


def fetch_wheel(folder):
    subprocess.run(
        [sys.executable, "-m", "pip", "download", "--no-deps", "pybullet==3.2.7", "-d", folder],
        check=True,
    )
    return next(pathlib.Path(folder).glob("pybullet-3.2.7-*.whl"))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wheel", type=pathlib.Path)
    parser.add_argument("--out", type=pathlib.Path, required=True)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        wheel = args.wheel or fetch_wheel(tmp)
        digest = hashlib.sha256(wheel.read_bytes()).hexdigest()
        args.out.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(wheel) as archive:
            for name, member in CLIPS.items():
                clip = json.loads(archive.read(f"pybullet_data/data/motions/{member}"))
                frames = clip["Frames"]
                times, t = [], 0.0
                for f in frames:
                    times.append(round(t, 5))
                    t += f[0]
                converted = [convert_frame(f) for f in frames]
                out = {
                    "format": "mocap-motion-clip",
                    "version": 1,
                    "name": name,
                    "source": f"pybullet 3.2.7 wheel (sha256 {digest}), pybullet_data/data/motions/{member}",
                    "licence": "DeepMimic motion data as distributed with Bullet Physics (zlib licence)",
                    "leg_m": LEG_M,
                    "loop": clip.get("Loop", "none") == "wrap",
                    "times_s": times,
                    "root_m": [[round(float(x), 4) for x in p] for p, _ in converted],
                    "pose": [[round(float(x), 4) for x in q.reshape(-1)] for _, q in converted],
                }
                path = args.out / f"{name}.json"
                path.write_text(json.dumps(out, separators=(",", ":")) + "\n")
                print(f"{path}: {len(frames)} frames, {t:.2f} s")


if __name__ == "__main__":
    main()
