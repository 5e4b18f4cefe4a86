"""Linear systems given as Python objects: python-control, scipy.signal, numpy arrays, plain lists.

Owns how a plant or a controller block written as a Python object becomes the plain numbers a spec
holds (coefficients highest power of s first, or SISO matrices A, B, C, D), and the checks on the way:
one input and one output, finite numbers, and the time base.  Accepted:

* python-control ``TransferFunction`` and ``StateSpace`` (python-control is an optional extra,
  ``pip install resetfx[control]``; it is never imported here: an object is recognised through the
  ``control`` module its user has already imported);
* ``scipy.signal`` ``lti``/``dlti`` objects: ``TransferFunction``, ``StateSpace``, ``ZerosPolesGain``;
* a pair ``(num, den)`` or a quadruple ``(A, B, C, D)`` of numpy arrays or lists, as ``scipy.signal.lti``
  takes them.

Anything else (a frequency-response data set, a nonlinear system, a MIMO system, a string) is refused
with a :class:`~resetfx.core.errors.SpecError` naming the field.

The time base.  resetfx designs in continuous time and discretises at the loop rate itself.  A
continuous object (python-control ``dt = 0``, or ``dt = None``, python-control's "unspecified", read
as continuous; a scipy ``lti``) is taken as it is.  A discrete-time object is refused unless its
sampling time equals the loop period (relative difference below 1e-9); then it is converted back to
continuous time by the exact inverse of the discretisation that will be applied to it, so that the
discrete system resetfx works with is the one given, up to float64 rounding:

* a plant is sampled in the loop emulator with a zero-order hold (:mod:`resetfx.model.plant`), so a
  discrete plant is converted with the inverse ZOH (a matrix logarithm of ``[[Ad, Bd], [0, 1]]``);
  refused when that logarithm is not real (a pole on the negative real axis or at z = 0: no
  continuous plant has that ZOH sample);
* a controller block is discretised with the spec's ``[discretisation] method``: ``tustin`` (with
  its ``prewarp_hz``) is inverted exactly by the bilinear map s -> z, ``zoh`` by the inverse ZOH;
  ``matched`` is not invertible for every block and is refused.
"""
from __future__ import annotations

import math
import sys

import numpy as np
from scipy import linalg

from resetfx.core.errors import SpecError
from resetfx.model.canonical import ss2tf, tf2ss

#: What the readers accept, for the ``allowed`` part of their errors.
ACCEPTED = ("a python-control TransferFunction or StateSpace, a scipy.signal lti/dlti "
            "(TransferFunction, StateSpace, ZerosPolesGain), (num, den) or (A, B, C, D)")
#: A discrete object's sampling time must equal the loop period to this relative tolerance.
DT_RTOL = 1e-9


def as_array(v, field_name: str, ndim: int, finite: bool = True) -> np.ndarray:
    """``v`` as a float array of at most ``ndim`` dimensions (leading length-1 axes dropped:
    python-control's ``[[array([1.])]]`` is ``[1.]``), finite unless ``finite`` is False, or a
    :class:`SpecError` naming ``field_name``."""
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise SpecError(field_name, f"is not numeric ({type(v).__name__})", "numbers") from None
    if a.ndim > ndim and all(s == 1 for s in a.shape[:a.ndim - ndim]):
        a = a.reshape(a.shape[a.ndim - ndim:])          # [[array([1.])]] -> [1.]
    if a.ndim > ndim:
        raise SpecError(field_name, f"has shape {a.shape}", f"at most {ndim}-D (one input, one output)")
    if finite and not np.all(np.isfinite(a)):
        raise SpecError(field_name, "contains a non-finite number", "finite numbers")
    return a


def _control_module():
    """python-control if its user imported it (an object of it exists only then), else None."""
    return sys.modules.get("control")


def _signal_module():
    """scipy.signal if anything imported it (an object of it exists only then), else None: resetfx
    itself does not import it (2-3 s of start-up; :mod:`resetfx.model.canonical`)."""
    return sys.modules.get("scipy.signal")


def is_lti(obj) -> bool:
    """Whether ``obj`` is a linear system object this module reads (not a pair or quadruple of arrays).

    Parameters
    ----------
    obj : object
        Anything.

    Returns
    -------
    bool
        True for a python-control ``TransferFunction``/``StateSpace`` and a scipy.signal ``lti``/``dlti``.
    """
    ctl = _control_module()
    if ctl is not None and isinstance(obj, (ctl.TransferFunction, ctl.StateSpace)):
        return True
    signal = _signal_module()
    return signal is not None and isinstance(obj, (signal.lti, signal.dlti))


