"""The shipped EDS files give every PDO COB-ID relative to ``$NODEID``, disabled ones included.

A canopen user who enables a PDO the EDS ships disabled must get the CiA-301 pre-defined
COB-ID of *that* node (RPDO2 of node 2 = 0x302), not the node-0 value (0x300).
"""

from __future__ import annotations

from pathlib import Path

import canopen
import pytest

EDS = Path(__file__).resolve().parents[2] / "acrobot_hil" / "cia" / "eds"


def _node(eds: str, node_id: int) -> canopen.RemoteNode:
    net = canopen.Network()  # never connected: the PDO maps only read the object dictionary
    node = canopen.RemoteNode(node_id, str(EDS / eds))
    net.add_node(node)
    node.rpdo.read(from_od=True)
    node.tpdo.read(from_od=True)
    return node


def test_enabling_rpdo2_of_node_2_gives_0x302() -> None:
    node = _node("drive.eds", 2)
    rpdo2 = node.rpdo.map[2]
    assert not rpdo2.enabled  # shipped disabled
    rpdo2.enabled = True
    assert rpdo2.cob_id == 0x302


@pytest.mark.parametrize("node_id", [2, 5, 0x7F])
@pytest.mark.parametrize(("eds", "kinds"), [("drive.eds", ("rpdo", "tpdo")), ("encoder.eds", ("tpdo",))])
def test_every_pdo_cob_id_follows_the_node_id(eds: str, kinds: tuple[str, ...], node_id: int) -> None:
    node = _node(eds, node_id)
    base = {"rpdo": 0x200, "tpdo": 0x180}
    checked = 0
    for kind in kinds:
        maps = getattr(node, kind).map
        for number, pdo in maps.items():
            if pdo.cob_id is None:  # not in this EDS
                continue
            assert pdo.cob_id == base[kind] + 0x100 * (number - 1) + node_id, (eds, kind, number)
            checked += 1
    assert checked >= (2 if eds == "encoder.eds" else 8)
