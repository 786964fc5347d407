#!/usr/bin/env python3
"""Tests for scripts/smpl_to_npz.py. Run: python3 scripts/tests/test_smpl_to_npz.py

No real SMPL file is available (it is licensed), and neither chumpy nor scipy is installed, so the
tests write a synthetic pickle with SMPL's exact layout the way Python 2 would have: throw-away
classes are written under the names chumpy.ch.Ch and scipy.sparse.csc.csc_matrix with the state
those classes pickle, numpy globals under their numpy-1.x names, and byte strings as Python-2
`str` opcodes (which encoding='latin1' decodes to text, as it does for the real files).
"""

import io
import os
import pickle
import struct
import subprocess
import sys
import tempfile
import unittest
from pathlib import Path

import numpy as np

SCRIPTS = Path(__file__).resolve().parent.parent
sys.dont_write_bytecode = True  # keep scripts/ free of __pycache__
sys.path.insert(0, str(SCRIPTS))
import smpl_to_npz  # noqa: E402

SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]


class FakeCh:
    """Pickled as chumpy.ch.Ch: a leaf Ch pickles its __dict__ minus _parents/_cache."""

    def __init__(self, x):
        self.x = x
        self.label = None
        self._dirty_vars = set()  # a set, pickled as __builtin__.set, as in real chumpy state


class FakeCsc:
    """Pickled as scipy.sparse.csc.csc_matrix with scipy's instance __dict__."""

    def __init__(self, dense):
        rows, cols = dense.shape
        indices, indptr, data = [], [0], []
        for c in range(cols):
            (nz,) = np.nonzero(dense[:, c])
            indices.extend(nz)
            data.extend(dense[nz, c])
            indptr.append(len(indices))
        self._shape = (rows, cols)
        self.maxprint = 50
        self.indices = np.array(indices, dtype=np.int32)
        self.indptr = np.array(indptr, dtype=np.int32)
        self.data = np.array(data, dtype=np.float64)


class Py2StylePickler(pickle._Pickler):
    """Protocol-2 pickler that names globals as a Python-2 / numpy-1.x SMPL file does."""

    GLOBAL_NAMES = {
        id(FakeCh): ("chumpy.ch", "Ch"),
        id(FakeCsc): ("scipy.sparse.csc", "csc_matrix"),
        id(np.ndarray): ("numpy", "ndarray"),
        id(np.dtype): ("numpy", "dtype"),
        id(smpl_to_npz._np_multiarray._reconstruct): ("numpy.core.multiarray", "_reconstruct"),
        id(smpl_to_npz._np_multiarray.scalar): ("numpy.core.multiarray", "scalar"),
    }

    dispatch = dict(pickle._Pickler.dispatch)

    def __init__(self, file, py2_strings=True, csc_module="scipy.sparse.csc"):
        super().__init__(file, protocol=2)
        self.py2_strings = py2_strings
        self.csc_module = csc_module

    def save_global(self, obj, name=None):
        spec = self.GLOBAL_NAMES.get(id(obj))
        if spec is None:
            return super().save_global(obj, name)
        module, qualname = spec
        if obj is FakeCsc:
            module = self.csc_module
        self.write(pickle.GLOBAL + f"{module}\n{qualname}\n".encode("ascii"))
        self.memoize(obj)

    def write_py2_str(self, obj, raw):
        n = len(raw)  # a Python 2 `str`: SHORT_BINSTRING / BINSTRING
        if n < 256:
            self.write(pickle.SHORT_BINSTRING + bytes([n]) + raw)
        else:
            self.write(pickle.BINSTRING + struct.pack("<i", n) + raw)
        self.memoize(obj)

    def save_bytes(self, obj):
        if not self.py2_strings:  # what Python 3 does: _codecs.encode(text, 'latin1')
            return pickle._Pickler.save_bytes(self, obj)
        self.write_py2_str(obj, obj)

    def save_str(self, obj):
        # Python 2 wrote (ASCII) text as `str` too; only true unicode objects used BINUNICODE.
        if self.py2_strings and obj.isascii():
            return self.write_py2_str(obj, obj.encode("ascii"))
        return pickle._Pickler.save_str(self, obj)

    dispatch[bytes] = save_bytes
    dispatch[str] = save_str