def _system_tuple(obj) -> bool:
    return (isinstance(obj, (tuple, list)) and len(obj) in (2, 4)
            and all(isinstance(x, (list, tuple, np.ndarray)) or len(obj) == 4 and np.ndim(x) == 0 for x in obj)
            and any(isinstance(x, (list, tuple, np.ndarray)) for x in obj))


def _read(obj, field_name: str):
    """(kind, data, dt): ``("tf", (num, den), dt)`` or ``("ss", (A, B, C, D), dt)``; dt None = continuous."""
    ctl = _control_module()
    if ctl is not None and isinstance(obj, getattr(ctl, "InputOutputSystem", ())):
        name = type(obj).__name__
        if not isinstance(obj, (ctl.TransferFunction, ctl.StateSpace)):
            raise SpecError(field_name, f"a python-control {name} is not a transfer function or state space", ACCEPTED)
        if (obj.ninputs, obj.noutputs) != (1, 1):
            raise SpecError(field_name, f"the python-control {name} has {obj.ninputs} inputs and {obj.noutputs} "
                            "outputs", "a SISO system (1 input, 1 output)")
        dt = obj.dt
        dt = None if dt is None or (dt is not True and dt == 0) else dt
        if isinstance(obj, ctl.TransferFunction):
            return "tf", (as_array(obj.num[0][0], f"{field_name}.num", 1), as_array(obj.den[0][0], f"{field_name}.den", 1)), dt
        return "ss", (obj.A, obj.B, obj.C, obj.D), dt
    signal = _signal_module()
    if signal is not None and isinstance(obj, (signal.lti, signal.dlti)):
        dt = obj.dt if isinstance(obj, signal.dlti) else None
        if isinstance(obj, (signal.StateSpace,)):
            A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (obj.A, obj.B, obj.C, obj.D))
            if B.shape[1] != 1 or C.shape[0] != 1:
                raise SpecError(field_name, f"the scipy.signal StateSpace has {B.shape[1]} inputs and {C.shape[0]} "
                                "outputs", "a SISO system (1 input, 1 output)")
            return "ss", (A, B, C, D), dt
        tf = obj if isinstance(obj, signal.TransferFunction) else obj.to_tf()
        if np.ndim(tf.num) > 1 and np.shape(tf.num)[0] != 1:
            raise SpecError(field_name, f"the scipy.signal system has {np.shape(tf.num)[0]} outputs",
                            "a SISO system (1 input, 1 output)")
        return "tf", (as_array(tf.num, f"{field_name}.num", 1), as_array(tf.den, f"{field_name}.den", 1)), dt
    if _system_tuple(obj):
        if len(obj) == 2:
            return "tf", (as_array(obj[0], f"{field_name}.num", 1), as_array(obj[1], f"{field_name}.den", 1)), None
        return "ss", tuple(obj), None
    raise SpecError(field_name, f"a {type(obj).__module__}.{type(obj).__name__} is not a linear time-invariant system "
                    "resetfx can read", ACCEPTED)


def _ss_arrays(data, field_name: str):
    A = as_array(data[0], f"{field_name}.A", 2)
    A = np.atleast_2d(A) if A.size else np.zeros((0, 0))
    n = A.shape[0]
    if A.shape != (n, n):
        raise SpecError(f"{field_name}.A", f"is {A.shape[0]} x {A.shape[1]}", "a square n x n matrix")
    B, C, D = (as_array(m, f"{field_name}.{k}", 2) for m, k in zip(data[1:], "BCD"))
    if B.size != n or C.size != n:
        raise SpecError(field_name, f"B has {B.size} and C has {C.size} entries for an A of order {n}",
                        "a SISO system: B n x 1, C 1 x n")
    if D.size > 1:
        raise SpecError(f"{field_name}.D", f"has {D.size} entries", "one number (a SISO system)")
    return A, B.reshape(n, 1), C.reshape(1, n), np.array([[float(D.reshape(-1)[0]) if D.size else 0.0]])


