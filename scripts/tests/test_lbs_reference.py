#!/usr/bin/env python3
"""Tests for scripts/lbs_reference.py. Run: python3 scripts/tests/test_lbs_reference.py"""

import hashlib
import json
import sys
import unittest
from pathlib import Path

import numpy as np

SCRIPTS = Path(__file__).resolve().parent.parent
sys.dont_write_bytecode = True  # keep scripts/ free of __pycache__
sys.path.insert(0, str(SCRIPTS))
import lbs_reference as ref  # noqa: E402

FIXTURES = SCRIPTS.parent / "tests" / "fixtures" / "body"
M64 = 2**64


def z_python(s, n):
    """The spec's generator in plain Python integers, as a check on the numpy uint64 version."""
    z = (s * 0x9E3779B97F4A7C15 + (n + 1) * 0xD1B54A32D192ED03) % M64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) % M64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) % M64
    return z ^ (z >> 31)


def rot_z(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def chain_model(rest_shift=(0.0, 1.0, 0.0)):
    """Two joints on the x axis: joint 0 at the shift, joint 1 one unit further along x.
    Vertices: 0 at joint 0, 1 at joint 1, 2 one unit beyond joint 1 (on joint 1), and 3 at the
    same place as 2 but weighted half and half."""
    shift = np.array(rest_shift)
    v = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 0, 0]]) + shift
    return {
        "v_template": v,
        "shapedirs": np.zeros((4, 3, 1)),
        "J_regressor": np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]]),
        "weights": np.array([[1.0, 0], [0, 1.0], [0, 1.0], [0.5, 0.5]]),
        "kintree_table": np.array([[4294967295, 0], [0, 1]], dtype=np.int64),
    }


class TestGenerator(unittest.TestCase):
    def test_matches_integer_reference(self):
        cases = [(1, 0), (1, 1), (2, 123), (3, 4278229), (5, 383), (6, 2**40), (7, 2**63 + 5)]
        for s, n in cases:
            self.assertEqual(int(ref.u64_hash(s, n)), z_python(s, n), (s, n))
            self.assertEqual(float(ref.u(s, n)), (z_python(s, n) >> 11) * 2.0**-53, (s, n))
        n = np.arange(1000, dtype=np.uint64) * np.uint64(7919)
        got = ref.u64_hash(3, n)
        self.assertEqual([int(x) for x in got], [z_python(3, int(k)) for k in n])

    def test_model_layout_and_checksum_fixture(self):
        model = ref.synthetic_smpl()
        self.assertEqual(model["v_template"].shape, (6890, 3))
        self.assertEqual(model["shapedirs"].shape, (6890, 3, 10))
        self.assertEqual(model["posedirs"].shape, (6890, 3, 207))
        self.assertEqual(model["J_regressor"].shape, (24, 6890))
        self.assertEqual(model["weights"].shape, (6890, 24))
        self.assertEqual(model["f"].shape, (13776, 3))
        # Spot values straight from the spec's formulas.
        self.assertEqual(model["v_template"][7, 1], 0.9 * (2.0 * ref.u(1, 22) - 1.0))
        self.assertEqual(model["shapedirs"][123, 1, 7], 0.02 * (2.0 * ref.u(2, (3 * 123 + 1) * 10 + 7) - 1.0))
        self.assertEqual(model["posedirs"][6889, 2, 206],
                         0.01 * (2.0 * ref.u(3, (3 * 6889 + 2) * 207 + 206) - 1.0))
        np.testing.assert_allclose(model["weights"].sum(axis=1), 1.0, rtol=0, atol=1e-14)
        np.testing.assert_allclose(model["J_regressor"].sum(axis=1), 1.0, rtol=0, atol=1e-14)
        self.assertTrue(np.all((model["weights"] > 0).sum(axis=1) <= 4))
        # The committed checksum file must describe exactly this model.
        committed = json.loads((FIXTURES / "synthetic-smpl-checksums.json").read_text())
        self.assertEqual(committed, json.loads(json.dumps(ref.checksums(model))))


