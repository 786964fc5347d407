#!/usr/bin/env python3
"""Visual sanity check of models/body/open-body.npz (numpy z-buffer rasteriser + Pillow PNG).

    pip install pillow   # only this check needs it; the converter does not
    python3 scripts/open_body/render_check.py --model models/body/open-body.npz \
        --out /tmp/open_body_renders

Writes front (camera on +Z, so the body's left, +X, is on the image right) and side (camera on
+X, looking at the body's left side; the body faces image left) views of the template and a few
presets in T-pose at a common scale.  The body's left half (+X) is tinted red, joints are drawn
as yellow dots and COCO keypoints as cyan dots, so handedness can be checked at a glance.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

PX_PER_M = 260


def load(path):
    d = np.load(path)
    meta = json.loads(bytes(d["metadata_json"]).decode("utf-8"))
    return d, meta


def shaped(d, beta):
    return d["v_template"].astype(np.float64) + d["shapedirs"].astype(np.float64) @ beta


def rasterise(v, f, colors, view, size, origin):
    """Orthographic z-buffer render.  view: 'front' (camera +Z) or 'side' (camera +X)."""
    w, h = size
    if view == "front":
        sx, sy, depth = v[:, 0], v[:, 1], v[:, 2]  # image right = +X
    else:
        sx, sy, depth = -v[:, 2], v[:, 1], v[:, 0]  # camera on +X: image right = -Z
    px = (sx - origin[0]) * PX_PER_M + w / 2
    py = h - 20 - (sy - origin[1]) * PX_PER_M
    zbuf = np.full((h, w), -np.inf)
    img = np.full((h, w, 3), 40.0)
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    cam = np.array([0, 0, 1.0]) if view == "front" else np.array([1.0, 0, 0])
    light = np.array([0.3, 0.5, 1.0]) if view == "front" else np.array([1.0, 0.5, 0.3])
    light /= np.linalg.norm(light)
    facing = n @ cam > 0  # back-face culling (faces are CCW from outside)
    shade = 0.25 + 0.75 * np.clip(n @ light, 0, 1)
    for t in np.flatnonzero(facing):
        i0, i1, i2 = f[t]
        xs = np.array([px[i0], px[i1], px[i2]])
        ys = np.array([py[i0], py[i1], py[i2]])
        x0, x1 = max(int(np.floor(xs.min())), 0), min(int(np.ceil(xs.max())), w - 1)
        y0, y1 = max(int(np.floor(ys.min())), 0), min(int(np.ceil(ys.max())), h - 1)
        if x1 < x0 or y1 < y0:
            continue
        gx, gy = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
        den = (ys[1] - ys[2]) * (xs[0] - xs[2]) + (xs[2] - xs[1]) * (ys[0] - ys[2])
        if abs(den) < 1e-12:
            continue
        a = ((ys[1] - ys[2]) * (gx - xs[2]) + (xs[2] - xs[1]) * (gy - ys[2])) / den
        b = ((ys[2] - ys[0]) * (gx - xs[2]) + (xs[0] - xs[2]) * (gy - ys[2])) / den
        c = 1 - a - b
        inside = (a >= 0) & (b >= 0) & (c >= 0)
        if not inside.any():
            continue
        z = a * depth[i0] + b * depth[i1] + c * depth[i2]
        sub = zbuf[y0:y1 + 1, x0:x1 + 1]
        upd = inside & (z > sub)
        sub[upd] = z[upd]
        img[y0:y1 + 1, x0:x1 + 1][upd] = colors[t] * shade[t]
    return img, (px, py)


def rodrigues(r):
    r = np.asarray(r, dtype=np.float64)
    a = np.linalg.norm(r)
    if a < 1e-12:
        return np.eye(3)
    k = r / a
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def lbs(d, v, pose):
    """Plain SMPL-style LBS (no pose correctives); pose: {joint index: axis-angle}."""
    parents = d["kintree_table"][0]
    J = d["J_regressor"].astype(np.float64) @ v
    G = np.zeros((24, 4, 4))
    for j in range(24):
        T = np.eye(4)
        T[:3, :3] = rodrigues(pose.get(j, np.zeros(3)))
        T[:3, 3] = J[j] - (J[parents[j]] if parents[j] >= 0 else 0)
        G[j] = T if parents[j] < 0 else G[parents[j]] @ T
    A = G.copy()
    A[:, :3, 3] -= np.einsum("kij,kj->ki", G[:, :3, :3], J)
    W = d["weights"].astype(np.float64)
    T = np.einsum("vk,kij->vij", W, A)
    return np.einsum("vij,vj->vi", T[:, :3, :3], v) + T[:, :3, 3], G[:, :3, 3]


# a walking / waving test pose (joint index: axis-angle, radians)
TEST_POSE = {
    1: [-0.6, 0, 0], 4: [1.0, 0, 0], 2: [0.4, 0, 0], 5: [0.3, 0, 0],
    16: [0, 0, -1.1], 18: [0, -1.2, 0], 17: [0, 0, -0.3], 19: [0, 1.4, 0], 15: [0, 0.5, 0],
    3: [0.15, 0, 0],
}


def dots(img, pts2d, color, r=3):
    h, w, _ = img.shape
    for x, y in zip(*pts2d):
        xi, yi = int(round(x)), int(round(y))
        img[max(yi - r, 0):min(yi + r + 1, h), max(xi - r, 0):min(xi + r + 1, w)] = color


def render_body(d, v, view, size, origin, joints=None, kps=None):
    f = d["f"].astype(np.int64)
    cent = v[f].mean(1)
    colors = np.where((cent[:, 0] > 0)[:, None], [235.0, 150, 140], [200.0, 200, 210])
    img, _ = rasterise(v, f, colors, view, size, origin)
    for pts, col in ((joints, [255, 230, 0]), (kps, [0, 230, 255])):
        if pts is None:
            continue
        _, (px, py) = rasterise(pts, np.zeros((0, 3), np.int64), np.zeros((0, 3)), view, size, origin)
        dots(img, (px, py), col)
    return img


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="models/body/open-body.npz")
    ap.add_argument("--out", default="/tmp/open_body_renders")
    ap.add_argument("--presets", default="infant_1y,girl_6y,adult_female,adult_male,elder_male")
    args = ap.parse_args()
    from PIL import Image  # only this check needs Pillow

    d, meta = load(args.model)
    os.makedirs(args.out, exist_ok=True)
    names = meta["preset_names"]
    nb = d["shapedirs"].shape[2]
    bodies = [("template", np.zeros(nb))]
    for p in args.presets.split(","):
        bodies.append((p, d["preset_betas"][names.index(p)].astype(np.float64)))
    J = d["J_regressor"].astype(np.float64)
    K = d["keypoint_regressor"].astype(np.float64)
    panels = {"front": [], "side": []}
    for name, beta in bodies:
        v = shaped(d, beta)
        origin = (0.0, v[:, 1].min())
        for view, size in (("front", (560, 560)), ("side", (260, 560))):
            img = render_body(d, v, view, size, origin, joints=J @ v, kps=K @ v)
            Image.fromarray(img.clip(0, 255).astype(np.uint8)).save(
                os.path.join(args.out, f"{name}_{view}.png"))
            panels[view].append(img)
        print(f"{name}: height {v[:, 1].max() - v[:, 1].min():.3f} m, left hand x "
              f"{(J @ v)[22, 0]:+.3f}, nose z {(K @ v)[0, 2] - v[:, 2].mean():+.3f} (rel.)")
    for name, beta in bodies[:1] + bodies[2:3] + bodies[4:5]:
        v0 = shaped(d, beta)
        v, jp = lbs(d, v0, TEST_POSE)
        origin = (0.0, v0[:, 1].min())
        for view, size in (("front", (560, 560)), ("side", (400, 560))):
            img = render_body(d, v, view, size, origin, joints=jp, kps=K @ v)
            Image.fromarray(img.clip(0, 255).astype(np.uint8)).save(
                os.path.join(args.out, f"posed_{name}_{view}.png"))
            panels["posed_" + view] = panels.get("posed_" + view, []) + [img]
    for view, imgs in panels.items():
        sheet = np.concatenate(imgs, axis=1)
        Image.fromarray(sheet.clip(0, 255).astype(np.uint8)).save(
            os.path.join(args.out, f"sheet_{view}.png"))
    print("wrote", args.out)


if __name__ == "__main__":
    main()
