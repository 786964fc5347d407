#!/usr/bin/env python3
"""Independent numpy reference for SMPL linear blend skinning, and the golden files the Rust tests use.

    python3 scripts/lbs_reference.py golden --out tests/fixtures/body/ [--open-body models/body/open-body.npz]

Writes into --out:
  golden-synthetic-smpl.npz      LBS outputs of the synthetic SMPL-size model (see
                                 tests/fixtures/body/synthetic-smpl-spec.md; the Rust tests rebuild
                                 the model bit-exactly from the same counter-based generator);
  synthetic-smpl-checksums.json  sample values and sums of that model, to verify the Rust generator;
  golden-open-body.npz (+ .json) LBS outputs of the open body model, when its file exists.

Each golden npz holds betas (N,B), thetas (N,72), vertex_ids (K,) int64, vertices (N,K,3) and
joints (N,24,3), all float64. The forward pass follows the published SMPL math (smplx `lbs`), written
from the formulas rather than copied, so that it checks the Rust code instead of sharing its bugs.
Scale and global translation are not part of it. Needs numpy only.
"""

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]

# Below this rotation angle Rodrigues' coefficients come from their Taylor series, so that
# theta = 0 is exact and tiny angles do not divide by ~0.
SMALL_ANGLE = 1e-8

# ---------------------------------------------------------------------------------------------
# Counter-based generator: SplitMix64's finaliser applied to a (stream, index) key. A pure function
# of its inputs, so any element can be generated independently and in any order, and the Rust side
# can mirror it exactly with wrapping u64 arithmetic.

_GOLDEN_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_INDEX_MULT = np.uint64(0xD1B54A32D192ED03)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


