"""predict.py input=<bag> output=<file.mcap | ROS 2 bag folder | file.bag>: 32FC1 depth in metres and a
CameraInfo at the network's resolution, with the input's stamps and frame ids; nothing half-written."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cream.data.bag_decode import camera_of, decode_depth
from cream.data.transforms import scale_K
from cream.errors import CreamError
from cream.runtime.bag_writer import predict_bag
from cream.runtime.predictor import load_predictor
from cream.tasks.predict import predict
from helpers.bags import bag_path, read_back, tiny_scene, write_bag
from helpers.cli import run_cli
from helpers.config import compose_cfg


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bags")
    scene = tiny_scene(frames=3, size=(48, 64))
    path = bag_path(folder, "ros1")
    stamps = write_bag(path, scene, storage="ros1", depth=None)
    return path, scene, stamps


@pytest.mark.parametrize("name", ["depth.mcap", "depth_bag", "depth.bag"])
def test_the_output_bag_holds_the_predicted_depth_bit_exact(name, source, tmp_path):
    path, scene, stamps = source
    predictor = load_predictor(None, backend="torch_fp32", work_dir=tmp_path, log_dir=tmp_path)
    target = tmp_path / name
    info = predict_bag(
        source=path, target=target, predictor=predictor, topics=(None, "/cream/depth", "/cream/camera_info")
    )
    assert info["frames"] == 3 and info["depth_size"] == "64x48" and info["ms_per_frame"]["decode"] >= 0
    assert target.exists() and not list(tmp_path.glob(".*partial*"))
    if target.is_dir():  # a ROS 2 folder: its .db3 is named after the target, not the temporary name
        assert sorted(p.name for p in target.iterdir()) == ["depth_bag.db3", "metadata.yaml"]
    messages = read_back(target)
    depth = [m for m in messages if m[0] == "/cream/depth"]
    infos = [m for m in messages if m[0] == "/cream/camera_info"]
    assert [m[1] for m in depth] == stamps == [m[1] for m in infos]
    assert {m[2] for m in depth} == {"camera"}
    for i, (_, _, _, msg) in enumerate(depth):
        assert msg.encoding == "32FC1"
        want = predictor(scene["rgb"][i], at_network=True)
        got = decode_depth(msg, "out")
        assert got.dtype == np.float32 and np.array_equal(got, want)
    cam = camera_of(infos[0][3], "out")
    np.testing.assert_allclose(cam.K, scale_K(scene["K"].astype(np.float64), 1, 1), atol=1e-6)
    assert (cam.width, cam.height) == (64, 48)


def test_predict_task_writes_a_bag_and_its_report(source, tmp_path, data_dir):
    path, _, stamps = source
    target = tmp_path / "out.mcap"
    cfg = compose_cfg(
        [f"input={path}", f"output={target}", "max_frames=2"], tmp_path, data_dir, name="predict"
    )
    info = predict(cfg)
    assert info["kind"] == "bag" and info["frames"] == 2 and info["bag"] == str(target)
    assert [m[1] for m in read_back(target) if m[0] == "/cream/depth"] == stamps[:2]
    report = json.loads((tmp_path / "run" / "predict.json").read_text())
    assert report["end_to_end_fps"] > 0 and set(report["ms_per_frame"]) == {"decode", "network", "write"}
    with pytest.raises(CreamError, match=r"output .*out.mcap exists: remove it"):
        predict(cfg)


def test_a_failure_mid_bag_leaves_nothing_behind(source, tmp_path):
    path, _, _ = source

    def broken(rgb, *, at_network=False):
        if broken.calls == 2:
            raise CreamError("network failed")
        broken.calls += 1
        return np.ones((48, 64), np.float32)

    broken.calls = 0
    target = tmp_path / "depth.bag"
    with pytest.raises(CreamError, match="network failed"):
        predict_bag(source=path, target=target, predictor=broken, topics=(None, "/d", "/i"))
    assert list(tmp_path.iterdir()) == []


def test_bad_bag_topics_are_one_line(source, tmp_path, data_dir):
    path, _, _ = source
    with pytest.raises(
        CreamError, match=r"has no topic /nope \(bag_topic\); topics present: /camera/color/image"
    ):
        predict(compose_cfg([f"input={path}", "bag_topic=/nope"], tmp_path, data_dir, name="predict"))
    with pytest.raises(CreamError, match=r"depth_topic must be a topic name starting with '/'"):
        predict(compose_cfg([f"input={path}", "depth_topic=depth"], tmp_path, data_dir, name="predict"))


@pytest.mark.slow  # predict.py in a child process
def test_a_truncated_bag_is_one_line_and_exit_2(source, tmp_path, data_dir):
    path, _, _ = source
    cut = tmp_path / "cut.bag"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    proc = run_cli(["predict.py", f"input={cut}", f"output={tmp_path / 'o.mcap'}"], tmp_path, data_dir)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert "cannot read bag" in lines[-1] and "truncated" in lines[-1]
    assert not (tmp_path / "o.mcap").exists()


def test_an_output_that_cannot_be_written_is_one_line(source, tmp_path):
    from cream.runtime.bag_writer import DepthBagWriter

    (tmp_path / "a_file").write_text("")
    with pytest.raises(CreamError, match=r"cannot write .*a_file/depth.mcap: .*\(output=") as err:
        with DepthBagWriter(tmp_path / "a_file" / "depth.mcap", depth_topic="/d", info_topic="/i"):
            pass
    assert "\n" not in str(err.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]
