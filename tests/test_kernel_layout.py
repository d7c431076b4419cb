"""The layouts of kernels/rigid.cu's parameter vectors equal the Python tuples that fill them
(backends/rigid_layout.py, used by the cupy and the cpu backends): an index that drifted would feed one parameter
into another's slot without any error."""
import re
from pathlib import Path

import fiberpipe
from fiberpipe.backends import rigid_layout as L

RIGID_CU = (Path(fiberpipe.__file__).parent / "kernels" / "rigid.cu").read_text()


def enum(name: str) -> dict[str, int]:
    """Entries of ``enum name { A = 0, B, C = 5, ... }`` with their values."""
    body = re.search(r"enum\s+" + name + r"\s*\{(.*?)\};", RIGID_CU, re.S).group(1)
    body = re.sub(r"//[^\n]*", "", body)
    out, value = {}, -1
    for item in (x.strip() for x in body.split(",")):
        if not item:
            continue
        key, _, val = (p.strip() for p in item.partition("="))
        value = int(val) if val else value + 1
        out[key] = value
    return out


def test_parameter_vector_matches_p_names():
    prm = enum("Prm")
    names = [k for k in prm if k != "P_COUNT"]
    assert prm["P_COUNT"] == len(L.P_NAMES)
    assert [k[2:].replace("_", "").lower() for k in names] == [n.replace("_", "").lower() for n in L.P_NAMES]
    assert list(prm.values())[:-1] == list(range(len(L.P_NAMES)))


def test_per_replica_and_record_layouts_match():
    for cname, prefix in (("RPrm", "RP_"), ("RInt", "RI_"), ("Rec", "R_")):
        for key, value in enum(cname).items():
            assert getattr(L, key) == value, (cname, key)
        assert any(k.startswith(prefix) for k in enum(cname))