class TestRodrigues(unittest.TestCase):
    def test_closed_form(self):
        rng = np.random.default_rng(1)
        for t in (1e-7, 1e-3, 0.4, 1.0, 2.5, np.pi - 1e-6, np.pi):
            k = rng.normal(size=3)
            k /= np.linalg.norm(k)
            kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
            want = np.cos(t) * np.eye(3) + np.sin(t) * kx + (1 - np.cos(t)) * np.outer(k, k)
            np.testing.assert_allclose(ref.rodrigues(k * t), want, rtol=0, atol=1e-15, err_msg=str(t))
        np.testing.assert_allclose(ref.rodrigues([0.0, 0.0, 0.7]), rot_z(0.7), rtol=0, atol=4e-16)

    def test_zero_tiny_and_pi(self):
        self.assertTrue(np.array_equal(ref.rodrigues(np.zeros(3)), np.eye(3)))
        r = np.array([3e-10, -5e-10, 2e-10])
        kx = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        np.testing.assert_allclose(ref.rodrigues(r), np.eye(3) + kx, rtol=0, atol=1e-18)
        # Both sides of the series threshold agree to rounding.
        k = np.array([0.6, 0.0, 0.8])
        below = ref.rodrigues(k * ref.SMALL_ANGLE * (1 - 1e-9))
        above = ref.rodrigues(k * ref.SMALL_ANGLE * (1 + 1e-9))
        np.testing.assert_allclose(below, above, rtol=0, atol=1e-16)
        # A half turn: R = 2 k k^T - I.
        np.testing.assert_allclose(ref.rodrigues(k * np.pi), 2 * np.outer(k, k) - np.eye(3), atol=1e-15)
        for r in (k * np.pi, k * (np.pi - 1e-6), [0.0, -np.pi, 0.0]):
            rot = ref.rodrigues(r)
            np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-15)
            self.assertAlmostEqual(np.linalg.det(rot), 1.0, places=14)