def _inverse_zoh(A, B, C, D, dt: float, field_name: str):
    n = A.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n], m[:n, n:], m[n, n] = A, B, 1.0
    with np.errstate(all="ignore"):
        lg = linalg.logm(m)
    if not np.all(np.isfinite(lg)) or np.max(np.abs(np.imag(lg)), initial=0.0) > 1e-9 * max(1.0, np.max(np.abs(lg))):
        raise SpecError(field_name, "this discrete system is not the zero-order-hold sample of any continuous "
                        "system (a pole on the negative real axis or at z = 0)", "a continuous system, or a discrete "
                        "one whose poles are off the negative real axis")
    lg = np.real(lg) / dt
    return lg[:n, :n], lg[:n, n:], C, D


def _inverse_tustin(num, den, t_eff: float):
    """N(z)/D(z) with z = (1 + s t/2)/(1 - s t/2), multiplied through by (1 - s t/2)^n."""
    n = max(len(num), len(den)) - 1
    num = np.concatenate([np.zeros(n + 1 - len(num)), num])
    den = np.concatenate([np.zeros(n + 1 - len(den)), den])
    p, q = np.array([t_eff / 2, 1.0]), np.array([-t_eff / 2, 1.0])      # 1 + s t/2, 1 - s t/2

    def sub(c):
        out = np.zeros(n + 1)
        for k, ck in enumerate(c):       # ck z^(n-k) -> ck p^(n-k) q^k
            term = np.polymul(_poly_pow(p, n - k), _poly_pow(q, k)) * ck
            out[n + 1 - len(term):] += term
        return out
    return sub(num), sub(den)


def _poly_pow(p, k: int):
    out = np.array([1.0])
    for _ in range(k):
        out = np.polymul(out, p)
    return out


def _continuous(kind, data, dt, field_name: str, period_s, role: str, method: str, prewarp_hz):
    """The system in continuous time: (kind, data) unchanged for a continuous one, else converted."""
    if dt is None:
        return kind, data
    if dt is True:
        raise SpecError(field_name, "is a discrete-time system with an unspecified sampling time (dt=True)",
                        "a continuous-time system (dt = 0), or a discrete one sampled at the loop period")
    dt = float(dt)
    if period_s is None:
        raise SpecError(field_name, f"is a discrete-time system (dt = {dt:g} s) and no loop period is known here",
                        "a continuous-time system (dt = 0)")
    if not math.isfinite(dt) or abs(dt - period_s) > DT_RTOL * period_s:
        raise SpecError(field_name, f"is a discrete-time system sampled at dt = {dt:g} s, not the loop period "
                        f"{period_s:g} s", f"a continuous-time system (dt = 0), or dt = {period_s:g} s")
    if role == "block" and method == "matched":
        raise SpecError(field_name, "a discrete-time block cannot be converted back through the matched "
                        "discretisation", "a continuous-time block, or discretisation.method = \"tustin\" or \"zoh\"")
    if role == "block" and method == "tustin":
        num, den = data if kind == "tf" else _ss_to_tf(*_ss_arrays(data, field_name))
        t_eff = period_s
        if prewarp_hz is not None:
            w0 = 2 * math.pi * prewarp_hz
            t_eff = 2 * math.tan(w0 * period_s / 2) / w0
        cnum, cden = _inverse_tustin(np.asarray(num, float), np.asarray(den, float), t_eff)
        cnum, cden = np.trim_zeros(cnum, "f"), np.trim_zeros(cden, "f")
        if cden.size == 0 or not np.all(np.isfinite(cden)):
            raise SpecError(field_name, "has a pole at z = -1, which no continuous system has under Tustin",
                            "a discrete block without a pole at z = -1")
        # scaled so that den is monic: the same system, in the form a user would write it
        return "tf", ((cnum if cnum.size else np.array([0.0])) / cden[0], cden / cden[0])
    A, B, C, D = _ss_arrays(data, field_name) if kind == "ss" else _tf_to_ss(*data, field_name)
    return "ss", _inverse_zoh(A, B, C, D, dt, field_name)


def _tf_to_ss(num, den, field_name: str):
    den = np.trim_zeros(np.asarray(den, float), "f")
    if den.size == 0:
        raise SpecError(f"{field_name}.den", "denominator is zero", "a non-zero polynomial")
    if den.size == 1:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[float(np.sum(num)) / den[0]]])
    return tf2ss(num, den)


def _ss_to_tf(A, B, C, D):
    if A.shape[0] == 0:
        return np.array([float(D[0, 0])]), np.array([1.0])
    num, den = ss2tf(A, B, C, D)
    num = np.asarray(num[0], dtype=float)
    # ss2tf leaves round-off where leading numerator coefficients are exactly zero
    num = np.where(np.abs(num) <= 1e-12 * np.max(np.abs(num), initial=0.0), 0.0, num)
    return num, np.asarray(den, dtype=float)


