#!/usr/bin/env python3
"""Convert a licensed SMPL model pickle (SMPL_NEUTRAL.pkl and friends) to a plain .npz for mocap.

    python3 scripts/smpl_to_npz.py SMPL_NEUTRAL.pkl smpl_neutral.npz [--float32] [--num-betas 10]

The official SMPL .pkl is a Python-2 pickle holding chumpy `Ch` objects and a
`scipy.sparse.csc_matrix`. chumpy no longer installs or imports with current numpy, and we do not
want scipy either, so this script never imports them: a restricted unpickler maps those two classes
to small stubs that only record their pickled state, allows numpy's own array/dtype/scalar
reconstruction, and refuses every other global. A pickle can run arbitrary code through the
globals it names, so refusing unknown ones is what makes it safe to open a file from anywhere.

Output (np.savez_compressed, plain dense arrays, SMPL key names; J = number of joints, 24 for SMPL):
    v_template (V,3), shapedirs (V,3,B), posedirs (V,3,9(J-1)) if present, J_regressor (J,V) dense,
    weights (V,J), kintree_table (2,J) int64 with root parent -1, f (F,3) uint32,
    J (J,3) if present, vert_sym_idxs (V,) int64 if present.
Floats are float64, or float32 with --float32. Needs numpy only. The output is licensed SMPL data:
never commit it.
"""

import argparse
import pickle
import sys

import numpy as np

try:  # numpy >= 2 moved numpy.core to numpy._core; old pickles still name numpy.core.
    from numpy._core import multiarray as _np_multiarray
    from numpy._core import numeric as _np_numeric
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core import multiarray as _np_multiarray
    from numpy.core import numeric as _np_numeric

# SMPL stores the root's parent as uint32(-1).
UINT32_MINUS_ONE = 4294967295


class ConversionError(Exception):
    """A problem with the input file; the message is meant for the user."""


class ChumpyStub:
    """Stands in for any chumpy class. A leaf `Ch` pickles its __dict__ (minus _parents/_cache),
    and its value is the ndarray in state['x']."""

    def __setstate__(self, state):
        self.chumpy_state = state

    def value(self, key):
        state = getattr(self, "chumpy_state", None)
        if not isinstance(state, dict) or "x" not in state:
            raise ConversionError(
                f"{key}: chumpy object without a stored value 'x' (a derived chumpy expression, "
                "not a plain Ch array?)"
            )
        return state["x"]


class CscStub:
    """Stands in for scipy.sparse.csc_matrix, which pickles data/indices/indptr/_shape."""

    def __setstate__(self, state):
        self.csc_state = state

    def dense(self, key):
        state = getattr(self, "csc_state", None)
        if not isinstance(state, dict):
            raise ConversionError(f"{key}: sparse matrix without pickled state")
        try:
            data = np.asarray(state["data"])
            indices = np.asarray(state["indices"])
            indptr = np.asarray(state["indptr"])
            # Very old scipy stored `shape`; current scipy stores `_shape`.
            shape = state["_shape"] if "_shape" in state else state["shape"]
        except KeyError as e:
            raise ConversionError(f"{key}: sparse matrix state lacks {e}") from None
        rows, cols = (int(n) for n in shape)
        if indptr.shape != (cols + 1,) or indptr[0] != 0 or np.any(np.diff(indptr) < 0):
            raise ConversionError(f"{key}: malformed csc indptr for shape {(rows, cols)}")
        nnz = int(indptr[-1])
        if len(indices) < nnz or len(data) < nnz:
            raise ConversionError(f"{key}: csc indptr promises {nnz} entries, arrays hold fewer")
        indices, data = indices[:nnz], data[:nnz]
        if nnz and (indices.min() < 0 or indices.max() >= rows):
            raise ConversionError(f"{key}: csc row index out of range")
        out = np.zeros((rows, cols), dtype=np.float64)
        col_of_entry = np.repeat(np.arange(cols), np.diff(indptr))
        # add.at sums duplicate entries, as scipy's toarray() does.
        np.add.at(out, (indices, col_of_entry), data.astype(np.float64))
        return out


