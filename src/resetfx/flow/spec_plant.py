"""The spec's ``[plant]`` table: a transfer function, a state space or a MATLAB ``.mat`` file, with its
units, input delay and gain reference, turned into a :class:`resetfx.model.plant.PlantSpec`.

Owns the keys of ``[plant]`` (:data:`PLANT_KEYS`), the rule "exactly one form" (``num``/``den``, or
``A``/``B``/``C``/``D``, or ``mat``; none: the paper's stage; ``num`` alone is over the paper's
denominator and ``den`` alone under 1, as before), and the loading of a ``.mat`` file
(:func:`load_plant_mat`): the path is relative to the spec file's folder; the file must exist, be a
regular file of at most :data:`MAX_MAT_BYTES`; its variables are listed with ``scipy.io.whosmat``
(headers only) and their shapes checked before any is loaded; the variables must be real, finite,
numeric 2-D arrays of a plant of order <= :data:`resetfx.model.plant_forms.MAX_PLANT_ORDER`.  Every
refusal is one :class:`resetfx.core.errors.SpecError` naming ``plant.mat`` (or the key).
``docs/plants.md`` documents the table.
"""
from __future__ import annotations

import stat
from pathlib import Path

import numpy as np

from resetfx.core.errors import SpecError
from resetfx.core.spec_values import matrix, num as _num, num_list, plain, string as _str, unknown_keys, vector
from resetfx.model.plant import PlantSpec
from resetfx.model.plant_forms import DEFAULT_GAIN_REF_HZ, MAX_INPUT_DELAY_S, MAX_PLANT_ORDER

INPUT_UNITS = ("dac_code", "V")
OUTPUT_UNITS = ("counts", "m", "mm", "um")
PLANT_KEYS = {"num", "den", "A", "B", "C", "D", "mat", "input_unit", "output_unit", "input_delay_s", "gain_ref_hz"}
#: Largest ``.mat`` file read, bytes (checked before the file is opened by scipy).
MAX_MAT_BYTES = 16 << 20
_MAT_TF = ("num", "den")
_MAT_SS = ("A", "B", "C", "D")


def _mat_error(message: str, allowed: str = "a MATLAB v4-v7 .mat file with num and den, or A, B, C (and D)"):
    return SpecError("plant.mat", message, allowed)