def tf_coefficients(obj, field_name: str = "system", *, period_s: float | None = None, role: str = "plant",
                    method: str = "tustin", prewarp_hz: float | None = None) -> tuple[list[float], list[float]]:
    """The continuous transfer function of a linear system object, as spec coefficient lists.

    A transfer function keeps its coefficients exactly as given (so python-control's ``tf([1], [m, c, 0])``
    and the spec ``num = [1], den = [m, c, 0]`` are the same design, bit for bit); a state space is
    converted with ``scipy.signal.ss2tf``.

    Parameters
    ----------
    obj : object
        A python-control or scipy.signal system, ``(num, den)`` or ``(A, B, C, D)`` (module docstring).
    field_name : str
        The field named in errors (e.g. ``"plant"`` or ``"controller.blocks.notch"``).
    period_s : float, optional
        The loop period; a discrete-time ``obj`` must be sampled at it (else it is refused).
    role : {"plant", "block"}
        Which inverse discretisation a discrete ``obj`` gets (module docstring).
    method : str
        The spec's discretisation method (for a discrete block).
    prewarp_hz : float, optional
        The spec's Tustin prewarp frequency (for a discrete block).

    Returns
    -------
    tuple of list of float
        ``(num, den)``, highest power of s first.

    Raises
    ------
    SpecError
        Not a SISO linear system, non-finite numbers, or a discrete object at another sampling time.
    """
    kind, data, dt = _read(obj, field_name)
    kind, data = _continuous(kind, data, dt, field_name, period_s, role, method, prewarp_hz)
    if kind == "tf":
        num, den = data
    else:
        num, den = _ss_to_tf(*_ss_arrays(data, field_name))
    num, den = as_array(num, f"{field_name}.num", 1).reshape(-1), as_array(den, f"{field_name}.den", 1).reshape(-1)
    if num.size == 0 or den.size == 0:
        raise SpecError(field_name, "has an empty numerator or denominator", "non-empty polynomials")
    return [float(x) for x in num], [float(x) for x in den]


def ss_matrices(obj, field_name: str = "system", *, period_s: float | None = None, role: str = "plant",
                method: str = "tustin", prewarp_hz: float | None = None):
    """The continuous SISO state space of a linear system object, as spec matrices (lists).

    A state space keeps its matrices exactly as given; a transfer function is realised with
    ``scipy.signal.tf2ss`` (controllable canonical form).

    Parameters
    ----------
    obj : object
        A python-control or scipy.signal system, ``(num, den)`` or ``(A, B, C, D)``.
    field_name : str
        The field named in errors.
    period_s : float, optional
        The loop period; a discrete-time ``obj`` must be sampled at it.
    role : {"plant", "block"}
        Which inverse discretisation a discrete ``obj`` gets.
    method : str
        The spec's discretisation method (for a discrete block).
    prewarp_hz : float, optional
        The spec's Tustin prewarp frequency (for a discrete block).

    Returns
    -------
    tuple
        ``(A, B, C, D)``: A as a list of n rows, B and C lists of n numbers, D a float.

    Raises
    ------
    SpecError
        As for :func:`tf_coefficients`.
    """
    kind, data, dt = _read(obj, field_name)
    kind, data = _continuous(kind, data, dt, field_name, period_s, role, method, prewarp_hz)
    A, B, C, D = _ss_arrays(data, field_name) if kind == "ss" else _tf_to_ss(*data, field_name)
    return ([[float(x) for x in row] for row in np.asarray(A, float)], [float(x) for x in np.ravel(B)],
            [float(x) for x in np.ravel(C)], float(np.ravel(D)[0]) if np.size(D) else 0.0)


