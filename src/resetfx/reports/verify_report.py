"""``resetfx verify``'s report: one row per target and vector family, and the verdict.

Owns how a :class:`resetfx.verification.plan.VerifyReport` reads: :func:`verification_table` (the
table shown on the console, in ``verify.md`` and in the build report) and :func:`write_verification`
(``verify.json`` with every number, ``verify.md`` for a person).
"""
from __future__ import annotations

from resetfx.reports.data_files import write_json
from resetfx.reports.document import Table
from resetfx.reports.outputs import OutputDir

__all__ = ["verification_table", "write_verification"]


def verification_table(rep) -> Table:
    """The verification results as a table: target, vectors, samples, resets, DAC saturations,
    measured latency (with the IR's) and bit-exact / MISMATCH.

    Parameters
    ----------
    rep : resetfx.verification.plan.VerifyReport
        The verdict of :func:`resetfx.verification.plan.verify_design`.

    Returns
    -------
    Table
    """
    rows = []
    for r in rep.results:
        lat = "" if r.latency_measured is None else f"{r.latency_measured} (IR {rep.latency_cycles})"
        rows.append([r.target, r.family, str(r.n_samples), str(r.n_resets), str(r.n_dac_saturations), lat,
                     "bit-exact" if r.ok else "MISMATCH"])
    return Table(["target", "vectors", "samples", "resets", "DAC saturations", "latency", "result"], rows,
                 align="llrrrrl")


def write_verification(out: OutputDir, design_name: str, rep) -> Table:
    """Write ``verify.json`` (the report as data) and, unless ``design_name`` is None, ``verify.md``
    (title, the table, the details of any mismatch); returns the table.

    Parameters
    ----------
    out : OutputDir
        The folder.
    design_name : str or None
        The spec's name; None writes the JSON only (the build report shows the rest).
    rep : resetfx.verification.plan.VerifyReport
        The verdict.

    Returns
    -------
    Table
    """
    write_json(out, "verify.json", rep.to_dict(), sort_keys=True, newline=True, default=None)
    table = verification_table(rep)
    if design_name is not None:
        out.write_text("verify.md", f"# verification of {design_name}\n\n{table.markdown()}\n\n" +
                       "\n".join(r.detail for r in rep.results if r.detail) + "\n")
    return table
