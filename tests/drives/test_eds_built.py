"""The drives' dictionary is built from the object table instead of parsed from the shipped EDS:
it must be what canopen's own EDS import gives for the file (the oracle), attribute for
attribute, in the same order, for every node id."""

from __future__ import annotations

import canopen
import pytest
from vrc.drives import eds


def _dump(od) -> list:
    """Everything an import sets: the dictionary's attributes and device information, every
    object and variable with all of its instance attributes, in dictionary order (the file's
    [FileInfo] block, its creation date, aside)."""

    def attrs(obj) -> dict:
        return {k: v for k, v in vars(obj).items()
                if k not in ("parent", "indices", "subindices", "names", "__edsFileInfo",
                             "device_information")}

    out = [("od", attrs(od), vars(od.device_information), list(od.indices), list(od.names))]
    for index, obj in od.indices.items():
        out.append((index, type(obj).__name__, attrs(obj)))
        for sub, var in getattr(obj, "subindices", {}).items():
            out.append((index, sub, type(var).__name__, attrs(var), var.parent is obj))
        if hasattr(obj, "subindices"):
            out.append((index, list(obj.subindices), list(obj.names)))
    return out


def test_the_built_dictionary_is_canopens_import_of_the_file():
    built, parsed = eds.imported_od(), canopen.import_od(str(eds.EDS_PATH), 1)
    assert len(_dump(built)) > 200
    assert _dump(built) == _dump(parsed)
    assert all(obj.parent is built for obj in built.indices.values())


@pytest.mark.parametrize("node_id", [1, 2, 6, 64, 127])
def test_every_node_id_equals_canopens_import(node_id):
    assert _dump(eds.load_od(node_id)) == _dump(canopen.import_od(str(eds.EDS_PATH), node_id))


def test_the_built_dictionary_still_describes_the_shipped_file(tmp_path):
    # the file is written from the same table: writing it again gives the shipped objects
    path = eds.write_eds(tmp_path / "again.eds")
    assert _dump(canopen.import_od(str(path), 1)) == _dump(eds.imported_od())