def py2_pickle(obj, **kw):
    buf = io.BytesIO()
    Py2StylePickler(buf, **kw).dump(obj)
    return buf.getvalue()


def round_trip(obj, **kw):
    """obj pickled Python-2 style and read back by the converter's restricted unpickler."""
    data = io.BytesIO(py2_pickle(obj, **kw))
    return smpl_to_npz.RestrictedUnpickler(data, encoding="latin1").load()


def smpl_like(nv=6890, nf=13776, n_shape=300, seed=0):
    """A dict with SMPL's keys, types and shapes (random content), plus the expected dense arrays."""
    rng = np.random.default_rng(seed)
    nj = len(SMPL_PARENTS)
    v_template = rng.normal(size=(nv, 3))
    shapedirs = rng.normal(size=(nv, 3, n_shape)) * 0.01
    posedirs = rng.normal(size=(nv, 3, 207)) * 0.001
    j_reg = np.zeros((nj, nv))
    for j in range(nj):
        ids = rng.choice(nv, size=min(nv, 12), replace=False)
        j_reg[j, ids] = rng.random(len(ids))
        j_reg[j] /= j_reg[j].sum()
    weights = rng.random((nv, nj)) * (rng.random((nv, nj)) < 0.15)
    weights[:, 0] += 1e-3
    weights /= weights.sum(axis=1, keepdims=True)
    kintree = np.array([SMPL_PARENTS, list(range(nj))], dtype=np.int64)
    kintree[0, 0] = 4294967295
    faces = rng.integers(0, nv, size=(nf, 3)).astype(np.uint32)
    joints = j_reg @ v_template
    sym = rng.permutation(nv).astype(np.int64)
    pkl = {
        "v_template": v_template,
        "shapedirs": FakeCh(shapedirs),
        "posedirs": FakeCh(posedirs),
        "J_regressor": FakeCsc(j_reg),
        "J_regressor_prior": FakeCsc(j_reg),
        "J": joints,
        "weights": weights,
        "weights_prior": weights.copy(),
        "kintree_table": kintree,
        "f": faces,
        "vert_sym_idxs": sym,
        "bs_style": "lbs",
        "bs_type": "lrotmin",
        "pose_training_info": {"dims": np.int64(3), "note": "synthetic"},
    }
    expected = {
        "v_template": v_template,
        "shapedirs": shapedirs[:, :, :10],
        "posedirs": posedirs,
        "J_regressor": j_reg,
        "J": joints,
        "weights": weights,
        "kintree_table": np.array([[-1] + SMPL_PARENTS[1:], list(range(nj))], dtype=np.int64),
        "f": faces,
        "vert_sym_idxs": sym,
    }
    return pkl, expected