def _codecs_encode(text, encoding="utf-8"):
    """Python 3 writes bytes into protocol-2 pickles as _codecs.encode(str, 'latin1'); allow only that."""
    if encoding not in ("latin1", "latin-1") or not isinstance(text, str):
        raise pickle.UnpicklingError(f"refusing _codecs.encode with encoding {encoding!r}")
    return text.encode("latin1")


def _reconstructor(cls, base, state):
    """copyreg._reconstructor (protocol 0/1 pickles of plain objects), only for our stubs."""
    if cls not in (ChumpyStub, CscStub) or base is not object or state is not None:
        raise pickle.UnpicklingError("refusing copyreg._reconstructor for a non-stub class")
    return object.__new__(cls)


_NUMPY_GLOBALS = {
    "_reconstruct": _np_multiarray._reconstruct,
    "scalar": _np_multiarray.scalar,
    "_frombuffer": _np_numeric._frombuffer,  # protocol-5 pickles
}
_NUMPY_MODULES = ("numpy.core.multiarray", "numpy._core.multiarray", "numpy.core.numeric",
                  "numpy._core.numeric")
_SAFE_BUILTINS = {"set": set, "frozenset": frozenset, "object": object, "complex": complex,
                  "slice": slice}


class RestrictedUnpickler(pickle.Unpickler):
    """Resolves only the globals an SMPL pickle needs; anything else is an error."""

    def find_class(self, module, name):
        if module == "chumpy" or module.startswith("chumpy."):
            return ChumpyStub
        if module in ("scipy.sparse.csc", "scipy.sparse._csc", "scipy.sparse") and name == "csc_matrix":
            return CscStub
        if module in ("numpy", "numpy.core.multiarray", "numpy._core.multiarray"):
            if name == "ndarray":
                return np.ndarray
            if name == "dtype":
                return np.dtype
        if module in _NUMPY_MODULES and name in _NUMPY_GLOBALS:
            return _NUMPY_GLOBALS[name]
        if module == "_codecs" and name == "encode":
            return _codecs_encode
        if module in ("copy_reg", "copyreg") and name == "_reconstructor":
            return _reconstructor
        if module in ("builtins", "__builtin__") and name in _SAFE_BUILTINS:
            return _SAFE_BUILTINS[name]
        raise pickle.UnpicklingError(
            f"refusing to load {module}.{name}: not part of an SMPL model file "
            "(only numpy arrays, chumpy Ch and scipy csc_matrix are allowed)"
        )


def load_pickle(path):
    with open(path, "rb") as fh:
        # latin1 turns Python-2 byte strings (numpy's raw array data) back into bytes losslessly.
        try:
            obj = RestrictedUnpickler(fh, encoding="latin1").load()
        except pickle.UnpicklingError:
            raise
        except (EOFError, ValueError, TypeError, IndexError, KeyError, AttributeError) as e:
            # A corrupt or non-SMPL file makes the allowed constructors fail in many ways.
            raise ConversionError(f"not a readable SMPL pickle ({type(e).__name__}: {e})") from None
    if not isinstance(obj, dict):
        raise ConversionError(f"expected a pickled dict, found {type(obj).__name__}")
    return obj


def _as_array(model, key):
    """The dense ndarray behind `key`, whatever wrapper the pickle used."""
    value = model[key]
    if isinstance(value, ChumpyStub):
        value = value.value(key)
    if isinstance(value, CscStub):
        value = value.dense(key)
    if isinstance(value, (ChumpyStub, CscStub)):
        raise ConversionError(f"{key}: nested chumpy/sparse wrapper is not supported")
    arr = np.asarray(value)
    if arr.dtype.kind not in "biuf":
        raise ConversionError(f"{key}: expected a numeric array, found dtype {arr.dtype}")
    return arr


def _check_shape(key, arr, shape):
    """`shape` may hold None for 'any size'."""
    ok = arr.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, arr.shape))
    if not ok:
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ConversionError(f"{key}: expected shape {want}, found {arr.shape}")


def _check_finite(key, arr):
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise ConversionError(f"{key}: contains NaN or infinite values")


