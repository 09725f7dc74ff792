# cream depth demo: `python predict.py ckpt=PATH input=IMAGE|FOLDER|VIDEO|CAMERA_INDEX|BAG [key=value ...]`
# Images and folders give 16-bit depth PNGs (metres x depth_scale, stated in depth_scale.json) and jet PNGs;
# a video file or a camera gives a side-by-side RGB | depth video with the frame rate shown; a ROS bag gives a
# bag of 32FC1 depth in metres and its CameraInfo at the network's resolution. Headless.
defaults:
  - paths: default
  - hydra: default
  - _self_

task_name: predict # top folder under logs/
ckpt: null # a train.py checkpoint; latest = the best of the newest run in logs/train; null: an untrained Student, for smoke tests only (the depth is meaningless)
input: ??? # an image file, a folder of images, a video file, a camera index (0, 1, ...), or a bag (.bag, ROS 2 bag folder, .db3, .mcap)
output: null # output folder; a bag input: the bag to write (file.mcap, file.bag, or a ROS 2 bag folder); null: this run's folder under logs/predict/runs/ (a bag: depth.mcap there)
bag_topic: null # a bag input's colour topic (sensor_msgs/Image or CompressedImage); null: the bag's one colour topic
depth_topic: /cream/depth # a bag output's depth topic: sensor_msgs/Image 32FC1, metres, the input's stamps and frame ids
camera_info_topic: /cream/camera_info # a bag output's CameraInfo topic: the intrinsics at the network's resolution
depth_scale: null # stored PNG value / depth_scale = metres; null: the largest of 5000, 2000, 1000, ... that fits the cap
max_frames: null # video/camera: stop after N frames; null: the whole video (a camera needs a limit or Ctrl-C)
video_fps: null # frame rate of the written video; null: the input's (a camera's nominal rate, else 30)
jet_max: null # metres at the top of the jet scale; null: the network's depth cap
max_image_pixels: 50000000 # an input image of more pixels is refused from its header, before decoding (null: no cap)
# what runs the network: torch_fp32 (the trained module), torch_cl_bf16, ort_fp32, openvino_fp32, openvino_bf16,
# openvino_int8 (NNCF int8 calibrated on 64 training images of the checkpoint's dataset; the real-time
# CPU path), openvino_int8_avx2, their _stream variants (several frames in flight in the pipeline), cuda_fp16.
# ONNX backends export the network once per input size into the output folder's onnx/
backend: torch_fp32
pipeline: true # decode, the network and writing overlapped on threads of their own, frames kept in order; false: one after another
realtime: null # drop frames rather than fall behind (a bag or video played at its own rate); null: on for a camera, off for files

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S-%f}
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S-%f}
    subdir: ${hydra.job.num}