def u64_hash(stream, n):
    """z(stream, n) as uint64 (array-valued in n). All arithmetic wraps mod 2^64."""
    n = np.asarray(n, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = np.uint64(stream) * _GOLDEN_GAMMA + (n + np.uint64(1)) * _INDEX_MULT
        z = (z ^ (z >> np.uint64(30))) * _MIX1
        z = (z ^ (z >> np.uint64(27))) * _MIX2
        z = z ^ (z >> np.uint64(31))
    return z


def u(stream, n):
    """Uniform float64 in [0, 1): the top 53 bits of z(stream, n), times 2^-53 (exact)."""
    return (u64_hash(stream, n) >> np.uint64(11)).astype(np.float64) * 2.0**-53


def _index(u_values, count):
    """floor(u * count) as an index; the clamp only guards the (unreachable) rounding to count."""
    return np.minimum(np.floor(u_values * count).astype(np.int64), count - 1)


def sequential_row_sums(m):
    """Row sums added strictly left to right (what a plain Rust loop or iter().sum() does).
    numpy's sum is pairwise, whose rounding a Rust mirror would have to copy."""
    total = np.zeros(m.shape[0])
    for column in m.T:
        total = total + column
    return total


def synthetic_smpl(nv=6890, nj=24, nb=10, n_faces=13776):
    """The synthetic SMPL-size model of tests/fixtures/body/synthetic-smpl-spec.md."""
    assert nj == len(SMPL_PARENTS)
    npose = 9 * (nj - 1)
    scale = np.array([0.5, 0.9, 0.15])

    n = np.arange(nv * 3, dtype=np.uint64)
    v_template = scale * (2.0 * u(1, n).reshape(nv, 3) - 1.0)
    shapedirs = 0.02 * (2.0 * u(2, np.arange(nv * 3 * nb, dtype=np.uint64)) - 1.0)
    posedirs = 0.01 * (2.0 * u(3, np.arange(nv * 3 * npose, dtype=np.uint64)) - 1.0)

    # Four (joint, weight) draws per vertex; repeated joints accumulate, in draw order.
    weights = np.zeros((nv, nj))
    rows = np.arange(nv)
    for k in range(4):
        joint = _index(u(4, 8 * rows + 2 * k), nj)
        weights[rows, joint] += u(4, 8 * rows + 2 * k + 1) + 0.1
    weights /= sequential_row_sums(weights)[:, None]

    # Eight (vertex, weight) draws per joint, same rules.
    j_regressor = np.zeros((nj, nv))
    joints = np.arange(nj)
    for k in range(8):
        vertex = _index(u(5, 16 * joints + 2 * k), nv)
        j_regressor[joints, vertex] += u(5, 16 * joints + 2 * k + 1) + 0.1
    j_regressor /= sequential_row_sums(j_regressor)[:, None]

    k = np.arange(n_faces)
    faces = np.stack([k % nv, (k + 1) % nv, (k + 2) % nv], axis=1).astype(np.uint32)
    return {
        "v_template": v_template,
        "shapedirs": shapedirs.reshape(nv, 3, nb),
        "posedirs": posedirs.reshape(nv, 3, npose),
        "J_regressor": j_regressor,
        "weights": weights,
        "kintree_table": np.array([SMPL_PARENTS, list(range(nj))], dtype=np.int64),
        "f": faces,
    }


def load_model(path):
    """An SMPL-layout .npz (ours or smpl_to_npz's output) as float64 arrays, root parent -1."""
    with np.load(path) as npz:
        model = {key: npz[key] for key in npz.files}
    for key in ("v_template", "shapedirs", "J_regressor", "weights", "posedirs"):
        if key in model:
            model[key] = model[key].astype(np.float64)
    kintree = model["kintree_table"].astype(np.int64)
    kintree[kintree == 4294967295] = -1
    model["kintree_table"] = kintree
    return model


# ---------------------------------------------------------------------------------------------
# Forward pass.


def rodrigues(rotvecs):
    """Axis-angle vectors (..., 3) -> rotation matrices (..., 3, 3).

    R = I + a K + b K^2 with K the cross-product matrix of the unnormalised vector r and
    a = sin(t)/t, b = (1 - cos t)/t^2 = 2 sin^2(t/2)/t^2, t = |r|. Using the unnormalised K avoids
    dividing r by t, and the half-angle form of b avoids the cancellation in 1 - cos t for small t.
    (smplx instead adds 1e-8 to r before taking the norm, which perturbs every rotation slightly.)
    """
    r = np.asarray(rotvecs, dtype=np.float64)
    t = np.linalg.norm(r, axis=-1)
    small = t < SMALL_ANGLE
    safe_t = np.where(small, 1.0, t)
    a = np.where(small, 1.0 - t * t / 6.0, np.sin(safe_t) / safe_t)
    b = np.where(small, 0.5 - t * t / 24.0, 2.0 * (np.sin(safe_t / 2.0) / safe_t) ** 2)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    zero = np.zeros_like(x)
    k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(r.shape[:-1] + (3, 3))
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def parents_of(model):
    parents = model["kintree_table"][0].astype(np.int64).copy()
    parents[parents == 4294967295] = -1
    return parents


def forward_kinematics(rotations, rest_joints, parents):
    """World transforms G (J,4,4) of every joint: G_i = G_parent [R_i | J_i - J_parent]."""
    nj = len(parents)
    g = np.zeros((nj, 4, 4))
    for i in range(nj):
        local = np.eye(4)
        local[:3, :3] = rotations[i]
        p = parents[i]
        local[:3, 3] = rest_joints[i] - (rest_joints[p] if p >= 0 else 0.0)
        g[i] = local if p < 0 else g[p] @ local
    return g


def lbs(model, betas, theta):
    """Posed vertices (V,3) and posed joints (J,3) for shape betas (B,) and pose theta (3J,)."""
    shapedirs = model["shapedirs"]
    nb = shapedirs.shape[2]
    betas = np.asarray(betas, dtype=np.float64)
    assert betas.shape == (nb,), f"betas must have {nb} entries"
    v_shaped = model["v_template"] + shapedirs @ betas
    rest_joints = model["J_regressor"] @ v_shaped
    parents = parents_of(model)
    nj = len(parents)

    rotations = rodrigues(np.asarray(theta, dtype=np.float64).reshape(nj, 3))
    v_posed = v_shaped
    if model.get("posedirs") is not None:
        # lrotmin features: (R_i - I) of every non-root joint, flattened row-major.
        feature = (rotations[1:] - np.eye(3)).reshape(-1)
        v_posed = v_shaped + model["posedirs"] @ feature

    g = forward_kinematics(rotations, rest_joints, parents)
    # A_i maps a rest-pose point to its posed position under joint i alone.
    a = g.copy()
    a[:, :3, 3] -= np.einsum("jab,jb->ja", g[:, :3, :3], rest_joints)
    blended = (model["weights"] @ a.reshape(nj, 16)).reshape(-1, 4, 4)
    vertices = np.einsum("vab,vb->va", blended[:, :3, :3], v_posed) + blended[:, :3, 3]
    return vertices, g[:, :3, 3].copy()


# ---------------------------------------------------------------------------------------------
# Golden inputs. Inputs are stored in the files, so the RNG only needs to be reproducible here.


def random_pose(rng, nj=24, max_angle=0.9 * np.pi):
    """Uniformly random axes, angles uniform in [0, max_angle]."""
    axes = rng.normal(size=(nj, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    return axes * rng.uniform(0.0, max_angle, size=(nj, 1))


def _unit_axes(rng, n):
    axes = rng.normal(size=(n, 3))
    return axes / np.linalg.norm(axes, axis=1, keepdims=True)


def tiny_pose(rng, nj=24):
    """Every angle about 1e-9: deep inside the series branch."""
    return _unit_axes(rng, nj) * rng.uniform(0.5e-9, 1.5e-9, size=(nj, 1))


def near_pi_pose(rng, nj=24):
    """Random pose with some joints at pi - 1e-6 and some at exactly pi (axis-aligned, so the norm
    is exactly pi in floating point)."""
    theta = random_pose(rng, nj)
    for j in (1, 5, 16, 20):
        theta[j] = _unit_axes(rng, 1)[0] * (np.pi - 1e-6)
    for j, axis, sign in ((0, 1, 1.0), (13, 0, 1.0), (18, 2, -1.0), (19, 1, -1.0)):
        theta[j] = 0.0
        theta[j, axis] = sign * np.pi
    return theta


def mixed_pose(rng, nj=24):
    """Joint angles cycling through zero, tiny, either side of the series threshold, small,
    moderate, large and exactly pi."""
    magnitudes = [0.0, 1e-9, 0.9 * SMALL_ANGLE, 1.1 * SMALL_ANGLE, 1e-5, 0.3, 1.5, 0.9 * np.pi]
    axes = _unit_axes(rng, nj)
    theta = np.stack([axes[j] * magnitudes[j % len(magnitudes)] for j in range(nj)])
    theta[23] = [0.0, 0.0, np.pi]
    return theta


def synthetic_inputs(rng, nb=10):
    zero_b = np.zeros(nb)
    bodies = [
        (zero_b, np.zeros((24, 3))),
        (rng.normal(size=nb) * 1.5, random_pose(rng)),
        (rng.normal(size=nb) * 1.5, random_pose(rng)),
        (rng.normal(size=nb) * 1.5, tiny_pose(rng)),
        (rng.normal(size=nb) * 1.5, near_pi_pose(rng)),
        (rng.normal(size=nb) * 1.5, mixed_pose(rng)),
    ]
    return bodies


def open_body_inputs(rng, preset_betas, nb):
    """Presets' shapes (spread over the list) with zero, random and extreme poses."""
    presets = np.zeros((1, nb)) if preset_betas is None else preset_betas
    picks = np.linspace(0, len(presets) - 1, 5).round().astype(int)

    def beta(i):  # presets may carry more (or fewer) components than shapedirs uses
        out = np.zeros(nb)
        row = presets[picks[i]]
        out[: min(nb, len(row))] = row[:nb]
        return out

    bodies = [
        (np.zeros(nb), np.zeros((24, 3))),
        (beta(0), np.zeros((24, 3))),
        (beta(1), random_pose(rng)),
        (beta(2), random_pose(rng)),
        (beta(3), near_pi_pose(rng)),
        (beta(4), mixed_pose(rng)),
    ]
    return bodies, picks


def evaluate(model, bodies, vertex_step):
    nv = model["v_template"].shape[0]
    vertex_ids = np.arange(0, nv, vertex_step, dtype=np.int64)
    betas, thetas, vertices, joints = [], [], [], []
    for b, t in bodies:
        v, j = lbs(model, b, t.reshape(-1))
        betas.append(b)
        thetas.append(t.reshape(-1))
        vertices.append(v[vertex_ids])
        joints.append(j)
    return {
        "betas": np.array(betas, dtype=np.float64),
        "thetas": np.array(thetas, dtype=np.float64),
        "vertex_ids": vertex_ids,
        "vertices": np.array(vertices, dtype=np.float64),
        "joints": np.array(joints, dtype=np.float64),
    }


# ---------------------------------------------------------------------------------------------
# Checksums of the synthetic model, in forms a Rust mirror can reproduce bit for bit.


def _bits(x):
    return f"0x{int(np.float64(x).view(np.uint64)):016x}"


def _values(xs):
    xs = np.asarray(xs, dtype=np.float64).reshape(-1)
    return {"values": [float(x) for x in xs], "bits": [_bits(x) for x in xs]}


def _sparse_row(row):
    (idx,) = np.nonzero(row)
    return {"indices": [int(i) for i in idx], **_values(row[idx])}


def _array_sums(arr):
    flat = np.ascontiguousarray(arr).reshape(-1)
    if flat.dtype.kind in "iu":
        return {"sum": int(flat.astype(np.int64).sum())}
    seq = np.cumsum(flat)[-1]  # cumsum adds strictly in order, unlike np.sum
    with np.errstate(over="ignore"):
        bit_sum = int(flat.view(np.uint64).sum(dtype=np.uint64))
    return {
        "sum_sequential": float(seq),
        "sum_sequential_bits": _bits(seq),
        "bits_wrapping_sum": f"0x{bit_sum:016x}",
    }


def checksums(model):
    nv = model["v_template"].shape[0]
    return {
        "about": "Checks for the synthetic SMPL-size model of synthetic-smpl-spec.md. 'bits' are the "
                 "IEEE-754 patterns of the float64 values; sum_sequential adds every element in C "
                 "order from 0.0 left to right; bits_wrapping_sum adds the u64 bit patterns of every "
                 "element mod 2^64 (an exact fingerprint). Generated by scripts/lbs_reference.py.",
        "generator_samples": {
            "z(1, n) for n = 0..3": [f"0x{int(z):016x}" for z in u64_hash(1, np.arange(4))],
            "u(1, n) for n = 0..3": _values(u(1, np.arange(4))),
            "z(6, 2^40)": f"0x{int(u64_hash(6, 2**40)):016x}",
        },
        "v_template[0]": _values(model["v_template"][0]),
        f"v_template[{nv - 1}]": _values(model["v_template"][nv - 1]),
        "shapedirs[123,1,7]": _values(model["shapedirs"][123, 1, 7]),
        "posedirs[6889,2,206]": _values(model["posedirs"][nv - 1, 2, 206]),
        "weights row 5 nonzeros": _sparse_row(model["weights"][5]),
        "J_regressor row 23 nonzeros": _sparse_row(model["J_regressor"][23]),
        "f[13775]": [int(x) for x in model["f"][-1]],
        "sums": {key: _array_sums(model[key])
                 for key in ("v_template", "shapedirs", "posedirs", "weights", "J_regressor", "f")},
    }


# ---------------------------------------------------------------------------------------------


def write_golden(out_dir, open_body_path):
    out_dir.mkdir(parents=True, exist_ok=True)
    model = synthetic_smpl()
    (out_dir / "synthetic-smpl-checksums.json").write_text(json.dumps(checksums(model), indent=1) + "\n")
    golden = evaluate(model, synthetic_inputs(np.random.default_rng(20261213)), vertex_step=7)
    np.savez(out_dir / "golden-synthetic-smpl.npz", **golden)
    print(f"lbs_reference: wrote {out_dir / 'golden-synthetic-smpl.npz'} and synthetic-smpl-checksums.json")

    if not open_body_path.exists():
        print(f"lbs_reference: {open_body_path} not found; skipping golden-open-body.npz")
        return
    model = load_model(open_body_path)
    nb = model["shapedirs"].shape[2]
    bodies, picks = open_body_inputs(np.random.default_rng(20261214), model.get("preset_betas"), nb)
    golden = evaluate(model, bodies, vertex_step=13)
    np.savez(out_dir / "golden-open-body.npz", **golden)
    # The golden is only valid for the exact model file it was computed from.
    with np.load(open_body_path) as npz:
        model_dtype = str(npz["v_template"].dtype)
        names = []
        if "metadata_json" in npz.files:
            names = json.loads(npz["metadata_json"].tobytes().decode("utf-8")).get("preset_names", [])
    resolved = open_body_path.resolve()
    meta = {
        "model": str(resolved.relative_to(REPO)) if resolved.is_relative_to(REPO) else str(open_body_path),
        "model_sha256": hashlib.sha256(open_body_path.read_bytes()).hexdigest(),
        "model_dtype": model_dtype,
        "preset_rows_used": {f"body {i}": int(p) for i, p in enumerate(picks, start=1)},
        "preset_names_used": {f"body {i}": names[p] for i, p in enumerate(picks, start=1)
                              if p < len(names)},
        "has_posedirs": bool("posedirs" in model and np.any(model["posedirs"])),
        "note": "Model arrays were widened to float64 before the forward pass. Bodies: 0 zero shape "
                "and pose; 1 preset, zero pose; 2-3 presets, random poses; 4 near-pi; 5 mixed.",
    }
    (out_dir / "golden-open-body.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(f"lbs_reference: wrote {out_dir / 'golden-open-body.npz'} (+ .json)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    g = sub.add_parser("golden", help="write the golden files")
    g.add_argument("--out", type=Path, default=REPO / "tests/fixtures/body")
    g.add_argument("--open-body", type=Path, default=REPO / "models/body/open-body.npz")
    args = ap.parse_args(argv)
    if args.command == "golden":
        write_golden(args.out, args.open_body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