def system_form(obj, field_name: str = "system", *, period_s: float | None = None, role: str = "plant",
                method: str = "tustin", prewarp_hz: float | None = None) -> tuple[str, tuple]:
    """A system object in the form it was given, as spec numbers: a transfer function or a state space.

    A transfer function (python-control ``TransferFunction``, scipy ``TransferFunction`` or
    ``ZerosPolesGain``, a pair ``(num, den)``) stays a transfer function (:func:`tf_coefficients`); a
    state space (python-control or scipy ``StateSpace``, a quadruple ``(A, B, C, D)``) stays a state
    space, its matrices as given (:func:`ss_matrices`).  A discrete object keeps its form too: its
    continuous equivalent is converted back to it where the inverse discretisation gives the other form.

    Parameters
    ----------
    obj : object
        A python-control or scipy.signal system, ``(num, den)`` or ``(A, B, C, D)``.
    field_name : str
        The field named in errors.
    period_s : float, optional
        The loop period; a discrete-time ``obj`` must be sampled at it.
    role : {"plant", "block"}
        Which inverse discretisation a discrete ``obj`` gets.
    method : str
        The spec's discretisation method (for a discrete block).
    prewarp_hz : float, optional
        The spec's Tustin prewarp frequency (for a discrete block).

    Returns
    -------
    tuple
        ``("tf", (num, den))`` or ``("ss", (A, B, C, D))``, lists as :func:`tf_coefficients` and
        :func:`ss_matrices` return them.

    Raises
    ------
    SpecError
        As for :func:`tf_coefficients`.
    """
    kind = _read(obj, field_name)[0]
    conv = ss_matrices if kind == "ss" else tf_coefficients
    return kind, conv(obj, field_name, period_s=period_s, role=role, method=method, prewarp_hz=prewarp_hz)


def plant_fields(obj, den=None, field_name: str = "plant", *, period_s: float | None = None) -> dict:
    """The plant keys of :class:`resetfx.model.plant.PlantSpec` from a system object or from coefficients.

    Parameters
    ----------
    obj : object
        A system object (:func:`system_form`), or the numerator (list, tuple or numpy array) when
        ``den`` is given.
    den : array_like, optional
        The denominator, when ``obj`` is the numerator.
    field_name : str
        The field named in errors.
    period_s : float, optional
        The loop period, for a discrete-time plant (converted by the inverse ZOH).

    Returns
    -------
    dict
        ``{"num": [...], "den": [...]}`` for a transfer function, ``{"a": [[...], ...], "b": [...],
        "c": [...], "d": float}`` for a state space (the spec's ``[plant]`` keys ``A``, ``B``, ``C``,
        ``D``: :func:`spec_plant_keys`), lists of float.
    """
    if den is not None:
        num = as_array(obj, f"{field_name}.num", 1).reshape(-1)
        dd = as_array(den, f"{field_name}.den", 1).reshape(-1)
        return {"num": [float(x) for x in num], "den": [float(x) for x in dd]}
    kind, data = system_form(obj, field_name, period_s=period_s, role="plant")
    if kind == "ss":
        return dict(zip(("a", "b", "c", "d"), data))
    return {"num": data[0], "den": data[1]}


def spec_plant_keys(fields: dict) -> dict:
    """:func:`plant_fields`' keys as the spec's ``[plant]`` table writes them (``a`` -> ``A``, ...).

    Parameters
    ----------
    fields : dict
        Keys of :class:`resetfx.model.plant.PlantSpec` (``num``, ``den``, ``a`` .. ``d``, units, ...).

    Returns
    -------
    dict
        The same values; the state-space keys upper-case, the others unchanged.
    """
    return {k.upper() if k in ("a", "b", "c", "d") else k: v for k, v in fields.items()}


def block_fields(obj, field_name: str, *, period_s: float | None = None, method: str = "tustin",
                 prewarp_hz: float | None = None) -> dict:
    """The table of a ``custom`` controller's block from a system object: ``kind = "tf"`` or ``"ss"``.

    Parameters
    ----------
    obj : object
        A system object (:func:`system_form`): a transfer function gives a ``tf`` block, a state space
        an ``ss`` block with its matrices as given.
    field_name : str
        The block's field (``controller.blocks.<name>``), named in errors.
    period_s : float, optional
        The loop period, for a discrete-time block.
    method : str
        The spec's discretisation method (the inverse applied to a discrete block).
    prewarp_hz : float, optional
        The spec's Tustin prewarp frequency.

    Returns
    -------
    dict
        ``{"kind": "tf", "num": [...], "den": [...]}`` or ``{"kind": "ss", "A": ..., "B": ..., "C": ...,
        "D": ...}``.
    """
    kind, data = system_form(obj, field_name, period_s=period_s, role="block", method=method, prewarp_hz=prewarp_hz)
    if kind == "ss":
        return {"kind": "ss", **dict(zip(("A", "B", "C", "D"), data))}
    return {"kind": "tf", "num": data[0], "den": data[1]}
