"""The child process that runs ORB-SLAM3 (pyorbslam3, C++) on one written sequence:
`python orbslam3_worker.py JOB.json`. cream.pose.orbslam3 starts it, so that a crash inside ORB-SLAM3 ends
this process only; its progress file names the frame it died on.

It imports nothing from cream (it starts fast and needs numpy, OpenCV and pyorbslam3 alone). The job names the
vocabulary, the settings, the sensor, the sequence folder and its association file (`t rgb/x.png t
depth/x.png` lines), and three outputs: the progress file (one tab-separated line per tracked frame, written
and flushed after the frame, between `# phase:` lines), and the frame and keyframe trajectories (EuRoC
format: nanoseconds, from the map with the most keyframes). Depth PNG values go in as they are stored:
ORB-SLAM3 divides them by the settings' DepthMapFactor itself.

Test hooks: CREAM_ORBSLAM3_CRASH_AT=N makes the process die by SIGSEGV just before frame N;
CREAM_ORBSLAM3_HANG_IN=<phase> makes it hang once it has written that phase (a timeout test that does not
depend on how fast the child starts).
"""

from __future__ import annotations

import faulthandler
import json
import os
import signal
import sys
import time

COLUMNS = ("frame", "timestamp", "state", "pose_valid", "tracked_points", "map_changed", "ms")


def main(job_file: str) -> None:
    faulthandler.enable()  # a fatal signal prints the Python stack to the log, then ends the process as usual
    job = json.loads(open(job_file, encoding="utf-8").read())
    crash_at = int(os.environ.get("CREAM_ORBSLAM3_CRASH_AT", "-1"))
    hang_in = os.environ.get("CREAM_ORBSLAM3_HANG_IN")
    progress = open(job["progress"], "w", buffering=1, encoding="utf-8")  # line-buffered: survives a crash

    def phase(name: str) -> None:
        progress.write(f"# phase: {name}\n")
        progress.flush()
        if name == hang_in:
            time.sleep(3600)

    progress.write(f"# cream ORB-SLAM3 worker pid {os.getpid()}: {job['sensor']} on {job['associations']}\n")
    folder = job["folder"]
    frames = []
    with open(os.path.join(folder, job["associations"]), encoding="utf-8") as f:
        for line in f:
            parts = line.split()
            if len(parts) == 4 and not line.startswith("#"):
                frames.append((float(parts[0]), parts[1], parts[3]))
    phase("loading")
    import cv2
    import numpy as np
    import pyorbslam3

    rgbd = job["sensor"] == "rgbd"
    sensor = pyorbslam3.Sensor.RGBD if rgbd else pyorbslam3.Sensor.MONOCULAR
    slam = pyorbslam3.Slam(job["vocabulary"], job["settings"], sensor, use_viewer=False)
    phase("tracking")
    progress.write("# " + "\t".join(COLUMNS) + "\n")
    mapped = False  # tracked at least once: there is a map to save
    for i, (t, rgb_name, depth_name) in enumerate(frames):
        if i == crash_at:
            os.kill(os.getpid(), signal.SIGSEGV)
        bgr = cv2.imread(os.path.join(folder, rgb_name), cv2.IMREAD_COLOR)
        if bgr is None:
            raise RuntimeError(f"cannot read {rgb_name}")
        rgb = np.ascontiguousarray(bgr[..., ::-1])  # the settings say Camera.RGB: 1
        tic = time.perf_counter()
        if rgbd:
            raw = cv2.imread(os.path.join(folder, depth_name), cv2.IMREAD_UNCHANGED)
            if raw is None:
                raise RuntimeError(f"cannot read {depth_name}")
            result = slam.track_rgbd(rgb, raw.astype(np.float32), t)
        else:
            result = slam.track_monocular(rgb, t)
        ms = (time.perf_counter() - tic) * 1e3
        changed = int(slam.map_changed())
        mapped = mapped or result.state.name in ("OK", "OK_KLT")
        row = (i, f"{t:.6f}", result.state.name, int(result.pose_valid), result.num_tracked_points, changed)
        progress.write("\t".join(map(str, row)) + f"\t{ms:.2f}\n")
    phase("saving")
    slam.shutdown()  # stops local mapping and loop closing, so the saved map is final
    if mapped:
        slam.save_trajectory_euroc(job["trajectory"])
        slam.save_keyframe_trajectory_euroc(job["keyframes"])
    else:  # never initialised: ORB-SLAM3's savers expect a keyframe
        for name in ("trajectory", "keyframes"):
            open(job[name], "w").close()
    phase("done")
    progress.close()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # skip ORB-SLAM3's destructors: some crash at exit (seen with the monocular sensor)


if __name__ == "__main__":
    main(sys.argv[1])
