"""The fingerprint of every built-in config is unchanged by the parse of the whole config into
typed records (issue 33): the same canonical form of each table (sorted-key JSON of the table as
written) and the same parsed values are hashed as before.

ORIGIN of :data:`EXPECTED`: computed with the code of commit d8875b6 (before the typed records,
when ``RunConfig.raw`` held the tables), by ``load_config(name).fingerprint_parts()`` for every
``robot_names()``, without the ``code`` item. The ``code`` item is the token stream of
``pipeline/model``, ``pipeline/dce`` and a few dataset modules (:mod:`pipeline.model.code`): it
changes by design whenever that code changes (any refactor of model/ included), so a resume across
a code change is refused whatever the config; it is checked here only for being part of the hash.

``compute_version`` was bumped from 1 to 2 by issue 33's continuum refinement of redundant arms
(task-space maps of 7-DOF arms reach more poses, on purpose): it is the one part that differs from
d8875b6's, and it is checked against :data:`pipeline.COMPUTE_VERSION` and that bump.
"""

from __future__ import annotations

import hashlib
import json

import pytest

from pipeline import COMPUTE_VERSION
from pipeline.model.config import load_config
from pipeline.model.robot import robot_names

EXPECTED = {
    "panda": {
        "catalog": "93a1b9d480f661d12fb098ed8e6268b956868a9ee1bd9ba4d2d9d4b8487cdfe0",
        "chunk": "20000",
        "compute_version": "2",
        "config.actuator_sets": "faed3856a11a3bfc0fd2df375b6aeda82184595625f701bacfc8c33152ede1bb",
        "config.grid": "c63df0beecdb3e6358736200c9c67d99ceb98616c89a35ab7718370adc5a0c6f",
        "config.levels": "ea163fb17e997978f29cf4936f4cd51dbd781a975ebbeed22e9810fcc4881aad",
        "config.points": "adde26aeb8f1e595420fb1641f81ca25c61850152ce56ba819aa1e1cc33e8ad2",
        "config.robot": "a0fd19f456435d10d87c8ac11836f6ff04947c8f21d7dda7b84ab078a74495a0",
        "parsed": "84ca97058d758434bb301b186ca86b6bfe93f980ba47e4a24cc1cc07bcadd314",
        "schema_version": "2",
        "urdf": "63792d2679f22c4e41cda2c4d9d903644e628970ad0656b9eec8485113941555",
    },
    "panda_task": {
        "catalog": "93a1b9d480f661d12fb098ed8e6268b956868a9ee1bd9ba4d2d9d4b8487cdfe0",
        "chunk": "400",
        "compute_version": "2",
        "config.actuator_sets": "faed3856a11a3bfc0fd2df375b6aeda82184595625f701bacfc8c33152ede1bb",
        "config.grid": "dcf8a9682f7e6bbdba566dd777730999da8b3a03830fc0235036e9e59a44aa6d",
        "config.levels": "ea163fb17e997978f29cf4936f4cd51dbd781a975ebbeed22e9810fcc4881aad",
        "config.points": "adde26aeb8f1e595420fb1641f81ca25c61850152ce56ba819aa1e1cc33e8ad2",
        "config.robot": "f2c7bfe45192f981e30ea9d359c85eefa3d1c472e1034436dcf2f981cf6d4fb9",
        "config.run": "b5faa11ff10d3f352fd73e0a932f499d38a3f09c3add293b743c516c6dedc3f3",
        "parsed": "f6eed71d255343c64917a011a021e76dcdc160b8133f21da885d864d1452c5ab",
        "schema_version": "2",
        "urdf": "63792d2679f22c4e41cda2c4d9d903644e628970ad0656b9eec8485113941555",
    },
    "planar2": {
        "chunk": "20000",
        "compute_version": "2",
        "config.actuator_sets": "faed3856a11a3bfc0fd2df375b6aeda82184595625f701bacfc8c33152ede1bb",
        "config.grid": "4ed659fabc8fe13db2127d393315bb980ef6f94d877d61a80b7bd0d2a475ea43",
        "config.robot": "d83c589a054db1f77acd672e52b8193af29f029f2c997d960f45667352e27249",
        "parsed": "05160ac3b9dc9fa1aee5571fe7f314312c51ce1bead0d15d90ec343c52b496cb",
        "schema_version": "2",
        "urdf": "c730629c98c1a172aac6ce7cf5c86adc7299ee1a5a6cdec8a230254d6f621f07",
    },
    "planar3": {
        "chunk": "20000",
        "compute_version": "2",
        "config.actuator_sets": "faed3856a11a3bfc0fd2df375b6aeda82184595625f701bacfc8c33152ede1bb",
        "config.grid": "4ed659fabc8fe13db2127d393315bb980ef6f94d877d61a80b7bd0d2a475ea43",
        "config.robot": "9320ab8c43543633faecdcb8c79214e3c1c14751c6b60d1c5fd94ef9979c88ee",
        "parsed": "d5d73d6d61bc93fb6cc5059920e1617bb6140b26a47559df5353f1dd7440e7a8",
        "schema_version": "2",
        "urdf": "35fa9706870bb67572305bb557111c19bd685bcc82c8b87b483f448f8f017b35",
    },
    "puma560": {
        "catalog": "2747600e18d2cf1238a1a0458c1f0d85a44cb2e13ad9d11c39886f1e2fb406d0",
        "chunk": "20000",
        "compute_version": "2",
        "config.actuator_sets": "876519ec176f3b57781a2659009c76cb4ed1db9839b196761b54d8d75bda3feb",
        "config.grid": "24349450f41d66004bca6b5bbaf58360bb1bc0a452c99afb5147ebbf883eb6cd",
        "config.levels": "16c06818dd738965b782166e0f406fce0dfa8890f27874359b16683eb13a81df",
        "config.payload_capacity": "6a61e74ee9b8676548df69f65ddae74f5dda1297d97467798136b3d6e6958dfb",
        "config.points": "ecea73270839b3f101cd05349d3aef99f1add2822b12901c4443fccb08331114",
        "config.robot": "7ccf69fcbe01ffe6ad08ff16a00089cbb42666d85f74090a3734e6a2df5cf29a",
        "config.run": "8a5d56c1443dea45d6ee5ea43c72239d12112eba2f8168138da5bd68d656f5af",
        "parsed": "2dec83d3fb779efb1384782da2fd08dcc4f3550e1794645c1f5cb1f224841614",
        "schema_version": "2",
        "urdf": "eb563b30ec2d55ae3398b4ba5e85a7a9a4d5a171eac1413f76be98cd396ccd84",
    },
    "puma560_task": {
        "catalog": "2747600e18d2cf1238a1a0458c1f0d85a44cb2e13ad9d11c39886f1e2fb406d0",
        "chunk": "2400",
        "compute_version": "2",
        "config.actuator_sets": "876519ec176f3b57781a2659009c76cb4ed1db9839b196761b54d8d75bda3feb",
        "config.grid": "33abc39d8b27c4940ee38af5f2f4f904a49d0897dfa97b608e4e4e7681c5c486",
        "config.levels": "16c06818dd738965b782166e0f406fce0dfa8890f27874359b16683eb13a81df",
        "config.payload_capacity": "6a61e74ee9b8676548df69f65ddae74f5dda1297d97467798136b3d6e6958dfb",
        "config.points": "ecea73270839b3f101cd05349d3aef99f1add2822b12901c4443fccb08331114",
        "config.robot": "b0de7ad84398063d09b6be3df28a3ad9125a3636482cb102e4b51431d96e0d32",
        "config.run": "294d31b7479403a3981f491fc5a629aa0aef0db96c3ea56e4d32d1451c25c7d6",
        "parsed": "b2bdc87ed115bb21dc7b075178acb1d17d05166fc6f03566284dd7d808a5fb5e",
        "schema_version": "2",
        "urdf": "eb563b30ec2d55ae3398b4ba5e85a7a9a4d5a171eac1413f76be98cd396ccd84",
    },
    "ur10": {
        "chunk": "20000",
        "compute_version": "2",
        "config.actuator_sets": "faed3856a11a3bfc0fd2df375b6aeda82184595625f701bacfc8c33152ede1bb",
        "config.grid": "28302d34e2c795b13b804c988dd679555fbd9e055e307c4d2cf9e9d6db751275",
        "config.levels": "ea163fb17e997978f29cf4936f4cd51dbd781a975ebbeed22e9810fcc4881aad",
        "config.points": "57f11049bf1f6446ccd31af7cfa2d737e6e2f32f2a6be235d278145b7e52c195",
        "config.robot": "8344e213f6c46b71a2ac45e80862ba1860261a517993297cf7f3404f58a29482",
        "parsed": "6befb5bbbee2b1c4e510317483446e6a27bae6927af27df6961491205a4aff1c",
        "schema_version": "2",
        "urdf": "16e4d9c85f01d2533fa219d28e2e5a2ce93836be7afaf243b46be4ba76e0d4ea",
    },
    "ur5": {
        "chunk": "20000",
        "compute_version": "2",
        "config.actuator_sets": "faed3856a11a3bfc0fd2df375b6aeda82184595625f701bacfc8c33152ede1bb",
        "config.grid": "28302d34e2c795b13b804c988dd679555fbd9e055e307c4d2cf9e9d6db751275",
        "config.levels": "ea163fb17e997978f29cf4936f4cd51dbd781a975ebbeed22e9810fcc4881aad",
        "config.points": "57f11049bf1f6446ccd31af7cfa2d737e6e2f32f2a6be235d278145b7e52c195",
        "config.robot": "fd5177ab48ac7993a95940a50e48dc8dd742e115985895bc580f02eb11c2dc80",
        "parsed": "8c72d9efe7995a504fed9619cc8787574bef480f2f03d1ba2018c349f06bf942",
        "schema_version": "2",
        "urdf": "cede880fc2a987ef9dd23bbcda3e0ad1e7b1df8b58d638d100cfbff8ebc806cb",
    },
    "xarm7": {
        "chunk": "20000",
        "compute_version": "2",
        "config.actuator_sets": "faed3856a11a3bfc0fd2df375b6aeda82184595625f701bacfc8c33152ede1bb",
        "config.grid": "66b3d3f08ba0387c2f8e2a2697b7058dc94cecc8dd00372d74d46f1446126542",
        "config.levels": "ea163fb17e997978f29cf4936f4cd51dbd781a975ebbeed22e9810fcc4881aad",
        "config.points": "57f11049bf1f6446ccd31af7cfa2d737e6e2f32f2a6be235d278145b7e52c195",
        "config.robot": "5b792bc4acad4878ef7f5e5e64e470f77d39db75c3073555c8026fdba0287dcc",
        "parsed": "e9b551a4af29b7f9d00b5d4cb0bc40bfc7a1c47fd99707e7c8af52dac3a87168",
        "schema_version": "2",
        "urdf": "fa967d080d05b53e2171499fc0a77dc7d51bf5d2992c0334eb0e886faa5a04a1",
    },
}


def test_every_built_in_config_is_covered():
    assert sorted(robot_names()) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_fingerprint_parts_equal_those_of_the_old_code(name):
    cfg = load_config(name)
    parts = dict(cfg.fingerprint_parts())
    code = parts.pop("code")
    # issue 35: the collision geometry and scene travel in the fingerprint ("none": the URDF has no
    # <collision>, e.g. the PUMA); every other part is what the old code gave
    collision = parts.pop("collision")
    assert (collision == "none") == (cfg.collision() is None)
    assert collision == "none" or len(collision) == 64
    assert parts == EXPECTED[name]
    assert parts["compute_version"] == str(COMPUTE_VERSION) == "2"  # d8875b6: "1"; bumped by issue 33
    whole = hashlib.sha256(
        json.dumps(parts | {"code": code, "collision": collision}, sort_keys=True).encode()
    ).hexdigest()
    assert cfg.fingerprint() == whole