def convert(model, num_betas=10, float32=False):
    """SMPL pickle dict (as loaded by load_pickle) -> dict of dense arrays ready for np.savez."""
    required = ("v_template", "shapedirs", "J_regressor", "weights", "kintree_table", "f")
    missing = [k for k in required if k not in model]
    if missing:
        raise ConversionError(
            f"missing required key(s) {', '.join(missing)}; keys present: {', '.join(sorted(map(str, model)))}"
        )
    fdtype = np.float32 if float32 else np.float64
    out = {}

    v_template = _as_array(model, "v_template")
    _check_shape("v_template", v_template, (None, 3))
    nv = v_template.shape[0]

    kintree = _as_array(model, "kintree_table")
    if kintree.dtype.kind not in "iu":
        raise ConversionError(f"kintree_table: expected integers, found {kintree.dtype}")
    _check_shape("kintree_table", kintree, (2, None))
    kintree = kintree.astype(np.int64)
    kintree[kintree == UINT32_MINUS_ONE] = -1
    nj = kintree.shape[1]
    parents = kintree[0]
    if parents[0] != -1 or np.any(parents[1:] < 0) or np.any(parents[1:] >= np.arange(1, nj)):
        raise ConversionError(
            "kintree_table: row 0 must be parents with the root first (-1 or 4294967295) and every "
            f"other parent before its child; found {parents.tolist()}"
        )

    shapedirs = _as_array(model, "shapedirs")
    _check_shape("shapedirs", shapedirs, (nv, 3, None))
    if shapedirs.shape[2] < num_betas:
        raise ConversionError(
            f"shapedirs: has {shapedirs.shape[2]} shape components, --num-betas asks for {num_betas}"
        )

    j_regressor = _as_array(model, "J_regressor")
    _check_shape("J_regressor", j_regressor, (nj, nv))
    weights = _as_array(model, "weights")
    _check_shape("weights", weights, (nv, nj))

    out["v_template"] = v_template
    out["shapedirs"] = shapedirs[:, :, :num_betas]
    if "posedirs" in model:
        posedirs = _as_array(model, "posedirs")
        _check_shape("posedirs", posedirs, (nv, 3, 9 * (nj - 1)))
        out["posedirs"] = posedirs
    out["J_regressor"] = j_regressor
    out["weights"] = weights
    if "J" in model:
        joints = _as_array(model, "J")
        _check_shape("J", joints, (nj, 3))
        out["J"] = joints
    for key, arr in out.items():
        _check_finite(key, arr)
        out[key] = np.ascontiguousarray(arr, dtype=fdtype)

    out["kintree_table"] = kintree

    faces = _as_array(model, "f")
    _check_shape("f", faces, (None, 3))
    if faces.dtype.kind not in "iu" or faces.size == 0 or faces.min() < 0 or faces.max() >= nv:
        raise ConversionError(f"f: expected integer vertex indices in [0, {nv})")
    out["f"] = np.ascontiguousarray(faces, dtype=np.uint32)

    if "vert_sym_idxs" in model:
        sym = _as_array(model, "vert_sym_idxs")
        _check_shape("vert_sym_idxs", sym, (nv,))
        if sym.dtype.kind not in "iu" or sym.min() < 0 or sym.max() >= nv:
            raise ConversionError(f"vert_sym_idxs: expected integer vertex indices in [0, {nv})")
        out["vert_sym_idxs"] = sym.astype(np.int64)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("input", help="SMPL model pickle, e.g. SMPL_NEUTRAL.pkl")
    ap.add_argument("output", help="output .npz")
    ap.add_argument("--float32", action="store_true", help="store floats as float32 (default float64)")
    ap.add_argument("--num-betas", type=int, default=10, help="shape components to keep (default 10)")
    args = ap.parse_args(argv)
    if args.num_betas < 1:
        ap.error("--num-betas must be at least 1")
    try:
        arrays = convert(load_pickle(args.input), num_betas=args.num_betas, float32=args.float32)
    except (ConversionError, pickle.UnpicklingError) as e:
        print(f"smpl_to_npz: {args.input}: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"smpl_to_npz: {e}", file=sys.stderr)
        return 1
    try:
        np.savez_compressed(args.output, **arrays)
    except OSError as e:
        print(f"smpl_to_npz: {e}", file=sys.stderr)
        return 1
    summary = ", ".join(f"{k} {tuple(v.shape)}" for k, v in arrays.items())
    print(f"smpl_to_npz: wrote {args.output}: {summary}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