class Evil:
    """Pickles as a call to os.system: loading it with plain pickle would run a command."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


class TestSmplToNpz(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.dir = Path(self.tmp.name)

    def tearDown(self):
        self.tmp.cleanup()

    def write(self, name, data):
        path = self.dir / name
        path.write_bytes(data)
        return path

    def run_cli(self, *args):
        return subprocess.run([sys.executable, str(SCRIPTS / "smpl_to_npz.py"), *map(str, args)],
                              capture_output=True, text=True)

    def test_full_size_smpl_layout_round_trips_exactly(self):
        pkl, expected = smpl_like()
        data = py2_pickle(pkl)
        self.assertEqual(data[:2], b"\x80\x02")
        self.assertIn(b"cchumpy.ch\nCh\n", data)
        self.assertIn(b"cscipy.sparse.csc\ncsc_matrix\n", data)
        src = self.write("SMPL_NEUTRAL.pkl", data)
        out = self.dir / "smpl_neutral.npz"
        res = self.run_cli(src, out)
        self.assertEqual(res.returncode, 0, res.stderr)
        with np.load(out) as npz:
            self.assertEqual(sorted(npz.files), sorted(expected))
            for key, want in expected.items():
                got = npz[key]
                self.assertEqual(got.shape, want.shape, key)
                np.testing.assert_array_equal(got, want, err_msg=key)
            self.assertEqual(npz["kintree_table"].dtype, np.int64)
            self.assertEqual(npz["f"].dtype, np.uint32)
            for key in ("v_template", "shapedirs", "posedirs", "J_regressor", "J", "weights"):
                self.assertEqual(npz[key].dtype, np.float64, key)

    def test_float32_and_num_betas(self):
        pkl, expected = smpl_like(nv=50, nf=40, n_shape=300, seed=1)
        src = self.write("m.pkl", py2_pickle(pkl))
        out = self.dir / "m.npz"
        res = self.run_cli(src, out, "--float32", "--num-betas", "300")
        self.assertEqual(res.returncode, 0, res.stderr)
        with np.load(out) as npz:
            self.assertEqual(npz["shapedirs"].shape, (50, 3, 300))
            self.assertEqual(npz["shapedirs"].dtype, np.float32)
            np.testing.assert_array_equal(npz["shapedirs"], pkl["shapedirs"].x.astype(np.float32))
            np.testing.assert_array_equal(npz["weights"], expected["weights"].astype(np.float32))
        res = self.run_cli(src, out, "--num-betas", "301")
        self.assertEqual(res.returncode, 1)
        self.assertIn("shapedirs: has 300 shape components", res.stderr)

    def test_python3_protocol2_and_new_scipy_module_path(self):
        # Python 3 writes bytes as _codecs.encode(...); scipy >= 1.8 names the class scipy.sparse._csc.
        pkl, expected = smpl_like(nv=40, nf=30, n_shape=10, seed=2)
        out = smpl_to_npz.convert(
            round_trip(pkl, py2_strings=False, csc_module="scipy.sparse._csc"))
        for key, want in expected.items():
            np.testing.assert_array_equal(out[key], want, err_msg=key)

    def test_other_classes_are_refused(self):
        marker = self.dir / "pwned"
        pkl, _ = smpl_like(nv=20, nf=10, n_shape=10)
        pkl["bs_style"] = Evil(marker)
        src = self.write("evil.pkl", py2_pickle(pkl))
        with self.assertRaisesRegex(pickle.UnpicklingError, r"refusing to load (posix|os)\.system"):
            smpl_to_npz.load_pickle(src)
        res = self.run_cli(src, self.dir / "evil.npz")
        self.assertEqual(res.returncode, 1)
        self.assertIn("refusing to load", res.stderr)
        self.assertFalse(marker.exists(), "the pickled command ran")
        self.assertFalse((self.dir / "evil.npz").exists())
        # A harmless-looking but unlisted class is refused as well.
        data = pickle.dumps({"x": io.BytesIO}, protocol=2)
        with self.assertRaisesRegex(pickle.UnpicklingError, r"refusing to load _io\.BytesIO"):
            smpl_to_npz.RestrictedUnpickler(io.BytesIO(data), encoding="latin1").load()

    def test_missing_key_and_wrong_shape_are_clear_errors(self):
        pkl, _ = smpl_like(nv=20, nf=10, n_shape=10)
        del pkl["weights"]
        src = self.write("nokey.pkl", py2_pickle(pkl))
        res = self.run_cli(src, self.dir / "nokey.npz")
        self.assertEqual(res.returncode, 1)
        self.assertIn("missing required key(s) weights", res.stderr)

        pkl, _ = smpl_like(nv=20, nf=10, n_shape=10)
        pkl["weights"] = pkl["weights"][:, :23]
        with self.assertRaisesRegex(smpl_to_npz.ConversionError,
                                    r"weights: expected shape \(20, 24\), found \(20, 23\)"):
            smpl_to_npz.convert(round_trip(pkl))

        pkl, _ = smpl_like(nv=20, nf=10, n_shape=10)
        pkl["v_template"] = pkl["v_template"].copy()
        pkl["v_template"][3, 1] = np.nan
        with self.assertRaisesRegex(smpl_to_npz.ConversionError, "v_template: contains NaN"):
            smpl_to_npz.convert(round_trip(pkl))

    def test_csc_densify_sums_duplicates_like_scipy(self):
        m = smpl_to_npz.CscStub()
        m.__setstate__({"data": np.array([1.0, 2.0, 3.0]), "indices": np.array([1, 1, 0]),
                        "indptr": np.array([0, 2, 3]), "_shape": (2, 2), "maxprint": 50})
        np.testing.assert_array_equal(m.dense("J_regressor"), [[0.0, 3.0], [3.0, 0.0]])


if __name__ == "__main__":
    unittest.main()
