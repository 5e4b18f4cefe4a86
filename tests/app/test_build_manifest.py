"""The build manifest's file list is the same on a first run and on a rerun into the same folder:
it never lists the manifest itself (which exists only from the second run on)."""
from resetfx.app.build import MANIFEST, manifest_files


def test_the_manifest_never_lists_itself(tmp_path):
    (tmp_path / "code").mkdir()
    (tmp_path / "code" / "c.c").write_text("int x;\n")
    (tmp_path / "report.md").write_text("# r\n")
    first = manifest_files(tmp_path)
    (tmp_path / MANIFEST).write_text("{}\n")            # what the first run wrote
    (tmp_path / "code" / MANIFEST).write_text("{}\n")   # generate's manifest of code/ is a product file
    assert manifest_files(tmp_path) == sorted(first + ["code/manifest.json"]) == ["code/c.c", "code/manifest.json",
                                                                                   "report.md"]