def load_plant_mat(value, base_dir: Path | None) -> dict:
    """Read a plant from a MATLAB ``.mat`` file (module docstring for the checks).

    Parameters
    ----------
    value : str
        The file name, relative to ``base_dir`` (absolute paths are used as they are).
    base_dir : Path or None
        The spec file's folder (None: the current folder).

    Returns
    -------
    dict
        ``{"num": ..., "den": ...}`` or ``{"a": ..., "b": ..., "c": ..., "d": ...}`` (numpy arrays),
        keyword arguments of :class:`resetfx.model.plant.PlantSpec`.

    Raises
    ------
    SpecError
        ``plant.mat``: one line saying what is wrong and what is allowed.
    """
    if not isinstance(value, str) or not value.strip() or "\x00" in value:
        raise _mat_error(f"expected a file name, got {type(value).__name__} {value!r:.60}", "a file name (a string)")
    p = Path(value)
    if not p.is_absolute() and base_dir is not None:
        p = Path(base_dir) / p
    try:
        st = p.stat()
    except (FileNotFoundError, NotADirectoryError):
        raise _mat_error(f"file {value!r} not found (looked for {str(p)!r}, relative to the spec file's folder)",
                         "an existing .mat file") from None
    except OSError as exc:
        raise _mat_error(f"cannot read {value!r}: {exc.strerror}", "a readable .mat file") from None
    if not stat.S_ISREG(st.st_mode):
        raise _mat_error(f"{value!r} is not a regular file", "a .mat file")
    if st.st_size > MAX_MAT_BYTES:
        raise _mat_error(f"{value!r} is {st.st_size} bytes", f"a .mat file of at most {MAX_MAT_BYTES} bytes")
    from scipy import io as sio
    try:
        listing = sio.whosmat(str(p))
    except NotImplementedError:
        raise _mat_error(f"{value!r} is a MATLAB v7.3 (HDF5) file", "a v4-v7 .mat file (save(..., '-v7'))") from None
    except Exception as exc:       # scipy raises many kinds (ValueError, TypeError, OSError) on bad files
        raise _mat_error(f"{value!r} is not a readable .mat file ({type(exc).__name__})") from None
    found = {name: (tuple(shape), cls) for name, shape, cls in listing}
    has_tf = [k for k in _MAT_TF if k in found]
    has_ss = [k for k in _MAT_SS if k in found]
    if has_tf and has_ss:
        raise _mat_error(f"{value!r} holds both {', '.join(has_tf)} and {', '.join(has_ss)}",
                         "exactly one form: num and den, or A, B, C (and D)")
    need = _MAT_TF if has_tf else ("A", "B", "C")
    if not has_tf and not has_ss:
        names = ", ".join(sorted(found)[:8]) or "none"
        raise _mat_error(f"{value!r} holds neither num/den nor A, B, C (variables: {names})")
    missing = [k for k in need if k not in found]
    if missing:
        raise _mat_error(f"{value!r} has {', '.join(has_tf or has_ss)} but not {', '.join(missing)}")
    names = list(need) + (["D"] if "D" in found and not has_tf else [])
    for k in names:
        shape, cls = found[k]
        if cls not in ("double", "single", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64"):
            raise _mat_error(f"variable {k} of {value!r} is of class {cls}",
                             "numeric arrays (a cell array from tfdata: save cell2mat(num) instead)")
        if len(shape) != 2 or any(s > MAX_PLANT_ORDER + 1 for s in shape) or 0 in shape:
            raise _mat_error(f"variable {k} of {value!r} has shape {shape}",
                             f"a non-empty 2-D array of a plant of order <= {MAX_PLANT_ORDER}")
    try:
        data = sio.loadmat(str(p), variable_names=names)
    except Exception as exc:
        raise _mat_error(f"{value!r} could not be read ({type(exc).__name__})") from None
    out = {}
    for k in names:
        arr = data.get(k)
        if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "biuf" or arr.ndim != 2:
            what = "complex" if isinstance(arr, np.ndarray) and arr.dtype.kind == "c" else "not a real numeric 2-D array"
            raise _mat_error(f"variable {k} of {value!r} is {what}", "real, finite numeric 2-D arrays")
        arr = arr.astype(float)
        if not np.all(np.isfinite(arr)):
            raise _mat_error(f"variable {k} of {value!r} has non-finite entries", "real, finite numeric 2-D arrays")
        if k in _MAT_TF and min(arr.shape) != 1:
            raise _mat_error(f"variable {k} of {value!r} has shape {arr.shape}", "num and den as row vectors (SISO)")
        out[k] = arr
    if has_tf:
        return {"num": out["num"].reshape(-1), "den": out["den"].reshape(-1)}
    return {"a": out["A"], "b": out["B"], "c": out["C"], "d": out.get("D", np.zeros((1, 1)))}


def plant_from_table(pt: dict, base_dir: Path | None) -> tuple[PlantSpec, bool]:
    """The :class:`PlantSpec` of a ``[plant]`` table (keys :data:`PLANT_KEYS`).

    Parameters
    ----------
    pt : dict
        The table.
    base_dir : Path or None
        The spec file's folder (where a relative ``mat`` path is looked up).

    Returns
    -------
    tuple
        ``(plant, gain_ref_given)``: the plant, and whether ``gain_ref_hz`` was given (else the
        spec may set it to the controller's crossover for an integrating plant).

    Raises
    ------
    SpecError
        Naming the field.
    """
    unknown_keys(pt, PLANT_KEYS, "plant")
    forms = [f for f, keys in (("num/den", ("num", "den")), ("A, B, C, D", _MAT_SS), ("mat", ("mat",)))
             if any(k in pt for k in keys)]
    if len(forms) > 1:
        first = next(k for k in ("mat", "A", "B", "C", "D", "num", "den") if k in pt)
        raise SpecError(f"plant.{first}", f"the plant is given twice ({' and '.join(forms)})",
                        "exactly one of num/den, A/B/C/D or mat")
    kw: dict = {}
    if "mat" in pt:
        kw = load_plant_mat(pt["mat"], base_dir)
    elif any(k in pt for k in _MAT_SS):
        for k in ("A", "B", "C"):
            if k not in pt:
                raise SpecError(f"plant.{k}", "is required for a state-space plant", "matrices A, B, C and scalar D")
        A = matrix(pt["A"], "plant.A", None, None, limit=MAX_PLANT_ORDER)
        n = len(A)
        if len(A[0]) != n:
            raise SpecError("plant.A", f"is {n} x {len(A[0])}", "a square n x n matrix")
        kw = {"a": A, "b": vector(pt["B"], "plant.B", n, limit=MAX_PLANT_ORDER),
              "c": vector(pt["C"], "plant.C", n, limit=MAX_PLANT_ORDER),
              # D as a number, or as MATLAB writes it, [0.0] or [[0.0]] (a list or a numpy array)
              "d": vector(pt["D"], "plant.D", 1)[0] if isinstance(plain(pt.get("D")), list)
              else float(_num(pt, "D", "plant", 0.0))}
    else:
        # num alone: over the paper's denominator; den alone: 1 over it (PlantSpec's defaults)
        kw = {k: num_list(pt[k], f"plant.{k}", MAX_PLANT_ORDER + 1) for k in ("num", "den") if k in pt}
    kw["input_unit"] = _str(pt, "input_unit", "plant", "dac_code", INPUT_UNITS)
    kw["output_unit"] = _str(pt, "output_unit", "plant", "counts", OUTPUT_UNITS)
    kw["input_delay_s"] = float(_num(pt, "input_delay_s", "plant", 0.0, lo=0.0, hi=MAX_INPUT_DELAY_S))
    if "gain_ref_hz" in pt:
        kw["gain_ref_hz"] = float(_num(pt, "gain_ref_hz", "plant", DEFAULT_GAIN_REF_HZ, lo=0.0, hi=1e6))
    try:
        plant = PlantSpec(**kw)
    except SpecError as exc:
        # the model names its state-space fields a, b, c, d; the spec writes them A, B, C, D (and a
        # .mat file's variables are the file's: the refusal names plant.mat)
        f = exc.field
        if "mat" in pt and f in ("plant", "plant.num", "plant.den", "plant.a", "plant.b", "plant.c", "plant.d"):
            what = f"{f[6:]} " if f != "plant" else ""
            raise _mat_error(f"the plant in {pt['mat']!r} is refused: {what}{exc.message}", exc.allowed) from None
        if f in ("plant.a", "plant.b", "plant.c", "plant.d"):
            raise SpecError("plant." + f[6:].upper(), exc.message, exc.allowed) from None
        raise
    return plant, "gain_ref_hz" in pt
