"""``bevlab prepare nuscenes`` writes byte-identical label folders to the generator as of issue 20.

The SHA-256 of every label file and of ``stats.json`` (and the manifest without its bevlab version) were
recorded with the code before the label generator was optimised (commit ``f67a1c7``), on the synthetic
world's ``tiny`` preset (seed 0, synthetic generator version 2, 16 CAM_FRONT keyframes) and on the real
nuScenes keyframe (all six cameras). Any change to a single bit of a label fails here. The synthetic world is
generated on the machine running the test: where its inputs differ from the recorded ones (another numerical
library build), the label hashes do not apply and the test is skipped, saying so. Run with
``BEVLAB_PRINT_HASHES=1`` to print the hashes.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from bevlab.data.labels.nuscenes import CAMERA_NAMES, prepare_nuscenes

# sha256[:16] of every file of the label folder (the manifest without its bevlab_version)
SYNTH_LABELS = {
    "bevlab/043c424f597647b9ab0dcc8050a5fd2a.png": "f77e1bd1de1c0a66",
    "bevlab/19489a5b4d31aa0f1b643df47371a6e2.png": "71d8c14e2544a6e6",
    "bevlab/1e497e5c27ad59f9a031993c796f0fd7.png": "6c024d62b12ef614",
    "bevlab/230b7a5418500c6ad0b1d130bfa6d47e.png": "03b75872fb44c632",
    "bevlab/27afea93b4dc88c322b7beea2c4af870.png": "0a437050d17a1c6e",
    "bevlab/31869a8c6bf4fa7a280b64d187e9dd70.png": "9931de3c05ce524f",
    "bevlab/32230f893a10c80e8326d656a33535b9.png": "99bef1d02f9ec654",
    "bevlab/4acb208c7bc37c933d0ea15d96a73417.png": "1c568876d43edb7f",
    "bevlab/5e32916808b691eef8170f3991b0ecb4.png": "03d0447da985376c",
    "bevlab/7e86e47a7e236523fc627438408c45d9.png": "d856f809d7f05446",
    "bevlab/ac4a01ba625ccb9d678327988b47c36b.png": "fa0f86efc0e136db",
    "bevlab/c59184da5c68c86ea64e29c503636209.png": "2a19d46116912fad",
    "bevlab/c6c7de5e3e111663bb8e942836220506.png": "db89bf767ce0edda",
    "bevlab/e2af7a80b8e0a58c81b6baa518dc0c54.png": "798cb2ec7a92ee40",
    "bevlab/f6dbcd38de44438dae372be7f42d8c2b.png": "d4d60949e0233e6d",
    "bevlab/ff4f97ce4a57320813ff183f6355ab37.png": "2142018527f30049",
    "manifest.json": "0e137800df036024",
    "pon/043c424f597647b9ab0dcc8050a5fd2a.png": "902cceb13284fe35",
    "pon/19489a5b4d31aa0f1b643df47371a6e2.png": "4bfbfbcc134df536",
    "pon/1e497e5c27ad59f9a031993c796f0fd7.png": "ca6bacfb9cf66636",
    "pon/230b7a5418500c6ad0b1d130bfa6d47e.png": "44330d29f0fa7685",
    "pon/27afea93b4dc88c322b7beea2c4af870.png": "7eaedfc244f3d03a",
    "pon/31869a8c6bf4fa7a280b64d187e9dd70.png": "b34f1ce1d7e194c7",
    "pon/32230f893a10c80e8326d656a33535b9.png": "f3da177c10be33f4",
    "pon/4acb208c7bc37c933d0ea15d96a73417.png": "dfe4f764ab07c0d1",
    "pon/5e32916808b691eef8170f3991b0ecb4.png": "d5577743cf5cb48f",
    "pon/7e86e47a7e236523fc627438408c45d9.png": "4250ef60f9d61d0f",
    "pon/ac4a01ba625ccb9d678327988b47c36b.png": "80b2bc6638b4642d",
    "pon/c59184da5c68c86ea64e29c503636209.png": "4078d326f6f8bd32",
    "pon/c6c7de5e3e111663bb8e942836220506.png": "95f920893b143475",
    "pon/e2af7a80b8e0a58c81b6baa518dc0c54.png": "5272d54ff846ff13",
    "pon/f6dbcd38de44438dae372be7f42d8c2b.png": "1463090394ad2144",
    "pon/ff4f97ce4a57320813ff183f6355ab37.png": "7b51b4631409fd9a",
    "stats.json": "f7390a9d964861bc",
}
# sha256 of the synthetic dataroot's tables, maps and LiDAR sweeps
SYNTH_INPUTS = "683cfe14077a72236901d2cdd4b9194b9b6b5101d2e966665ea0677bfd302efb"
REAL_LABELS = {
    "bevlab/03bea5763f0f4722933508d5999c5fd8.png": "5674f6e3c15223b1",
    "bevlab/43893a033f9c46d4a51b5e08a67a1eb7.png": "ee3a1947515f46da",
    "bevlab/79dbb4460a6b40f49f9c150cb118247e.png": "ceacf97611444c76",
    "bevlab/aac7867ebf4f446395d29fbd60b63b3b.png": "dd8810ad3ad813a7",
    "bevlab/e3d495d4ac534d54b321f50006683844.png": "cee98b370f8f886d",
    "bevlab/fe5422747a7d4268a4b07fc396707b23.png": "8f1458ac67568afb",
    "manifest.json": "fb1a101786d69169",
    "pon/03bea5763f0f4722933508d5999c5fd8.png": "e2f559b157b58028",
    "pon/43893a033f9c46d4a51b5e08a67a1eb7.png": "5730e62e55a9c83e",
    "pon/79dbb4460a6b40f49f9c150cb118247e.png": "fdf3ffb556ff3fad",
    "pon/aac7867ebf4f446395d29fbd60b63b3b.png": "949969e9ea17f23d",
    "pon/e3d495d4ac534d54b321f50006683844.png": "35bb2db87f77362d",
    "pon/fe5422747a7d4268a4b07fc396707b23.png": "5a9873801cd9549f",
    "stats.json": "2101e48e371c0111",
}


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def folder_hashes(out: Path) -> dict[str, str]:
    """``relative path -> sha256[:16]`` of every file of a label folder (manifest without bevlab_version)."""
    hashes = {}
    for path in sorted(p for p in out.rglob("*") if p.is_file()):
        data = path.read_bytes()
        if path.name == "manifest.json":
            manifest = json.loads(data)
            manifest.pop("bevlab_version")
            data = json.dumps(manifest, sort_keys=True).encode()
        hashes[path.relative_to(out).as_posix()] = _sha(data)
    return hashes


def inputs_hash(root: Path) -> str:
    """One sha256 over the files the labels are made from: tables, map expansion files, LiDAR sweeps."""
    digest = hashlib.sha256()
    files = [
        *root.glob("v1.0-*/*.json"),
        *root.glob("maps/expansion/*.json"),
        *root.glob("samples/LIDAR_TOP/*"),
    ]
    for path in sorted(files):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _compare(found: dict[str, str], recorded: dict[str, str], what: str) -> None:
    if os.environ.get("BEVLAB_PRINT_HASHES"):
        print(f"\n{what}:\n" + "\n".join(f'    "{k}": "{v}",' for k, v in found.items()))
    changed = sorted(k for k in recorded if found.get(k) != recorded[k])
    extra = sorted(set(found) - set(recorded))
    assert not changed and not extra, f"{what}: {len(changed)} files differ ({changed[:5]}), new: {extra[:5]}"


def test_synthetic_world_labels_are_byte_identical(tiny_world, tmp_path):
    """``tiny_world`` (tests/integration/conftest.py) is ``generate(root, "nuscenes", "tiny", seed=0)``."""
    found_inputs = inputs_hash(tiny_world)
    if os.environ.get("BEVLAB_PRINT_HASHES"):
        print(f"\nsynthetic inputs: {found_inputs}")
    if found_inputs != SYNTH_INPUTS:
        pytest.skip("the synthetic world's tables, maps or sweeps differ on this machine from the recorded "
                    "ones: the recorded label hashes do not apply")  # fmt: skip
    out = tmp_path / "labels"
    report = prepare_nuscenes(tiny_world, "v1.0-synth", out, progress=False)
    assert report.written == 16
    _compare(folder_hashes(out), SYNTH_LABELS, "synthetic tiny world")


@pytest.mark.fixtures
def test_real_keyframe_labels_are_byte_identical(nuscenes_real_root, tmp_path):
    out = tmp_path / "labels"
    report = prepare_nuscenes(nuscenes_real_root, "v1.0-mini", out, cameras=CAMERA_NAMES, progress=False)
    assert report.written == 6
    _compare(folder_hashes(out), REAL_LABELS, "real nuScenes keyframe")