class TestForward(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.model = ref.synthetic_smpl()

    def test_two_joint_chain_by_hand(self):
        m = chain_model()
        quarter = [0.0, 0.0, np.pi / 2]
        # Root turned a quarter about z, about joint 0 at (0,1,0): everything swings up the y axis.
        v, j = ref.lbs(m, [0.0], quarter + [0.0, 0.0, 0.0])
        np.testing.assert_allclose(j, [[0, 1, 0], [0, 2, 0]], atol=1e-15)
        np.testing.assert_allclose(v, [[0, 1, 0], [0, 2, 0], [0, 3, 0], [0, 3, 0]], atol=1e-15)
        # Only joint 1 turned: vertex 2 swings about (1,1,0); the half-half vertex 3 averages
        # (2,1,0) (unmoved under joint 0) and (1,2,0).
        v, j = ref.lbs(m, [0.0], [0.0, 0.0, 0.0] + quarter)
        np.testing.assert_allclose(j, [[0, 1, 0], [1, 1, 0]], atol=1e-15)
        np.testing.assert_allclose(v, [[0, 1, 0], [1, 1, 0], [1, 2, 0], [1.5, 1.5, 0]], atol=1e-15)
        # Both: the child's quarter turn composes with the root's.
        v, j = ref.lbs(m, [0.0], quarter + quarter)
        np.testing.assert_allclose(j, [[0, 1, 0], [0, 2, 0]], atol=1e-15)
        np.testing.assert_allclose(v[2], [-1, 2, 0], atol=1e-15)
        # G_1 = G_0 [R_1 | J_1 - J_0]: two quarter turns make a half turn.
        g = ref.forward_kinematics(ref.rodrigues(np.array([quarter, quarter])),
                                   m["J_regressor"] @ m["v_template"], ref.parents_of(m))
        np.testing.assert_allclose(g[1][:3, :3], rot_z(np.pi), atol=1e-15)

    def test_shape_blend(self):
        m = chain_model()
        m["shapedirs"] = np.zeros((4, 3, 1))
        m["shapedirs"][:, 0, 0] = [0.0, 1.0, 2.0, 2.0]  # beta stretches the chain along x
        v, j = ref.lbs(m, [0.5], np.zeros(6))
        np.testing.assert_allclose(j, [[0, 1, 0], [1.5, 1, 0]], atol=1e-15)
        np.testing.assert_allclose(v[2], [3, 1, 0], atol=1e-15)

    def test_pose_feature_layout(self):
        # posedirs column p = 9*(joint-1) + 3*row + col of (R_joint - I).
        m = chain_model()
        m["posedirs"] = np.zeros((4, 3, 9))
        m["posedirs"][0, 0, 1] = 1.0  # vertex 0's x follows (R_1 - I)[0, 1] = -sin(t)
        t = 0.3
        v, _ = ref.lbs(m, [0.0], [0.0, 0.0, 0.0, 0.0, 0.0, t])
        np.testing.assert_allclose(v[0], [-np.sin(t), 1, 0], atol=1e-15)

    def test_zero_pose_gives_shaped_template(self):
        betas = np.linspace(-2, 2, 10)
        v, j = ref.lbs(self.model, betas, np.zeros(72))
        v_shaped = self.model["v_template"] + np.einsum("vcb,b->vc", self.model["shapedirs"], betas)
        np.testing.assert_allclose(v, v_shaped, rtol=0, atol=1e-14)
        np.testing.assert_allclose(j, self.model["J_regressor"] @ v_shaped, rtol=0, atol=1e-14)

    def test_single_joint_moves_only_its_subtree(self):
        # Without pose correctives: posedirs would move every vertex once any non-root joint turns.
        model = dict(self.model)
        del model["posedirs"]
        parents = ref.parents_of(model)
        betas = np.full(10, 0.3)
        rest_v, rest_j = ref.lbs(model, betas, np.zeros(72))
        for joint in (18, 9, 1):
            subtree = {joint}
            for i in range(joint + 1, 24):
                if parents[i] in subtree:
                    subtree.add(i)
            subtree = sorted(subtree)
            theta = np.zeros((24, 3))
            theta[joint] = [0.4, -0.9, 0.2]
            v, j = ref.lbs(model, betas, theta.reshape(-1))
            on_subtree = model["weights"][:, subtree].sum(axis=1)
            moved = np.linalg.norm(v - rest_v, axis=1)
            self.assertTrue(np.all(moved[on_subtree == 0] <= 1e-15), joint)
            self.assertTrue(np.all(moved[on_subtree > 0.05] > 1e-6), joint)
            joint_moved = np.linalg.norm(j - rest_j, axis=1)
            others = [i for i in range(24) if i not in subtree or i == joint]
            self.assertTrue(np.all(joint_moved[others] <= 1e-15), joint)
            self.assertTrue(np.all(joint_moved[subtree[1:]] > 1e-6), joint)

    def test_committed_golden_reproduces(self):
        with np.load(FIXTURES / "golden-synthetic-smpl.npz") as golden:
            self.assertEqual(golden["thetas"].shape, (6, 72))
            self.assertEqual(golden["vertices"].shape, (6, len(golden["vertex_ids"]), 3))
            for b, t, want_v, want_j in zip(golden["betas"], golden["thetas"], golden["vertices"],
                                            golden["joints"]):
                v, j = ref.lbs(self.model, b, t)
                np.testing.assert_allclose(v[golden["vertex_ids"]], want_v, rtol=0, atol=1e-12)
                np.testing.assert_allclose(j, want_j, rtol=0, atol=1e-12)

    def test_committed_open_body_golden_reproduces(self):
        golden_path = FIXTURES / "golden-open-body.npz"
        meta_path = FIXTURES / "golden-open-body.json"
        if not golden_path.exists():
            self.skipTest("no golden-open-body.npz yet")
        meta = json.loads(meta_path.read_text())
        model_path = SCRIPTS.parent / meta["model"]
        if not model_path.exists():
            self.skipTest(f"{model_path} not present")
        sha = hashlib.sha256(model_path.read_bytes()).hexdigest()
        self.assertEqual(sha, meta["model_sha256"],
                         "open-body.npz changed: rerun `python3 scripts/lbs_reference.py golden`")
        model = ref.load_model(model_path)
        with np.load(golden_path) as golden:
            for b, t, want_v, want_j in zip(golden["betas"], golden["thetas"], golden["vertices"],
                                            golden["joints"]):
                v, j = ref.lbs(model, b, t)
                np.testing.assert_allclose(v[golden["vertex_ids"]], want_v, rtol=0, atol=1e-12)
                np.testing.assert_allclose(j, want_j, rtol=0, atol=1e-12)


if __name__ == "__main__":
    unittest.main()
