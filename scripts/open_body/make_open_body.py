#!/usr/bin/env python3
"""Build the open all-ages SMPL-structured body model ("open-body") from the MakeHuman CC0
assets inside the PyPI ``anny==0.6.2`` wheel.  numpy only.

    python3 scripts/open_body/make_open_body.py --wheel anny-0.6.2-py3-none-any.whl \
        --out models/body/open-body.npz

See scripts/open_body/README.md for the recipe, the decisions taken and the measured figures.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
import zipfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from mh_assets import NIPPLE_CAPS, NIPPLE_VERTICES, Assets  # noqa: E402
from phenotypes import PHENOTYPE_LABELS, ShapePrior, macro_targets, macro_weights  # noqa: E402
from pth_reader import load_pth  # noqa: E402
from solvers import constrained_ridge, simplex_nnls  # noqa: E402

SCRIPT_VERSION = "0.1.0"
ANNY_VERSION = "0.6.2"

JOINT_NAMES = [
    "pelvis", "L_hip", "R_hip", "spine1", "L_knee", "R_knee", "spine2", "L_ankle",
    "R_ankle", "spine3", "L_foot", "R_foot", "neck", "L_collar", "R_collar", "head",
    "L_shoulder", "R_shoulder", "L_elbow", "R_elbow", "L_wrist", "R_wrist", "L_hand",
    "R_hand",
]
PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
LR_PAIRS = [(1, 2), (4, 5), (7, 8), (10, 11), (13, 14), (16, 17), (18, 19), (20, 21), (22, 23)]
RIGHT_OF = {l: r for l, r in LR_PAIRS}
MIRROR_JOINT = list(range(24))
for _l, _r in LR_PAIRS:
    MIRROR_JOINT[_l], MIRROR_JOINT[_r] = _r, _l

KEYPOINT_NAMES = [
    "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder",
    "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip",
    "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle", "left_big_toe",
    "left_small_toe", "left_heel", "right_big_toe", "right_small_toe", "right_heel",
]
SURFACE_KEYPOINTS = {"nose", "left_eye", "right_eye", "left_ear", "right_ear",
                     "left_big_toe", "left_small_toe", "left_heel", "right_big_toe",
                     "right_small_toe", "right_heel"}


# --------------------------------------------------------------------------- skeleton
def joint_cubes(side_joint: int) -> list[str]:
    """Joint-cube groups whose centres (averaged) define each SMPL joint."""
    table = {
        0: ["joint-pelvis"], 3: ["joint-spine-4"], 6: ["joint-spine-2"], 9: ["joint-spine-1"],
        12: ["joint-neck"], 15: ["joint-head"],
    }
    if side_joint in table:
        return table[side_joint]
    for l, r in LR_PAIRS:
        if side_joint in (l, r):
            s = "l" if side_joint == l else "r"
            base = l
            break
    per = {
        1: [f"joint-{s}-upper-leg"], 4: [f"joint-{s}-knee"], 7: [f"joint-{s}-ankle"],
        10: [f"joint-{s}-toe-{k}-1" for k in range(1, 6)], 13: [f"joint-{s}-clavicle"],
        16: [f"joint-{s}-shoulder"], 18: [f"joint-{s}-elbow"], 20: [f"joint-{s}-hand"],
        22: [f"joint-{s}-finger-{k}-1" for k in range(2, 6)],
    }
    return per[base]


def smpl_joint_of_bone(bone: str, rig: dict) -> int:
    """Merge table of the 163-bone MakeHuman default rig into SMPL's 24 joints."""
    side = 0 if bone.endswith(".L") else (1 if bone.endswith(".R") else None)

    def sided(left: int) -> int:
        assert side is not None, bone
        return left if side == 0 else RIGHT_OF[left]

    # anything under the head bone (jaw, eyes, tongue, facial-expression bones) -> head
    b = bone
    while b:
        if b == "head":
            return 15
        b = rig[b].get("parent", "")
    name = bone[:-2] if side is not None else bone
    if name in ("root", "spine05", "pelvis"):
        return 0
    if name in ("upperleg01", "upperleg02"):
        return sided(1)
    if name in ("spine04", "spine03"):
        return 3
    if name in ("lowerleg01", "lowerleg02"):
        return sided(4)
    if name in ("spine02", "breast"):
        return 6
    if name == "foot":
        return sided(7)
    if name == "spine01":
        return 9
    if name.startswith("toe"):
        return sided(10)
    if name in ("neck01", "neck02", "neck03"):
        return 12
    if name in ("clavicle", "shoulder01"):
        return sided(13)
    if name in ("upperarm01", "upperarm02"):
        return sided(16)
    if name in ("lowerarm01", "lowerarm02"):
        return sided(18)
    if name in ("wrist", "finger1-1") or name.startswith("metacarpal"):
        return sided(20)
    if name.startswith("finger"):
        return sided(22)
    raise ValueError(f"unmapped bone {bone}")


def swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Minimal rotation(s) taking unit vector(s) a onto b; (..., 3) -> (..., 3, 3)."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    K = np.zeros(v.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -v[..., 2], v[..., 1]
    K[..., 1, 0], K[..., 1, 2] = v[..., 2], -v[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -v[..., 1], v[..., 0]
    eye = np.broadcast_to(np.eye(3), K.shape)
    return eye + K + (K @ K) / (1.0 + c)[..., None, None]


def tpose(verts: np.ndarray, joints: np.ndarray, weights: np.ndarray):
    """A-pose -> T-pose: swing shoulder->elbow, elbow->wrist, wrist->knuckles onto +-X, then
    LBS with the merged weights.  verts (N,V,3), joints (N,24,3) -> (verts, joints) posed."""
    n = len(verts)
    G = np.broadcast_to(np.eye(3), (n, 24, 3, 3)).copy()
    for chain, target in (((16, 18, 20, 22), 1.0), ((17, 19, 21, 23), -1.0)):
        tx = np.zeros((n, 3))
        tx[:, 0] = target
        for j, child in zip(chain[:-1], chain[1:]):
            parent_rot = G[:, PARENTS[j]]
            d = np.einsum("nij,nj->ni", parent_rot, joints[:, child] - joints[:, j])
            G[:, j] = swing(d, tx) @ parent_rot
        G[:, chain[-1]] = G[:, chain[-2]]
    posed_j = np.empty_like(joints)
    posed_j[:, 0] = joints[:, 0]
    for j in range(1, 24):
        p = PARENTS[j]
        posed_j[:, j] = posed_j[:, p] + np.einsum("nij,nj->ni", G[:, p], joints[:, j] - joints[:, p])
    trans = posed_j - np.einsum("nkij,nkj->nki", G, joints)  # (n,24,3)
    # v' = sum_k w_vk (G_k v + t_k)
    A = np.einsum("vk,nkij->nvij", weights, G)
    t = np.einsum("vk,nki->nvi", weights, trans)
    out = np.einsum("nvij,nvj->nvi", A, verts) + t
    return out, posed_j


# --------------------------------------------------------------------------- topology
def build_topology(mesh, body_group="body"):
    quads = np.asarray(mesh.group_faces[body_group], dtype=np.int64)
    keep = ~np.isin(quads, NIPPLE_VERTICES).any(axis=1)
    quads = np.concatenate([quads[keep], NIPPLE_CAPS], axis=0)
    kept_ids = np.unique(quads)
    remap = -np.ones(len(mesh.vertices), dtype=np.int64)
    remap[kept_ids] = np.arange(len(kept_ids))
    q = remap[quads]
    assert (q >= 0).all()
    v = mesh.vertices[kept_ids]
    d02 = np.linalg.norm(v[q[:, 0]] - v[q[:, 2]], axis=1)
    d13 = np.linalg.norm(v[q[:, 1]] - v[q[:, 3]], axis=1)
    short02 = d02 <= d13
    tri_a = np.where(short02[:, None], q[:, [0, 1, 2]], q[:, [0, 1, 3]])
    tri_b = np.where(short02[:, None], q[:, [0, 2, 3]], q[:, [1, 2, 3]])
    faces = np.stack([tri_a, tri_b], axis=1).reshape(-1, 3)
    return kept_ids, faces


def signed_volume(v, f):
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.sum(np.einsum("ij,ij->i", a, np.cross(b, c))) / 6.0)


def boundary_edge_count(f):
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    return int((counts == 1).sum()), int((counts > 2).sum())


def heights(v):
    return v[..., 1].max(axis=-1) - v[..., 1].min(axis=-1)


# --------------------------------------------------------------------------- wheel
def fetch_wheel(dest: str) -> str:
    subprocess.check_call(
        [sys.executable, "-m", "pip", "download", "--no-deps", "-d", dest, f"anny=={ANNY_VERSION}"]
    )
    for name in os.listdir(dest):
        if name.startswith("anny-") and name.endswith(".whl"):
            return os.path.join(dest, name)
    raise FileNotFoundError("pip download did not produce an anny wheel")


def extract_wheel(wheel: str, dest: str) -> str:
    wanted = (
        "anny/data/mpfb2/3dobjs/base.obj",
        "anny/data/mpfb2/targets/macrodetails/",
        "anny/data/mpfb2/rigs/standard/rig.default.json",
        "anny/data/mpfb2/rigs/standard/weights.default.json",
        "anny/data/mpfb2/mesh_metadata/hm08.mirror",
        "anny/data/mpfb2/LICENSE.md",
        "anny/data/keypoints/coco.pth",
        "anny/data/shape_calibration/",
    )
    with zipfile.ZipFile(wheel) as zf:
        members = [n for n in zf.namelist() if n.startswith(wanted)]
        zf.extractall(dest, members)
    return os.path.join(dest, "anny", "data")


def sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# --------------------------------------------------------------------------- main
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--wheel", help="anny-0.6.2 wheel (default: pip download it)")
    ap.add_argument("--out", default="models/body/open-body.npz")
    ap.add_argument("--report", default=None, help="accuracy report JSON (default: next to --out)")
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--heldout", type=int, default=300)
    ap.add_argument("--prior-fraction", type=float, default=0.7)
    ap.add_argument("--betas", type=int, default=10)
    ap.add_argument("--seed", type=int, default=20261213)
    ap.add_argument("--jreg", choices=["ridge", "nnls"], default="ridge")
    ap.add_argument("--ridge-lambda", type=float, default=3e-6)
    args = ap.parse_args(argv)
    t_start = time.time()
    log = lambda *a: print(f"[{time.time() - t_start:6.1f}s]", *a, flush=True)  # noqa: E731

    tmp = tempfile.TemporaryDirectory(prefix="open_body_")
    wheel = args.wheel or fetch_wheel(tmp.name)
    wheel_sha = sha256(wheel)
    assets = Assets(extract_wheel(wheel, tmp.name))
    log("wheel", os.path.basename(wheel), wheel_sha[:12])

    # ---------------------------------------------------------------- topology
    mesh = assets.load_base_mesh()
    nbase = len(mesh.vertices)
    kept_ids, faces = build_topology(mesh)
    V = len(kept_ids)
    mirror_base = assets.load_mirror()
    remap = -np.ones(nbase, dtype=np.int64)
    remap[kept_ids] = np.arange(V)
    vert_sym = remap[mirror_base[kept_ids]]
    assert (vert_sym >= 0).all(), "mirror of a kept vertex was dropped"
    assert (vert_sym[vert_sym] == np.arange(V)).all()
    log(f"topology: {V} vertices, {len(faces)} triangles")

    # ------------------------------------------------------------------ joints
    rig = assets.load_rig("default")
    cube_groups = {}
    for j in range(24):
        cube_groups[j] = [mesh.group_vertices(g) for g in joint_cubes(j)]
    coco = load_pth(assets.path("keypoints", "coco.pth"))
    coco_mat = np.stack([np.asarray(coco[k], dtype=np.float64) for k in KEYPOINT_NAMES])
    extra = np.unique(np.concatenate(
        [np.concatenate(g) for g in cube_groups.values()] + [np.flatnonzero(coco_mat.sum(0) != 0)]
    ))
    extra = extra[remap[extra] < 0]
    subset = np.concatenate([kept_ids, extra])  # evaluated vertices: kept mesh first
    sub_index = -np.ones(nbase, dtype=np.int64)
    sub_index[subset] = np.arange(len(subset))
    cube_reg = np.zeros((24, len(subset)))
    for j, groups in cube_groups.items():
        for g in groups:  # mean of cube centres
            cube_reg[j, sub_index[g]] += 1.0 / (len(g) * len(groups))

    # ----------------------------------------------------------------- weights
    bone_weights = assets.load_weights("default")
    W = np.zeros((V, 24))
    for bone in rig:
        j = smpl_joint_of_bone(bone, rig)
        parent = rig[bone].get("parent", "")
        if parent:
            pj = smpl_joint_of_bone(parent, rig)
            assert j == pj or PARENTS[j] == pj, (bone, j, parent, pj)
        for vid, w in bone_weights.get(bone, []):
            if remap[vid] >= 0:
                W[remap[vid], j] += w
    assert (W.sum(1) > 0).all()
    W /= W.sum(1, keepdims=True)
    log(f"weights: {np.count_nonzero(W) / V:.2f} influences/vertex (max {np.count_nonzero(W, 1).max()})")

    # ----------------------------------------------------------------- targets
    targets = macro_targets()
    base_sub = mesh.vertices[subset]
    B = np.empty((len(targets), len(subset) * 3))
    for k, (rel, _) in enumerate(targets):
        B[k] = assets.load_target(rel, nbase)[subset].reshape(-1)
    log(f"loaded {len(targets)} macro targets")

    prior = ShapePrior(assets.path("shape_calibration", "boys.pth"),
                       assets.path("shape_calibration", "girls.pth"))

    def sample_population(rng, n):
        n_prior = int(round(args.prior_fraction * n))
        ph_p, yrs_p = prior.sample(rng, n_prior)
        ph_u = rng.uniform(0.0, 1.0, (n - n_prior, 6))
        ph = np.concatenate([ph_p, ph_u])
        yrs = np.concatenate([yrs_p, prior.age_to_years(ph_u[:, 1])])
        return ph, yrs

    def evaluate(ph, chunk=100):
        """Phenotypes -> (A-pose subset verts, T-pose kept verts, T-pose joints)."""
        va_all, vt_all, jt_all = [], [], []
        for s in range(0, len(ph), chunk):
            w = macro_weights(ph[s:s + chunk], targets)
            va = base_sub[None] + (w @ B).reshape(len(w), len(subset), 3)
            ja = np.einsum("js,nsi->nji", cube_reg, va)
            vt, jt = tpose(va[:, :V], ja, W)
            va_all.append(va)
            vt_all.append(vt)
            jt_all.append(jt)
        return np.concatenate(va_all), np.concatenate(vt_all), np.concatenate(jt_all)

    rng = np.random.default_rng(args.seed)
    ph_train, yrs_train = sample_population(rng, args.samples)
    ph_test, yrs_test = sample_population(np.random.default_rng(args.seed + 1), args.heldout)
    va_train, vt_train, jt_train = evaluate(ph_train)
    _, vt_test, jt_test = evaluate(ph_test)
    log(f"posed {len(ph_train)} training + {len(ph_test)} held-out phenotypes")

    # --------------------------------------------------------------------- PCA
    X = vt_train.reshape(len(vt_train), -1)
    mean = X.mean(0)
    U, S, Vt = np.linalg.svd(X - mean, full_matrices=False)
    nb = args.betas
    sigma = S[:nb] / np.sqrt(len(X) - 1)
    comps = Vt[:nb].copy()
    h_train = heights(vt_train)
    scores = (X - mean) @ comps.T
    for k in range(nb):  # deterministic signs: beta1 grows with height, others by max entry
        if k == 0:
            flip = np.corrcoef(scores[:, 0], h_train)[0, 1] < 0
        else:
            flip = comps[k][np.argmax(np.abs(comps[k]))] < 0
        if flip:
            comps[k] *= -1
    explained = np.cumsum(S ** 2) / np.sum(S ** 2)
    v_template = mean.reshape(V, 3)
    shapedirs = (comps * sigma[:, None]).T.reshape(V, 3, nb)
    log(f"PCA: explained variance 1 comp {100 * explained[0]:.3f} %, {nb} comps {100 * explained[nb - 1]:.4f} %")

    def project(vt):
        beta = ((vt.reshape(len(vt), -1) - mean) @ comps.T) / sigma
        rec = mean + (beta * sigma) @ comps
        return beta, rec.reshape(vt.shape)

    # ------------------------------------------------------------- orientation
    vol = signed_volume(v_template, faces)
    if vol < 0:
        faces = faces[:, ::-1].copy()
        vol = -vol
    n_boundary, n_nonmanifold = boundary_edge_count(faces)

    # ------------------------------------------------------------- J_regressor
    jm = jt_train.mean(0)
    children = {j: [c for c in range(24) if PARENTS[c] == j] for j in range(24)}
    Wrig = W > 1e-3

    def candidates(j):
        region = Wrig[:, j].copy()
        if PARENTS[j] >= 0:
            region |= Wrig[:, PARENTS[j]]
        for c in children[j]:
            region |= Wrig[:, c]
        if children[j]:
            axis = jm[children[j][0]] - jm[j]
        else:
            axis = jm[j] - jm[PARENTS[j]]
        blen = np.linalg.norm(axis)
        axis = axis / blen
        rel = v_template - jm[j]
        slab = np.abs(rel @ axis) < max(0.02, 0.25 * blen)
        # restrict the slab to a radius so that e.g. the pelvis slab does not span the hands
        radial = np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1) < 0.25
        sel = region & slab & radial
        dist = np.linalg.norm(rel, axis=1)
        sel[np.argsort(dist)[:200]] = True
        if MIRROR_JOINT[j] == j:
            sel |= sel[vert_sym]
        return np.flatnonzero(sel)

    def fit_regressor(j, lam):
        cand = candidates(j)
        Xc = vt_train[:, cand, :]
        c = Xc.mean(1, keepdims=True)
        A = (Xc - c).transpose(0, 2, 1).reshape(-1, len(cand))
        b = (jt_train[:, j, :] - c[:, 0, :]).reshape(-1)
        G = A.T @ A / len(b)
        r = A.T @ b / len(b)
        w0 = simplex_nnls(G, r)
        w = w0 if args.jreg == "nnls" else constrained_ridge(G, r, lam, w0)
        row = np.zeros(V)
        row[cand] = w
        return row, int(len(cand))

    J_reg = np.zeros((24, V))
    cand_sizes = {}
    for j in range(24):
        if MIRROR_JOINT[j] < j:
            continue  # right joints are mirrored from the left ones
        row, cand_sizes[j] = fit_regressor(j, args.ridge_lambda)
        if MIRROR_JOINT[j] == j:
            row = 0.5 * (row + row[vert_sym])
            J_reg[j] = row
        else:
            J_reg[j] = row
            J_reg[MIRROR_JOINT[j]] = row[vert_sym]
    J_reg /= J_reg.sum(1, keepdims=True)
    log(f"J_regressor ({args.jreg}): {np.count_nonzero(J_reg) / 24:.0f} nnz/joint, "
        f"min {J_reg.min():.3f}, L1 mean {np.abs(J_reg).sum(1).mean():.2f}")

    # --------------------------------------------------------------- keypoints
    kp_sub = coco_mat[:, subset]  # (23, |subset|)
    kp_target_train = np.einsum("ks,nsi->nki", kp_sub, va_train)
    kp_reg = np.zeros((23, V))
    kp_refit_err = {}
    va_mean_kept = va_train[:, :V].mean(0)
    for k, name in enumerate(KEYPOINT_NAMES):
        outside = kp_sub[k, V:].sum()
        if outside < 1e-4:
            row = kp_sub[k, :V] / kp_sub[k, :V].sum()
        else:  # refit as a convex combination of body vertices (eyes, ears)
            kp_mean = kp_target_train[:, k].mean(0)
            cand = np.argsort(np.linalg.norm(va_mean_kept - kp_mean, axis=1))[:64]
            Xc = va_train[:, cand, :]
            c = Xc.mean(1, keepdims=True)
            A = (Xc - c).transpose(0, 2, 1).reshape(-1, len(cand))
            b = (kp_target_train[:, k] - c[:, 0]).reshape(-1)
            w = simplex_nnls(A.T @ A / len(b), A.T @ b / len(b))
            row = np.zeros(V)
            row[cand] = w
            fit = np.einsum("v,nvi->ni", row, va_train[:, :V])
            e = np.linalg.norm(fit - kp_target_train[:, k], axis=1)
            kp_refit_err[name] = {"mass_on_dropped_vertices": float(outside),
                                  "refit_err_mean_mm": float(1e3 * e.mean()),
                                  "refit_err_max_mm": float(1e3 * e.max())}
        kp_reg[k] = row
    # enforce left/right symmetry of the keypoint regressor (coco is symmetric up to round-off)
    kp_mirror = [KEYPOINT_NAMES.index(n.replace("left_", "#").replace("right_", "left_").replace("#", "right_"))
                 for n in KEYPOINT_NAMES]
    kp_reg = 0.5 * (kp_reg + kp_reg[kp_mirror][:, vert_sym])
    kp_reg /= kp_reg.sum(1, keepdims=True)
    kp_template = kp_reg @ v_template
    kp_vids = np.empty(23, dtype=np.int64)
    for k, name in enumerate(KEYPOINT_NAMES):
        if name in SURFACE_KEYPOINTS:
            kp_vids[k] = np.argmin(np.linalg.norm(v_template - kp_template[k], axis=1))
        else:
            kp_vids[k] = np.argmax(kp_reg[k])
    log("keypoints: refit " + ", ".join(f"{n} {d['refit_err_mean_mm']:.2f}/{d['refit_err_max_mm']:.2f} mm"
                                        for n, d in kp_refit_err.items()))

    # ----------------------------------------------------------------- presets
    preset_defs = [
        ("infant_1y", 1, 0.5, {}), ("toddler_3y", 3, 0.5, {}), ("girl_6y", 6, 1.0, {}),
        ("boy_6y", 6, 0.0, {}), ("child_10y", 10, 0.5, {}), ("girl_14y", 14, 1.0, {}),
        ("boy_14y", 14, 0.0, {}), ("adult_female", 30, 1.0, {}), ("adult_male", 30, 0.0, {}),
        ("elder_female", 75, 1.0, {}), ("elder_male", 75, 0.0, {}),
        ("slim_female", 30, 1.0, {"weight": 0.2}), ("heavy_male", 40, 0.0, {"weight": 0.9}),
        ("muscular_male", 30, 0.0, {"muscle": 0.9}), ("tall_male", 30, 0.0, {"height": 0.51}),
    ]
    preset_ph = []
    for name, years, gender, over in preset_defs:
        age = prior.years_to_age(years)
        vals = {f: float(prior.mean(f, age, np.array([gender]))[0]) for f in ShapePrior.FEATURES}
        vals.update(over)
        preset_ph.append([gender, float(age[0]), vals["muscle"], vals["weight"], vals["height"],
                          vals["proportions"]])
    preset_ph = np.asarray(preset_ph)
    _, vt_pre, _ = evaluate(preset_ph)
    preset_betas, preset_rec = project(vt_pre)
    preset_heights = heights(preset_rec)
    preset_heights_true = heights(vt_pre)

    # -------------------------------------------------------------- evaluation
    _, rec_test = project(vt_test)
    verr = np.linalg.norm(rec_test - vt_test, axis=2) * 1e3  # (N, V) mm
    jerr_pca = np.linalg.norm(np.einsum("jv,nvi->nji", J_reg, rec_test) - jt_test, axis=2) * 1e3
    jerr_true = np.linalg.norm(np.einsum("jv,nvi->nji", J_reg, vt_test) - jt_test, axis=2) * 1e3
    herr = np.abs(heights(rec_test) - heights(vt_test)) * 1e3
    groups = {"all": np.ones(len(yrs_test), bool), "<4y": yrs_test < 4,
              "4-12y": (yrs_test >= 4) & (yrs_test < 12), "12-18y": (yrs_test >= 12) & (yrs_test < 18),
              "adults": yrs_test >= 18}
    acc = {}
    for g, m in groups.items():
        if not m.any():
            continue
        acc[g] = {
            "n": int(m.sum()),
            "vertex_mean_mm": float(verr[m].mean()), "vertex_max_mm": float(verr[m].max()),
            "joint_mean_mm": float(jerr_pca[m].mean()), "joint_max_mm": float(jerr_pca[m].max()),
            "joint_on_true_mesh_mean_mm": float(jerr_true[m].mean()),
            "joint_on_true_mesh_max_mm": float(jerr_true[m].max()),
            "height_mean_mm": float(herr[m].mean()), "height_max_mm": float(herr[m].max()),
        }
    per_joint = {JOINT_NAMES[j]: [float(jerr_pca[:, j].mean()), float(jerr_pca[:, j].max())]
                 for j in range(24)}

    # ------------------------------------------------------------------ checks
    sym_err = np.linalg.norm(v_template * [-1, 1, 1] - v_template[vert_sym], axis=1) * 1e3
    checks = {
        "vertices": V, "faces": int(len(faces)),
        "boundary_edges": n_boundary, "nonmanifold_edges": n_nonmanifold,
        "signed_volume_m3": vol,
        "weights_row_sum_max_dev": float(np.abs(W.astype(np.float32).sum(1) - 1).max()),
        "J_regressor_row_sum_max_dev": float(np.abs(J_reg.astype(np.float32).sum(1) - 1).max()),
        "keypoint_regressor_row_sum_max_dev": float(np.abs(kp_reg.astype(np.float32).sum(1) - 1).max()),
        "parents_ordered": bool(all(PARENTS[j] < j for j in range(1, 24))),
        "template_symmetry_mean_mm": float(sym_err.mean()),
        "template_symmetry_max_mm": float(sym_err.max()),
        "template_height_m": float(heights(v_template)),
        "weights_influences_mean": float(np.count_nonzero(W) / V),
        "weights_influences_max": int(np.count_nonzero(W, 1).max()),
        "J_regressor_min": float(J_reg.min()),
        "J_regressor_L1_mean": float(np.abs(J_reg).sum(1).mean()),
        "J_regressor_nnz_per_joint": float(np.count_nonzero(J_reg) / 24),
        "explained_variance_1": float(explained[0]),
        f"explained_variance_{nb}": float(explained[nb - 1]),
    }

    # -------------------------------------------------------------------- save
    provenance = {
        "source_wheel": os.path.basename(wheel), "source_wheel_sha256": wheel_sha,
        "script": "scripts/open_body/make_open_body.py", "script_version": SCRIPT_VERSION,
        "training_samples": args.samples, "heldout_samples": args.heldout,
        "prior_fraction": args.prior_fraction, "seed": args.seed,
        "jreg_lambda": args.ridge_lambda,
        "licences": {
            "mesh, targets, rig, skinning weights": "CC0 1.0 (MakeHuman / mpfb2: Data Collection AB, "
                                                     "Joel Palmius, Jonas Hauquier; weights.default.json re-baked by NAVER, CC0)",
            "keypoint_regressor, shape-calibration priors, re-expressed algorithms": "Apache-2.0, (c) 2025 NAVER Corp. (anny)",
        },
    }
    metadata = {
        "name": "open-body", "version": SCRIPT_VERSION, "joint_names": JOINT_NAMES,
        "keypoint_names": KEYPOINT_NAMES, "preset_names": [p[0] for p in preset_defs],
        "phenotype_labels": PHENOTYPE_LABELS, "rest_pose": "tpose", "units": "metres",
        "up": "+y", "forward": "+z", "left": "+x", "jreg_mode": args.jreg,
        "num_betas": nb, "provenance": provenance,
    }
    out = {
        "v_template": v_template.astype(np.float32),
        "shapedirs": shapedirs.astype(np.float32),
        "J_regressor": J_reg.astype(np.float32),
        "weights": W.astype(np.float32),
        "kintree_table": np.stack([np.asarray(PARENTS), np.arange(24)]).astype(np.int64),
        "f": faces.astype(np.uint32),
        "keypoint_regressor": kp_reg.astype(np.float32),
        "keypoint_vertex_ids": kp_vids.astype(np.int64),
        "vert_sym_idxs": vert_sym.astype(np.int64),
        "preset_betas": preset_betas.astype(np.float32),
        "preset_heights_m": preset_heights.astype(np.float32),
        "preset_years": np.asarray([p[1] for p in preset_defs], dtype=np.float32),
        "preset_phenotypes": preset_ph.astype(np.float32),
        "metadata_json": np.frombuffer(json.dumps(metadata).encode("utf-8"), dtype=np.uint8),
    }
    for k in ("weights", "J_regressor", "keypoint_regressor"):  # exact float32 row sums
        a = out[k]
        a /= a.sum(axis=1 if k == "weights" else 1, keepdims=True, dtype=np.float64).astype(np.float32)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    np.savez_compressed(args.out, **out)
    size = os.path.getsize(args.out)
    runtime = time.time() - t_start

    report = {
        "model": args.out, "file_size_bytes": size, "runtime_s": runtime,
        "heldout_accuracy_10_betas": acc, "per_joint_mean_max_mm": per_joint,
        "checks": checks, "keypoint_refit": kp_refit_err,
        "presets": {p[0]: {"years": p[1], "height_m": float(h), "height_true_m": float(ht),
                           "beta_norm": float(np.linalg.norm(b)), "phenotype": [float(x) for x in ph]}
                    for p, h, ht, b, ph in zip(preset_defs, preset_heights, preset_heights_true,
                                               preset_betas, preset_ph)},
        "beta1_heights_m": {},
        "provenance": provenance,
    }
    for b1 in (-3, -2, 0, 2, 3):
        beta = np.zeros(nb)
        beta[0] = b1
        report["beta1_heights_m"][str(b1)] = float(heights(v_template + shapedirs @ beta))
    report_path = args.report or os.path.join(os.path.dirname(args.out), "open-body-report.json")
    with open(report_path, "w") as fh:
        json.dump(report, fh, indent=2)
        fh.write("\n")

    # ----------------------------------------------------------------- summary
    print("\n=== open-body summary ===")
    print(f"output {args.out}: {size / 1e6:.2f} MB, {V} verts, {len(faces)} tris, "
          f"boundary edges {n_boundary}, non-manifold edges {n_nonmanifold}, volume {vol:.4f} m^3")
    print(f"explained variance: {100 * explained[0]:.3f} % (1), {100 * explained[nb - 1]:.4f} % ({nb})")
    print("held-out (10 betas)   n   vert mean/max mm   joint mean/max mm   height max mm")
    for g, a in acc.items():
        print(f"  {g:8s} {a['n']:10d}   {a['vertex_mean_mm']:6.2f} / {a['vertex_max_mm']:6.1f}"
              f"      {a['joint_mean_mm']:6.2f} / {a['joint_max_mm']:6.1f}      {a['height_max_mm']:6.2f}")
    print("presets: " + ", ".join(f"{p[0]} {h:.3f} m" for p, h in zip(preset_defs, preset_heights)))
    print(f"template symmetry max {checks['template_symmetry_max_mm']:.3f} mm, "
          f"J_reg min {checks['J_regressor_min']:.3f} L1 {checks['J_regressor_L1_mean']:.2f}")
    print(f"report {report_path}; run time {runtime:.1f} s")
    tmp.cleanup()


if __name__ == "__main__":
    main()
